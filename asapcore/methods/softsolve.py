"""Grid warps with exact or *soft* line constraints, plain or as a deviation from a homography.

The evaluation measured these two variants with this code before they were wired into the engine;
the registry's ``auto`` method (:mod:`.auto`) scores its candidates with :func:`loo_misses`:

* **soft constraints** with a stated precision ``sigma`` (px): minimise
  ``delta^T M delta + |C x - d|^2 / sigma^2`` instead of imposing ``C x = d``.
* **AAAP-H**: the unknown is the deviation ``delta = x - h`` from ``h``, the grid mapped by
  the best-fit global homography of the constraints; the energy is that of ``delta``, so a
  pure homography costs nothing and the grid only bends where the lines disagree with it.

Both keep the engine's factorisation.  With ``K = M + E^T E`` (``E`` pins two corners, so
``E K^-1 E^T = I``) and ``N`` the similarity null space of ``M``, the minimiser is

    delta = K^-1 C^T lam + N a,
    [[C K^-1 C^T + sigma^2 I, C N], [(C N)^T, 0]] [lam; a] = [r; 0],

with ``r = d - C x0`` (``x0`` the undeformed grid, or ``h``).  Soft constraints only add
``sigma^2`` to the diagonal of the dense Schur block; ``sigma = 0`` is the exact solve.
Derivation: the stationarity conditions are ``M delta = C^T lam`` and
``C delta + sigma^2 lam = r`` (``lam = (r - C delta) / sigma^2``).
"""
from __future__ import annotations

import warnings

import numpy as np
import scipy.sparse as sp
from scipy.linalg import LinAlgWarning, lu_factor, lu_solve

from ..mesh.assembly import assemble_grid, real_form
from ..mesh.grid import Grid
from ..solve.constraints import compile_constraint
from ..solve.factor import SPDFactor
from ..solve.solver import constraint_rows
from ..transforms.grid_warp import Warp

__all__ = ["GridModel", "fit_homography", "homography_points"]


def homography_points(pairs, points=()) -> tuple[np.ndarray, np.ndarray]:
    """Point correspondences a global homography is fitted to: line endpoints and points."""
    src, dst = [], []
    for p in pairs:
        if getattr(p, "reference", None) is None:
            continue
        src += [p.moving[0], p.moving[1]]
        dst += [p.reference[0], p.reference[1]]
    for p in points:
        src.append(p.moving)
        dst.append(p.reference)
    return np.array(src, dtype=float).reshape(-1, 2), np.array(dst, dtype=float).reshape(-1, 2)


def fit_homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Least-squares homography ``dst ~ H src`` (normalised DLT, then reprojection refinement).

    Fewer than four correspondences give the best similarity (two or three) or a translation.
    """
    import cv2

    src = np.asarray(src, dtype=float)
    dst = np.asarray(dst, dtype=float)
    if len(src) >= 4:
        H, _ = cv2.findHomography(src, dst, 0)
        if H is not None and np.all(np.isfinite(H)):
            return H / H[2, 2]
    if len(src) >= 2:
        A, _ = cv2.estimateAffinePartial2D(src, dst, method=cv2.LMEDS)
        if A is not None:
            return np.vstack([A, [0, 0, 1]])
    t = (dst - src).mean(axis=0) if len(src) else np.zeros(2)
    return np.array([[1, 0, t[0]], [0, 1, t[1]], [0, 0, 1.0]])


def _saddle_solve(S: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``S^-1 b``; exact constraints repeated (two lines pinning one shared vertex) make ``S``
    singular but consistent, and then the least-norm solution is the minimiser."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", LinAlgWarning)
        try:
            sol = lu_solve(lu_factor(S), b)
            if np.all(np.isfinite(sol)) and np.linalg.norm(S @ sol - b) <= 1e-8 * (1 + np.linalg.norm(b)):
                return sol
        except (LinAlgWarning, ValueError, np.linalg.LinAlgError):
            pass
    return np.linalg.lstsq(S, b, rcond=1e-12)[0]


class GridModel:
    """The factorised energy of one grid, solving exact or soft constraints cheaply.

    Parameters
    ----------
    grid : the grid over the moving photo.
    alpha, beta : the square-cell energy (AAAP: beta small; ASAP: beta = 3).
    samples_per_cell : line sampling density, as the engine's.
    """

    def __init__(self, grid: Grid, alpha: float = 1.0, beta: float = 1e-3, samples_per_cell: float = 1.0):
        self.grid = grid
        self.alpha, self.beta = float(alpha), float(beta)
        self.samples_per_cell = float(samples_per_cell)
        n = grid.n_vertices
        self.n = n
        self.M = real_form(assemble_grid(grid, alpha, beta))
        gx, gy = grid.vertices[:, 0], grid.vertices[:, 1]
        one, zero = np.ones(n), np.zeros(n)
        basis = np.stack([np.r_[one, zero], np.r_[zero, one], np.r_[gx, gy], np.r_[-gy, gx]], axis=1)
        self.N, _ = np.linalg.qr(basis)
        pins = np.array([0, n, n - 1, 2 * n - 1])
        E = sp.coo_matrix((np.ones(4), (np.arange(4), pins)), shape=(4, 2 * n))
        self.factor = SPDFactor((self.M + E.T @ E).tocsr())
        self.g = np.r_[gx, gy]

    @property
    def box(self):
        g = self.grid
        x0, y0 = g.origin
        return (x0, y0, x0 + g.nx * g.cell_size, y0 + g.ny * g.cell_size)

    def rows(self, pairs, points=()):
        """``C`` (m, 2n), ``d`` (m,) and the owning constraint index of every row."""
        compiled = [compile_constraint(c, self.box, self.grid.cell_size, self.samples_per_cell)
                    for c in list(pairs) + list(points)]
        C, d, _ = constraint_rows(self.grid, compiled)
        owner = np.concatenate([np.full(len(cc.d), k) for k, cc in enumerate(compiled)]) if compiled else np.zeros(0, int)
        return C, d, owner

    def prepare(self, C: sp.csr_matrix) -> Prepared:
        """Everything about rows ``C`` that a solve with any subset of them reuses."""
        G = self.factor.solve(np.asarray(C.T.todense()))  # K^-1 C^T, (2n, m)
        return Prepared(self, C, G, np.asarray(C @ G), np.asarray(C @ self.N))

    def base(self, H: np.ndarray | None) -> np.ndarray:
        """The starting positions ``x0``: the grid itself, or the grid mapped by ``H``."""
        if H is None:
            return self.g
        v = self.grid.vertices
        q = np.c_[v, np.ones(len(v))] @ H.T
        w = q[:, 2:3]
        if np.any(w <= 1e-6):  # the homography sends part of the grid beyond the horizon
            w = np.maximum(w, 1e-6)
        p = q[:, :2] / w
        return np.r_[p[:, 0], p[:, 1]]


class Prepared:
    """Rows of one constraint set with their Green's functions (see :meth:`GridModel.prepare`)."""

    def __init__(self, model: GridModel, C, G, A, CN):
        self.model, self.C, self.G, self.A, self.CN = model, C, G, A, CN

    def solve(self, d: np.ndarray, sigma: float = 0.0, H: np.ndarray | None = None,
              keep: np.ndarray | None = None) -> np.ndarray:
        """Vertex positions (n, 2) of the warp.

        Parameters
        ----------
        d : right-hand sides of all rows.
        sigma : precision in px (0: exact constraints).
        H : solve as the deviation from this homography (AAAP-H), or None.
        keep : boolean mask of the rows to use (leave-one-out), default all.
        """
        m = self.model
        rows = np.arange(len(d)) if keep is None else np.flatnonzero(keep)
        x0 = m.base(H)
        r = d[rows] - self.C[rows] @ x0
        A = self.A[np.ix_(rows, rows)] + (sigma**2) * np.eye(len(rows))
        B = self.CN[rows]
        k = B.shape[1]
        S = np.block([[A, B], [B.T, np.zeros((k, k))]])
        sol = _saddle_solve(S, np.r_[r, np.zeros(k)])
        lam, a = sol[: len(rows)], sol[len(rows):]
        delta = self.G[:, rows] @ lam + m.N @ a
        x = x0 + delta
        return np.c_[x[: m.n], x[m.n:]]

    def warp(self, vertices: np.ndarray) -> Warp:
        return Warp.from_vertices(self.model.grid, vertices)


def loo_misses(prep: Prepared, d: np.ndarray, owner: np.ndarray, sigma: float = 0.0, bases=None) -> np.ndarray:
    """Leave-one-constraint-out misses of every row: each constraint predicted from the others.

    The saddle matrix ``S`` of all rows is inverted once; dropping the rows ``R`` of one
    constraint then costs a solve of size ``|R|`` (the inverse of a principal submatrix is
    ``(S^-1)_kk - (S^-1)_kR ((S^-1)_RR)^-1 (S^-1)_Rk``), so the whole leave-one-out costs about
    one solve.  ``bases``: per constraint, the starting positions ``x0`` to use when it is left
    out (AAAP-H refits its homography without it), or None for the undeformed grid.

    Returns the (m,) misses ``C x - d`` of each row in the solve that left its constraint out.
    """
    m = len(d)
    k = prep.CN.shape[1]
    S = np.block([[prep.A + sigma**2 * np.eye(m), prep.CN], [prep.CN.T, np.zeros((k, k))]])
    Sinv = np.linalg.pinv(S, rcond=1e-12) if sigma == 0 else np.linalg.inv(S)
    out = np.zeros(m)
    for c in np.unique(owner):
        R = np.flatnonzero(owner == c)
        keep = np.r_[np.flatnonzero(owner != c), m + np.arange(k)]
        x0 = prep.model.g if bases is None or bases[c] is None else bases[c]
        Cx0 = prep.C @ x0
        b = np.r_[d - Cx0, np.zeros(k)][keep]
        Skk, SkR = Sinv[np.ix_(keep, keep)], Sinv[np.ix_(keep, R)]
        y = Skk @ b - SkR @ np.linalg.solve(Sinv[np.ix_(R, R)], SkR.T @ b)
        nk = len(keep) - k
        lam, a = y[:nk], y[nk:]
        rows = keep[:nk]
        out[R] = Cx0[R] + prep.A[np.ix_(R, rows)] @ lam + prep.CN[R] @ a - d[R]
    return out
