"""A prefactored constrained solve on any mesh, exact or with soft constraints.

Minimise ``delta^T M delta`` (``M`` the real form of a Hermitian ``L`` whose null space is the
similarity motions) subject to ``C delta = r``, where ``C`` holds the engine's constraint rows
applied to the samples' interpolation weights and ``r = d - C(base)``: the constraints' miss of
a base map (the rest mesh, or a global homography for AAAP-h, so that ``x = h + delta``).
As in :mod:`asapcore.solve.solver`, ``K = M + E^T E`` (E pins two vertices) is factored once and

    delta = K^-1 C^T lam + N a,   [[C K^-1 C^T + s^2 I, C N], [(C N)^T, 0]] [lam; a] = [r; 0]

with ``s = 0`` for exact constraints.  With a precision ``s`` px the solve minimises
``delta^T M delta + |C delta - r|^2 / s^2`` instead: only a diagonal term is added to the dense
block, so exact and soft solves share every factorisation.  The dense system is solved by least
squares, which keeps dependent rows (shared endpoints) and leaves the similarity motions the
constraints do not fix at the smallest norm.

This is the general-mesh counterpart of the engine's incremental solver: it recomputes
``K^-1 C^T`` on each solve (one multi-right-hand-side solve), which is fine for comparisons
but not the engine's live-drag speed.
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp

from ..errors import ConstraintError
from ..mesh.assembly import assemble_grid, assemble_triangles, grid_triangles, real_form
from ..mesh.grid import Grid
from ..solve.constraints import check_ids, compile_constraint
from ..solve.factor import SPDFactor
from ..transforms.grid_warp import Warp
from .transform import TriangleLocator

__all__ = ["MeshSolver", "GridMeshSolver", "TriangleMeshSolver", "grid_mesh_solver", "equilateral_mesh",
           "triangle_mesh_solver", "CONFLICT_TOLERANCE"]

#: a hard row missed by more than this (px) is reported in ``conflicts``
CONFLICT_TOLERANCE = 1e-4


def _similarity_basis(rest: np.ndarray) -> np.ndarray:
    n = len(rest)
    one, zero = np.ones(n), np.zeros(n)
    x, y = rest[:, 0] - rest[:, 0].mean(), rest[:, 1] - rest[:, 1].mean()
    basis = np.stack([np.r_[one, zero], np.r_[zero, one], np.r_[x, y], np.r_[-y, x]], axis=1)
    q, _ = np.linalg.qr(basis)
    return q


class MeshSolver:
    """Factor the energy of a mesh once; solve constraint sets on it.

    Parameters
    ----------
    rest : (n, 2) rest positions of the vertices (over the moving photo).
    L : (n, n) Hermitian energy matrix (null space: the similarities).
    interpolate : ``points (s, 2) -> (index (s, k), weight (s, k))`` of the vertices that carry
        each point (bilinear in a grid cell, barycentric in a triangle); weights NaN or index
        -1 where a point is outside the mesh.
    box : (x_min, y_min, x_max, y_max): constraints are clipped to it.
    cell_size : the mesh spacing (sets the line sampling density).
    fixed : real coordinates (x block, then y block) held in place (a border condition).
    """

    def __init__(self, rest, L, interpolate: Callable, box, cell_size: float, samples_per_cell: float = 1.0,
                 fixed=()):
        t0 = time.perf_counter()
        self.rest = np.asarray(rest, dtype=float)
        n = len(self.rest)
        self.n = n
        self.interpolate = interpolate
        self.box = tuple(float(v) for v in box)
        self.cell_size = float(cell_size)
        self.samples_per_cell = float(samples_per_cell)
        M = real_form(sp.csr_matrix(L))
        fixed = np.asarray(fixed, dtype=np.int64)
        free = np.ones(2 * n, dtype=bool)
        free[fixed] = False
        self._free = np.flatnonzero(free)
        if len(fixed) == 0:
            self.N = _similarity_basis(self.rest)
            far = int(np.argmax(np.linalg.norm(self.rest - self.rest[0], axis=1)))
            pins = np.array([0, n, far, far + n])
            E = sp.coo_matrix((np.ones(4), (np.arange(4), pins)), shape=(4, 2 * n))
            K = (M + E.T @ E).tocsr()
        else:
            self.N = np.zeros((2 * n, 0))
            K = M.tocsr()
        self.M = M
        self._factor = SPDFactor(K[self._free][:, self._free])
        self.prepare_ms = (time.perf_counter() - t0) * 1e3

    def _k_solve(self, rhs: np.ndarray) -> np.ndarray:
        out = np.zeros_like(rhs, dtype=float)
        out[self._free] = self._factor.solve(np.ascontiguousarray(rhs[self._free]))
        return out

    def rows(self, constraints):
        """``(C, d, samples, T, owners, ids)`` of the enabled constraints.

        ``C`` (m x 2n, sparse) acts on the vertex coordinates (x block, then y block); ``T``
        (m x 2S) on the stacked sample coordinates ``samples`` (S, 2); ``owners[i]`` is the
        constraint of row ``i``.
        """
        items = check_ids(constraints)
        n = self.n
        c_rows: list[np.ndarray] = []
        c_cols: list[np.ndarray] = []
        c_vals: list[np.ndarray] = []
        d_all: list[np.ndarray] = []
        samples: list[np.ndarray] = []
        t_blocks: list[tuple[np.ndarray, int]] = []
        owners: list[int] = []
        ids: list[object] = []
        m = s_off = 0
        for _k, c in enumerate(items):
            cc = compile_constraint(c, self.box, self.cell_size, self.samples_per_cell)
            index, weight = self.interpolate(cc.samples)
            if np.any(index < 0) or not np.all(np.isfinite(weight)):
                raise ConstraintError(f"constraint {c.id}: it lies outside the mesh", (c.id,))
            T = cc.T
            mk, s = T.shape[0], len(cc.samples)
            # row i of C: sum_j T[i, 2j] w_j e_x(v_j) + T[i, 2j+1] w_j e_y(v_j)
            ti, tj = np.nonzero(T)
            sample = tj // 2
            coord = tj % 2
            kk = index.shape[1]
            rr = np.repeat(ti, kk) + m
            vv = index[sample].ravel() + n * np.repeat(coord, kk)
            ww = (T[ti, tj][:, None] * weight[sample]).ravel()
            c_rows.append(rr)
            c_cols.append(vv)
            c_vals.append(ww)
            d_all.append(cc.d)
            samples.append(cc.samples)
            t_blocks.append((T, s_off))
            owners += [len(ids)] * mk
            ids.append(cc.id)
            m += mk
            s_off += s
        C = sp.csr_matrix((np.concatenate(c_vals) if c_vals else np.zeros(0),
                           (np.concatenate(c_rows) if c_rows else np.zeros(0, int),
                            np.concatenate(c_cols) if c_cols else np.zeros(0, int))), shape=(m, 2 * n))
        T = sp.lil_matrix((m, 2 * s_off))
        r0 = 0
        for Tk, off in t_blocks:
            T[r0 : r0 + Tk.shape[0], 2 * off : 2 * off + Tk.shape[1]] = Tk
            r0 += Tk.shape[0]
        S = np.concatenate(samples) if samples else np.zeros((0, 2))
        return C, (np.concatenate(d_all) if d_all else np.zeros(0)), S, T.tocsr(), np.asarray(owners), ids

    def solve(self, constraints, base: Callable | None = None, precision: float | None = None):
        """The displacement ``delta`` (n, 2) from the base map, with residuals and conflicts.

        Parameters
        ----------
        base : ``points (s, 2) -> (s, 2)``, the map the displacement is added to (default:
            the identity, i.e. the rest mesh).
        precision : None (exact) or the lines' precision in px (soft constraints).

        Returns
        -------
        delta : (n, 2); report : dict with ``residuals``, ``conflicts``, ``energy``, ``rows``.
        """
        C, d, S, T, owners, ids = self.rows(constraints)
        n, m = self.n, C.shape[0]
        if m == 0:
            return np.zeros((n, 2)), {"residuals": {}, "conflicts": {}, "energy": 0.0, "rows": 0}
        target = S if base is None else np.asarray(base(S), dtype=float)
        r = d - T @ target.ravel()
        G = self._k_solve(C.T.toarray())  # K^-1 C^T, (2n, m)
        A = np.asarray(C @ G)
        B = np.asarray(C @ self.N)
        soft = precision is not None
        if precision is not None:
            A = A + float(precision) ** 2 * np.eye(m)
        k = self.N.shape[1]
        saddle = np.block([[A, B], [B.T, np.zeros((k, k))]])
        rhs = np.r_[r, np.zeros(k)]
        sol, *_ = np.linalg.lstsq(saddle, rhs, rcond=1e-12)
        lam, a = sol[:m], sol[m:]
        delta = G @ lam + self.N @ a
        miss = np.abs(C @ delta - r)
        residuals, conflicts = {}, {}
        for j, cid in enumerate(ids):
            rows_j = miss[owners == j]
            residuals[cid] = float(rows_j.max()) if len(rows_j) else 0.0
            if not soft and residuals[cid] > CONFLICT_TOLERANCE:
                conflicts[cid] = residuals[cid]
        energy = float(delta @ (self.M @ delta))
        out = np.stack([delta[:n], delta[n:]], axis=1)
        return out, {"residuals": residuals, "conflicts": conflicts, "energy": max(0.0, energy), "rows": m}


class GridMeshSolver(MeshSolver):
    """A :class:`MeshSolver` of a quad grid's energy, which can return its solves as grid warps.

    ``grid`` is the grid; the other parameters are :class:`MeshSolver`'s.
    """

    def __init__(self, grid: Grid, rest, L, interpolate: Callable, box, cell_size: float, samples_per_cell: float = 1.0,
                 fixed=()):
        super().__init__(rest, L, interpolate, box, cell_size, samples_per_cell, fixed)
        self.grid = grid

    def solve_grid(self, constraints, precision=None) -> Warp:
        """A grid Warp (for a solver made by :func:`grid_mesh_solver`)."""
        t0 = time.perf_counter()
        delta, rep = self.solve(constraints, precision=precision)
        return Warp(self.grid, self.rest + delta, energy=rep["energy"], residuals=rep["residuals"],
                    solve_time_ms=(time.perf_counter() - t0) * 1e3,
                    info={"rows": rep["rows"], "precision": precision, "conflicts": rep["conflicts"]})


class TriangleMeshSolver(MeshSolver):
    """A :class:`MeshSolver` of a triangle mesh's energy; ``triangles`` (t, 3) index its vertices.

    The other parameters are :class:`MeshSolver`'s.
    """

    def __init__(self, triangles: np.ndarray, rest, L, interpolate: Callable, box, cell_size: float,
                 samples_per_cell: float = 1.0, fixed=()):
        super().__init__(rest, L, interpolate, box, cell_size, samples_per_cell, fixed)
        self.triangles = triangles


def grid_mesh_solver(grid: Grid, alpha: float, beta: float, border: str = "free",
                     samples_per_cell: float = 1.0) -> GridMeshSolver:
    """A :class:`MeshSolver` of the square-cell energy of ``grid`` (bilinear interpolation)."""
    from ..solve.solver import fixed_dofs

    return GridMeshSolver(grid, grid.vertices, assemble_grid(grid, alpha, beta), grid.interpolation, grid.extent,
                          grid.cell_size, samples_per_cell, fixed_dofs(grid, border))


def equilateral_mesh(width: int, height: int, cells: int = 60) -> tuple[np.ndarray, np.ndarray]:
    """The regular mesh of equilateral triangles (Fig. 4) covering the photo's area.

    ``cells`` triangle sides along the long side.  Rows are ``s sqrt(3)/2`` apart and every
    other row is shifted by half a side, so the mesh overhangs the photo by less than a side.
    Returns ``(vertices (n, 2), triangles (t, 3))``, counter-clockwise as the energy wants.
    """
    s = max(width, height) / cells
    rh = s * math.sqrt(3) / 2
    x0, y0, x1, y1 = -0.5, -0.5, width - 0.5, height - 0.5
    nrows = max(1, math.ceil((y1 - y0) / rh - 1e-9)) + 1
    ncols = max(1, math.ceil((x1 - x0) / s - 1e-9)) + 1  # vertices of an even row
    verts: list[tuple[float, float]] = []
    start: list[int] = []
    for j in range(nrows):
        odd = j % 2
        count = ncols + odd
        xs = x0 + (np.arange(count) - 0.5 * odd) * s
        start.append(len(verts))
        verts.extend((x, y0 + j * rh) for x in xs)
    tris: list[tuple[int, int, int]] = []
    for j in range(nrows - 1):
        a, b = start[j], start[j + 1]
        if j % 2 == 0:  # even row (ncols) over odd row (ncols + 1)
            for i in range(ncols):
                tris.append((a + i, b + i + 1, b + i))
                if i + 1 < ncols:
                    tris.append((a + i, a + i + 1, b + i + 1))
        else:  # odd row (ncols + 1) over even row (ncols)
            for i in range(ncols):
                tris.append((a + i, a + i + 1, b + i))
                if i + 1 < ncols:
                    tris.append((a + i + 1, b + i + 1, b + i))
    V = np.array(verts, dtype=float)
    Tr = np.array(tris, dtype=np.int64)
    t = V[Tr]
    cross = (t[:, 1, 0] - t[:, 0, 0]) * (t[:, 2, 1] - t[:, 0, 1]) - (t[:, 1, 1] - t[:, 0, 1]) * (t[:, 2, 0] - t[:, 0, 0])
    Tr[cross < 0] = Tr[cross < 0][:, [0, 2, 1]]
    return V, Tr


def triangle_mesh_solver(image_size, mesh: str = "grid", cells: int = 60, samples_per_cell: float = 1.0) -> TriangleMeshSolver:
    """A :class:`MeshSolver` of the triangle ASAP energy (section 3.4) on ``mesh``:
    ``"grid"`` (the square grid, each cell split along its TR-BL diagonal) or ``"equilateral"``."""
    w, h = image_size
    if mesh == "grid":
        grid = Grid.for_image(w, h, cells=cells)
        rest, tris = grid.vertices, grid_triangles(grid)
        box, spacing = grid.extent, grid.cell_size
    elif mesh == "equilateral":
        rest, tris = equilateral_mesh(w, h, cells)
        spacing = max(w, h) / cells
        box = (-0.5, -0.5, w - 0.5, h - 0.5)
    else:
        raise ValueError(f"mesh must be 'grid' or 'equilateral', got {mesh!r}")
    locator = TriangleLocator(rest, tris)

    def interpolate(points):
        tri, bary = locator.locate(np.asarray(points, dtype=float))
        index = np.where(tri[:, None] >= 0, tris[np.maximum(tri, 0)], -1)
        return index, bary

    return TriangleMeshSolver(tris, rest, assemble_triangles(rest, tris), interpolate, box, spacing, samples_per_cell)
