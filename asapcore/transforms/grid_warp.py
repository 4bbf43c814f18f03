"""The result of a solve: an immutable piecewise-bilinear warp of the grid."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import numpy as np

from ..mesh.grid import Grid

__all__ = ["Warp", "inverse_bilinear", "corner_jacobians"]


def corner_jacobians(quads: np.ndarray) -> np.ndarray:
    """Jacobian determinants of the bilinear map of each quad at its four corners.

    ``quads`` has shape (m, 4, 2) (TL, TR, BR, BL).  The determinant of a bilinear map is
    linear in u and in v, so it is positive on the whole cell iff it is at the corners.
    Returns shape (m, 4); the undeformed grid gives ``cell_size**2`` everywhere.
    """
    nxt = np.roll(quads, -1, axis=1)
    prv = np.roll(quads, 1, axis=1)
    e1 = nxt - quads
    e2 = prv - quads
    # TL: (TR - TL) x (BL - TL); the same turn at every corner of a counter-clockwise cell.
    return e1[..., 0] * e2[..., 1] - e1[..., 1] * e2[..., 0]


def cell_corners(vertices: np.ndarray, nx: int, ny: int) -> tuple:
    """``((x, y) of TL, TR, BR, BL)``, each (ny, nx), of every cell of a vertex lattice: views
    of ``vertices`` (n, 2) in grid order, the cells' quads without gathering them."""
    v = vertices.reshape(ny + 1, nx + 1, 2)
    x, y = v[..., 0], v[..., 1]
    return ((x[:-1, :-1], y[:-1, :-1]), (x[:-1, 1:], y[:-1, 1:]), (x[1:, 1:], y[1:, 1:]), (x[1:, :-1], y[1:, :-1]))


def _lattice_jacobians(vertices: np.ndarray, grid: Grid) -> np.ndarray:
    """:func:`corner_jacobians` of every cell, (4, n_cells), from the vertex lattice itself.

    The same differences and products as ``corner_jacobians(vertices[grid.cells])`` (so the
    same bits), without gathering the (n_cells, 4, 2) quads: every drag frame asks whether
    the warp folds, and the gather and rolls were most of that test.
    """
    corners = cell_corners(vertices, grid.nx, grid.ny)
    out = np.empty((4, grid.ny, grid.nx))
    for k in range(4):  # TL, TR, BR, BL: (next - this) x (previous - this)
        (qx, qy), (nx_, ny_), (px, py) = corners[k], corners[(k + 1) % 4], corners[(k - 1) % 4]
        out[k] = (nx_ - qx) * (py - qy) - (ny_ - qy) * (px - qx)
    return out.reshape(4, -1)


def _cross(a0, a1, b0, b1):
    return a0 * b1 - a1 * b0


def inverse_bilinear(quads: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local coordinates ``(u, v)`` of ``points`` in the bilinear maps of ``quads``.

    Parameters
    ----------
    quads : ndarray of shape (n, 4, 2), one quad per point (TL, TR, BR, BL).
    points : ndarray of shape (n, 2).

    Returns
    -------
    u, v : ndarrays of shape (n,).  Where a point has two preimages (folded cell) the one
    nearer the unit square is returned; where it has none, NaN.
    """
    p0, p1, p2, p3 = (quads[:, k, :] for k in range(4))
    e = p1 - p0
    f = p3 - p0
    g = p0 - p1 + p2 - p3
    h = points - p0
    k2 = _cross(g[:, 0], g[:, 1], f[:, 0], f[:, 1])
    k1 = _cross(e[:, 0], e[:, 1], f[:, 0], f[:, 1]) + _cross(h[:, 0], h[:, 1], g[:, 0], g[:, 1])
    k0 = _cross(h[:, 0], h[:, 1], e[:, 0], e[:, 1])
    scale = np.abs(k1) + np.abs(k2) + np.abs(k0) + 1e-300
    linear = np.abs(k2) <= 1e-12 * scale
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = k1 * k1 - 4 * k0 * k2
        root = np.sqrt(np.where(disc >= 0, disc, np.nan))
        # numerically stable pair of roots
        qq = -0.5 * (k1 + np.copysign(root, k1))
        va = np.where(linear, -k0 / k1, qq / k2)
        vb = np.where(linear, np.nan, k0 / qq)

        def u_of(v):
            den_x = e[:, 0] + g[:, 0] * v
            den_y = e[:, 1] + g[:, 1] * v
            use_x = np.abs(den_x) >= np.abs(den_y)
            num = np.where(use_x, h[:, 0] - f[:, 0] * v, h[:, 1] - f[:, 1] * v)
            return num / np.where(use_x, den_x, den_y)

        ua, ub = u_of(va), u_of(vb)

    def distance(u, v):
        du = np.maximum(np.maximum(-u, u - 1), 0)
        dv = np.maximum(np.maximum(-v, v - 1), 0)
        d = du + dv
        return np.where(np.isfinite(d), d, np.inf)

    pick_b = distance(ub, vb) < distance(ua, va)
    u = np.where(pick_b, ub, ua)
    v = np.where(pick_b, vb, va)
    # one Newton step polishes the closed form where it lost digits
    u, v = _newton(quads, points, u, v)
    return u, v


def _newton(quads, points, u, v, steps: int = 2):
    p0, p1, p2, p3 = (quads[:, k, :] for k in range(4))
    for _ in range(steps):
        ok = np.isfinite(u) & np.isfinite(v)
        uu, vv = np.where(ok, u, 0.0)[:, None], np.where(ok, v, 0.0)[:, None]
        pos = (1 - uu) * (1 - vv) * p0 + uu * (1 - vv) * p1 + uu * vv * p2 + (1 - uu) * vv * p3
        du = (1 - vv) * (p1 - p0) + vv * (p2 - p3)
        dv = (1 - uu) * (p3 - p0) + uu * (p2 - p1)
        r = points - pos
        det = du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            su = (r[:, 0] * dv[:, 1] - r[:, 1] * dv[:, 0]) / det
            sv = (du[:, 0] * r[:, 1] - du[:, 1] * r[:, 0]) / det
        good = ok & np.isfinite(su) & np.isfinite(sv)
        u = np.where(good, u + su, u)
        v = np.where(good, v + sv, v)
    return u, v


@dataclass(frozen=True, eq=False)
class Warp:
    """A deformation of ``grid``: moving-photo pixels to reference-frame pixels.

    Each source cell is mapped bilinearly onto its deformed quad.  Build one with
    :meth:`from_vertices`, or get one from :meth:`asapcore.Warper.solve`.

    Attributes
    ----------
    grid : the source grid (over the moving photo).
    vertices : ndarray of shape (n_vertices, 2), the deformed grid (read-only).
    energy : ``h^* L h`` of the solve (NaN when unknown).
    residuals : mapping constraint id -> largest distance (px) between where the constraint
        wants its samples and where they are.
    solve_time_ms : wall time of the solve that made this warp.
    conflicts : mapping constraint id -> miss (px) of the constraints that contradict each
        other (met in the least-squares sense instead); empty when all hold.
    """

    grid: Grid
    vertices: np.ndarray
    energy: float = float("nan")
    residuals: Mapping = field(default_factory=dict)
    solve_time_ms: float = float("nan")
    info: Mapping = field(default_factory=dict)
    conflicts: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        v = np.array(self.vertices, dtype=float, copy=True)
        if v.shape != (self.grid.n_vertices, 2):
            raise ValueError(f"vertices must have shape ({self.grid.n_vertices}, 2), got {v.shape}")
        if not np.all(np.isfinite(v)):
            raise ValueError("warp vertices must be finite")
        v.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "residuals", MappingProxyType(dict(self.residuals)))
        object.__setattr__(self, "info", MappingProxyType(dict(self.info)))
        object.__setattr__(self, "conflicts", MappingProxyType(dict(self.conflicts)))

    @classmethod
    def from_vertices(cls, grid: Grid, vertices: np.ndarray, **kwargs) -> Warp:
        return cls(grid, vertices, **kwargs)

    @classmethod
    def identity(cls, grid: Grid) -> Warp:
        return cls(grid, grid.vertices, energy=0.0)

    # --- geometry --------------------------------------------------------------------------
    @cached_property
    def quads(self) -> np.ndarray:
        """ndarray of shape (n_cells, 4, 2): the deformed cells."""
        return self.vertices[self.grid.cells]

    @cached_property
    def folded_cells(self) -> np.ndarray:
        """Indices of cells whose image folds over (Jacobian <= 0 somewhere)."""
        return np.flatnonzero(_lattice_jacobians(self.vertices, self.grid).min(axis=0)
                              <= 1e-12 * self.grid.cell_size**2)

    @property
    def max_residual(self) -> float:
        return max(self.residuals.values(), default=0.0)

    def bounds(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the deformed grid."""
        lo = self.vertices.min(axis=0)
        hi = self.vertices.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    # --- mapping ---------------------------------------------------------------------------
    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Map moving-photo points (n, 2) into the reference frame (n, 2).

        Points outside the grid use the bilinear map of the nearest cell extended.
        """
        p = np.asarray(points, dtype=float)
        shape = p.shape
        index, weight = self.grid.interpolation(p.reshape(-1, 2))
        out = np.einsum("nk,nkd->nd", weight, self.vertices[index])
        return out.reshape(shape)

    def inverse(self, points: np.ndarray) -> np.ndarray:
        """Map reference-frame points (n, 2) back into the moving photo (n, 2).

        Each point is located in the deformed cell that covers it and its bilinear map is
        inverted.  Points no cell covers get NaN.  Where cells fold over, the first covering
        cell (lowest index) wins.
        """
        p = np.asarray(points, dtype=float)
        shape = p.shape
        q = p.reshape(-1, 2)
        cell, u, v = self._locate_deformed(q)
        out = np.full_like(q, np.nan)
        ok = cell >= 0
        g = self.grid
        ci = cell[ok] % g.nx
        cj = cell[ok] // g.nx
        out[ok, 0] = g.origin[0] + (ci + u[ok]) * g.cell_size
        out[ok, 1] = g.origin[1] + (cj + v[ok]) * g.cell_size
        return out.reshape(shape)

    # --- the transform interface (asapcore.transforms.transform) -----------------------------
    @property
    def grid_warp(self) -> Warp:
        """The quad-grid capability of the interface: a Warp is its own grid (the render's fast path)."""
        return self

    def sample_map(self, r0: int, r1: int, width: int, scale: float = 1.0) -> np.ndarray:
        """Moving-photo positions sampled by output rows ``r0:r1``: float32 (rows, width, 2).

        NaN where no cell covers the pixel centre; the output pixel ``(x_o, y_o)`` shows the
        reference point ``((x_o + 0.5) / scale - 0.5, (y_o + 0.5) / scale - 0.5)``.  The renderer
        rasterises the cells instead (the same positions, faster); this is the interface's
        per-point answer.
        """
        xs = (np.arange(width) + 0.5) / scale - 0.5
        ys = (np.arange(r0, r1) + 0.5) / scale - 0.5
        q = np.empty((r1 - r0, width, 2))
        q[..., 0] = xs[None, :]
        q[..., 1] = ys[:, None]
        return self.inverse(q).astype(np.float32)

    @cached_property
    def _buckets(self):
        """A uniform bucket grid over the deformed cells' bounding boxes."""
        quads = self.quads
        lo = quads.min(axis=1)
        hi = quads.max(axis=1)
        x0, y0 = lo.min(axis=0)
        x1, y1 = hi.max(axis=0)
        size = max(float(np.median(hi - lo)), 1e-9)
        nbx = max(1, min(4096, int(np.ceil((x1 - x0) / size)) + 1))
        nby = max(1, min(4096, int(np.ceil((y1 - y0) / size)) + 1))
        size_x = max((x1 - x0) / nbx, 1e-12)
        size_y = max((y1 - y0) / nby, 1e-12)
        bx0 = np.clip(((lo[:, 0] - x0) / size_x).astype(np.int64), 0, nbx - 1)
        bx1 = np.clip(((hi[:, 0] - x0) / size_x).astype(np.int64), 0, nbx - 1)
        by0 = np.clip(((lo[:, 1] - y0) / size_y).astype(np.int64), 0, nby - 1)
        by1 = np.clip(((hi[:, 1] - y0) / size_y).astype(np.int64), 0, nby - 1)
        wx = bx1 - bx0 + 1
        wy = by1 - by0 + 1
        counts = wx * wy
        cell_of = np.repeat(np.arange(len(quads)), counts)
        start = np.repeat(np.cumsum(counts) - counts, counts)
        k = np.arange(len(cell_of)) - start
        bx = bx0[cell_of] + k % wx[cell_of]
        by = by0[cell_of] + k // wx[cell_of]
        bucket = by * nbx + bx
        order = np.lexsort((cell_of, bucket))
        bucket, cell_of = bucket[order], cell_of[order]
        indptr = np.searchsorted(bucket, np.arange(nbx * nby + 1))
        return (x0, y0, size_x, size_y, nbx, nby, indptr, cell_of)

    def _locate_deformed(self, q: np.ndarray):
        x0, y0, sx, sy, nbx, nby, indptr, cell_of = self._buckets
        n = len(q)
        cell = np.full(n, -1, dtype=np.int64)
        uu = np.full(n, np.nan)
        vv = np.full(n, np.nan)
        bx = np.floor((q[:, 0] - x0) / sx)
        by = np.floor((q[:, 1] - y0) / sy)
        inside = (bx >= -1) & (bx <= nbx) & (by >= -1) & (by <= nby) & np.isfinite(bx) & np.isfinite(by)
        bx = np.clip(np.nan_to_num(bx), 0, nbx - 1).astype(np.int64)
        by = np.clip(np.nan_to_num(by), 0, nby - 1).astype(np.int64)
        bucket = by * nbx + bx
        idx = np.flatnonzero(inside)
        if len(idx) == 0:
            return cell, uu, vv
        start = indptr[bucket[idx]]
        count = indptr[bucket[idx] + 1] - start
        pt = np.repeat(idx, count)
        cand = cell_of[np.repeat(start, count) + (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count))]
        u, v = inverse_bilinear(self.quads[cand], q[pt])
        tol = 1e-9
        hit = (u >= -tol) & (u <= 1 + tol) & (v >= -tol) & (v <= 1 + tol)
        pt, cand, u, v = pt[hit], cand[hit], u[hit], v[hit]
        # first (lowest-index) covering cell per point
        order = np.lexsort((cand, pt))
        pt, cand, u, v = pt[order], cand[order], u[order], v[order]
        first = np.ones(len(pt), dtype=bool)
        first[1:] = pt[1:] != pt[:-1]
        pt, cand, u, v = pt[first], cand[first], u[first], v[first]
        cell[pt] = cand
        uu[pt] = np.clip(u, 0.0, 1.0)
        vv[pt] = np.clip(v, 0.0, 1.0)
        return cell, uu, vv
