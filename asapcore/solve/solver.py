"""The prefactored, exact constrained solve (paper sections 3.5 and 3.6).

Problem (4): minimise ``x^T M x`` over the real 2n vertex coordinates ``x`` subject to
``C x = d``, where ``M`` is the real form of ``L(alpha, beta)``.  We solve for the displacement
``delta = x - g`` from the undeformed grid ``g`` (``M g = 0``, so the energy is
``delta^T M delta``); border conditions fix some coordinates of ``delta`` to zero.

``M`` is singular (free border): its null space ``N`` holds the four similarity motions.
Following the idea of Jacobson's extension of the Schur complement trick, we factor the
positive definite ``K = M + E^T E`` (``E`` picks both coordinates of two vertices), for which
``E K^-1 E^T = I``; this makes the exact solution

    delta = K^-1 C^T lam + N a,   [[C K^-1 C^T, C N], [(C N)^T, 0]] [lam; a] = [r; 0]

with ``r = d - C g``.  No regularisation enters: the result is the minimiser of problem (4).
When the constraints leave part of the similarity freedom open (none, or one point), the
remaining null-space motion is chosen to move the grid least (smallest ``|N^T delta|``).

What is kept between solves
---------------------------
``Gamma``: the entries of ``K^-1`` between every grid coordinate that some constraint touches
(one sparse solve per new vertex, two when the border breaks the quarter-turn symmetry).
``A0`` blocks: ``C0_k K^-1 C0_l^T`` for the samples of each pair of constraints, keyed by the
moving-side geometry.  A reference-side edit changes only the rows ``T`` applied to the samples,
so it costs small dense products, a dense factorisation of size (number of rows), and one
back-substitution with the sparse factor for the final vertex positions.  A moving-side edit
adds the solves for the vertices its new samples touch that were not touched before.
During a drag (the same constraint edited on consecutive solves) the factor of all other rows
is kept too, and only the dragged constraint's Schur complement is factored.

Accuracy: ``K^-1`` has large entries as beta -> 0 (the nearly affine modes are soft), so the
back-substitution may miss the rows by more than the solve's own rounding (1e-4 px at 201^2
vertices, beta 1e-3).  Iterative refinement with the same factors (one more back-substitution
each) runs until every row holds to ``ROW_TOLERANCE``.
"""
from __future__ import annotations

import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

from .. import limits
from ..errors import ConstraintConflict, UnstableSolve
from ..mesh.assembly import assemble_grid, real_form
from ..mesh.grid import Grid
from ..transforms.grid_warp import Warp, corner_jacobians
from .constraints import BORDER_CONDITIONS, CompiledConstraint, Constraint, check_ids, compile_constraint
from .factor import SPDFactor

__all__ = ["Warper", "fixed_dofs", "constraint_rows"]

_controller = None


def _trsolve(U: np.ndarray, b: np.ndarray, trans: int = 0) -> np.ndarray:
    """``U^-1 b`` (or ``U^-T b``) for upper-triangular ``U``: LAPACK directly, it is called often."""
    if U.shape[0] == 0:
        return np.zeros_like(b, dtype=float)
    x, info = lapack.dtrtrs(U, b, lower=0, trans=trans)
    _check_info("dtrtrs", info)
    return x


def _check_info(routine: str, info: int) -> None:
    """LAPACK's ``info``: < 0 is a bad argument (our bug), > 0 a singular triangle."""
    if info < 0:
        raise RuntimeError(f"LAPACK {routine}: argument {-info} is invalid")
    if info > 0 and routine != "dpstrf":  # dpstrf's info = 1 only says "rank deficient"
        raise np.linalg.LinAlgError(f"LAPACK {routine}: the matrix is singular (info {info})")


def _pivoted_cholesky(A: np.ndarray, rtol: float | None = None):
    """Rank-revealing Cholesky ``P^T A P = U^T U`` of a positive semidefinite ``A``.

    The threshold is the numerical rank of ``A`` at its own rounding: a pivot below
    ``m * eps * max(diag A)`` cannot be told from zero in double precision (LAPACK's default
    rule, written out so that it is visible).  Returns ``(U, kept, dropped)`` (positions in A).
    """
    m = A.shape[0]
    diag_max = float(np.max(np.diag(A))) if m else 0.0
    if not diag_max > 0:
        return np.zeros((0, 0)), np.zeros(0, dtype=np.int64), np.arange(m)
    tol = (RANK_RTOL if rtol is None else rtol) * m * diag_max
    c, piv, rank, info = lapack.dpstrf(A, tol=tol, lower=0)
    _check_info("dpstrf", info)
    piv = piv[:m] - 1
    return np.triu(c[:rank, :rank]), piv[:rank], piv[rank:]


#: largest miss (px) of a constraint row accepted without another refinement step
ROW_TOLERANCE = 2e-6
#: a row farther than this (relative to its norm) from the span of the others is independent in
#: double precision: 1e4 machine epsilons, well clear of the rounding of a least-squares fit
PROMOTE_RTOL = 1e4 * float(np.finfo(float).eps)
#: most refinement (GMRES) steps before the dependent rows are judged
REFINE_STEPS = 24
#: relative pivot (per row of A) below which a row is numerically dependent: machine epsilon
RANK_RTOL = float(np.finfo(float).eps)
#: a dependent row that misses by more than this (px) is a contradiction.  A hundredth of a
#: pixel: invisible even at 8x zoom (1/12 of a screen pixel), and 10^4 times the solve's own
#: rounding (1e-6 px), so rounding never reads as a conflict and no visible miss goes unnamed.
VISIBLE_PX = 0.01
#: when an exact solve is meaningless (see ``Warper._check_meaningful``), it is redone with rows
#: closer than this to a combination of other rows counted as dependent (the rows' own metric:
#: a bilinear sample's weights, so a fraction of a cell).  Two samples a thousandth of a cell
#: apart are one point to the warp; meeting both exactly turns any difference of their targets
#: into a stretch of (difference / gap), and with beta -> 0 the factor of A cannot hold it
#: (cond(A) 4e15 on street B with 16 linear lines, beta 1e-2: vertices at 1.7e12 px).
DEPENDENT_GAP = 1e-3
#: also redo an exact solve that folds while near-dependent rows exist (noisy lines sharing an
#: end).  Off: on consistent scenes with a held border that retry reported false conflicts of
#: 0.02 px (tests/test_robustness.py); only meaningless solves are redone until it can tell them apart.
RETRY_FOLDS = False
#: a warp with a vertex farther than this many photo sizes from the photo is no answer.  Exact
#: rows can legitimately stretch far (a 0.5 px segment sent to a long reference: 260 sizes,
#: test_limits); the street B blow-up was 2e9 sizes
MAX_EXTENT = 1000.0


def _single_thread_blas():
    """Context limiting BLAS to one thread (threadpoolctl; about 13 us to enter)."""
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")


def _check_precision(precision):
    if precision is None:
        return None
    try:
        value = float(precision)
    except (TypeError, ValueError):
        raise ValueError(f"precision must be None or a positive number of pixels, got {precision!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"precision must be None or a positive number of pixels, got {precision!r}")
    return value


def fixed_dofs(grid: Grid, border: str) -> np.ndarray:
    """Real coordinates (x block then y block) held in place by a border condition.

    ``fixed``: both coordinates of every border vertex.  ``sliding``: the coordinate across
    the border (x on the left and right sides, y on the top and bottom), so border vertices
    slide along their straight border line; corners keep both.
    """
    if border not in BORDER_CONDITIONS:
        raise ValueError(f"unknown border condition {border!r} (expected one of {', '.join(BORDER_CONDITIONS)})")
    n = grid.n_vertices
    if border == "free":
        return np.zeros(0, dtype=np.int64)
    b = grid.border_vertices
    if border == "fixed":
        return np.concatenate([b, b + n])
    jj, ii = np.divmod(np.arange(n), grid.nx + 1)
    xs = np.flatnonzero((ii == 0) | (ii == grid.nx))
    ys = np.flatnonzero((jj == 0) | (jj == grid.ny))
    return np.concatenate([xs, ys + n])


@dataclass
class _Samples:
    """Moving-side data of one constraint: where its samples sit in the grid."""

    vertices: np.ndarray  # (V,) unique grid vertices touched
    dofs: np.ndarray  # (2V,) their real coordinates, ordered (v0x, v0y, v1x, v1y, ...)
    Wd: np.ndarray  # (2s, 2V): sample coordinates as combinations of those dofs
    index: np.ndarray  # (s, 4)
    weight: np.ndarray  # (s, 4)
    gamma_index: np.ndarray | None = None  # rows of Gamma for ``dofs``, valid for gamma_epoch
    gamma_epoch: int = -1


@dataclass
class _Rows:
    """One constraint's rows: on vertex coordinates, on the null space, and as sparse T."""

    R: np.ndarray  # (m_k, 2V)
    B: np.ndarray  # (m_k, nnull)
    rhs: np.ndarray  # (m_k,) d - C g: what the displacement must do
    t_row: np.ndarray
    t_col: np.ndarray
    t_val: np.ndarray


def _samples(grid: Grid, points: np.ndarray) -> _Samples:
    n = grid.n_vertices
    index, weight = grid.interpolation(points)
    verts, local = np.unique(index, return_inverse=True)
    local = local.reshape(index.shape)
    s, nv = len(points), len(verts)
    wd = np.zeros((2 * s, 2 * nv))
    rows = np.repeat(np.arange(s), 4)
    np.add.at(wd, (2 * rows, 2 * local.ravel()), weight.ravel())
    np.add.at(wd, (2 * rows + 1, 2 * local.ravel() + 1), weight.ravel())
    dofs = np.stack([verts, verts + n], axis=1).ravel()
    return _Samples(verts, dofs, wd, index, weight)


def constraint_rows(grid: Grid, compiled: Sequence[CompiledConstraint]) -> tuple[sp.csr_matrix, np.ndarray, list]:
    """The global sparse rows ``C x = d`` of compiled constraints (for checks and baselines).

    Returns ``C`` of shape (m, 2n), ``d`` of shape (m,), and the owning id of each row.
    """
    blocks, rhs, owners = [], [], []
    n = grid.n_vertices
    for cc in compiled:
        smp = _samples(grid, cc.samples)
        local = sp.csr_matrix(cc.T @ smp.Wd)
        cols = smp.dofs[local.indices]
        blocks.append(sp.csr_matrix((local.data, cols, local.indptr), shape=(local.shape[0], 2 * n)))
        rhs.append(cc.d)
        owners += [cc.id] * len(cc.d)
    if not blocks:
        return sp.csr_matrix((0, 2 * n)), np.zeros(0), []
    return sp.vstack(blocks, format="csr"), np.concatenate(rhs), owners


class Warper:
    """Everything about one (grid, alpha, beta, border) that does not depend on constraints.

    Parameters
    ----------
    grid : Grid over the moving photo.
    alpha, beta : float
        The square-cell energy ``S = alpha a a^* + beta b b^*``; both must be positive (the
        AAAP limit is approached with beta in [1e-4, 1e-2]).
    border : {"free", "fixed", "sliding"}
    samples_per_cell : default sampling density of line constraints.
    matrix : optional Hermitian ``L`` over the grid's vertices to use instead of the square-cell
        energy (e.g. :func:`asapcore.mesh.assembly.assemble_triangles` on the grid's triangulation,
        the triangle ASAP the paper compares with).  Its null space must be the similarity
        motions; alpha and beta are then only labels.

    Notes
    -----
    :meth:`solve` takes the complete current list of constraints every time and works out
    itself what changed since earlier solves.  A Warper is not thread-safe: use one per thread.
    """

    #: keep at most this many vertices' Green's-function entries between solves
    max_cached_vertices = 3000  # Gamma is (2 x this)^2 doubles: 288 MB at most
    #: vertices whose Green's functions are solved in one batch
    solve_chunk = 32
    #: rows nearer than this to others count as dependent (None: rounding); see solve's retry
    _gap = None
    #: keep rows that the Gram rank calls independent but A cannot resolve (see _factor_rows)
    _keep_unresolved = True
    #: the last exact factor had such rows
    _a_unresolved = False

    def __init__(
        self,
        grid: Grid,
        alpha: float = 1.0,
        beta: float = 1e-3,
        border: str = "free",
        samples_per_cell: float = 1.0,
        backend: str | None = None,
        matrix=None,
        precision: float | None = None,
    ):
        t0 = time.perf_counter()
        self.precision = _check_precision(precision)
        if not (np.isfinite(alpha) and alpha > 0):
            raise ValueError(f"alpha must be positive, got {alpha}")
        if not (np.isfinite(beta) and beta > 0):
            raise ValueError(
                f"beta must be positive, got {beta}: at beta = 0 the energy has a null space as large as the "
                "border (section 3.2); use beta in [1e-4, 1e-2] for AAAP"
            )
        if not (np.isfinite(samples_per_cell) and samples_per_cell > 0):
            raise ValueError("samples_per_cell must be positive")
        self.grid = grid
        self.alpha = float(alpha)
        self.beta = float(beta)
        self.border = border
        self.samples_per_cell = float(samples_per_cell)
        n = grid.n_vertices
        self._n = n
        if matrix is None:
            self.M = real_form(assemble_grid(grid, self.alpha, self.beta))
        else:
            if matrix.shape != (n, n):
                raise ValueError(f"matrix must be {n} x {n} (the grid's vertices), got {matrix.shape}")
            self.M = real_form(sp.csr_matrix(matrix))
        self._g = np.concatenate([grid.vertices[:, 0], grid.vertices[:, 1]])
        fixed = fixed_dofs(grid, border)
        is_free = np.ones(2 * n, dtype=bool)
        is_free[fixed] = False
        self._free = np.flatnonzero(is_free)
        self._free_pos = np.full(2 * n, -1, dtype=np.int64)
        self._free_pos[self._free] = np.arange(len(self._free))
        # Quarter-turn symmetry: K^-1 commutes with J when the fixed set is J-invariant.
        self._j_symmetric = bool(np.array_equal(is_free[:n], is_free[n:]))
        if border == "free":
            gx, gy = grid.vertices[:, 0], grid.vertices[:, 1]
            one, zero = np.ones(n), np.zeros(n)
            basis = np.stack(
                [np.r_[one, zero], np.r_[zero, one], np.r_[gx, gy], np.r_[-gy, gx]], axis=1
            )
            self._N, _ = np.linalg.qr(basis)
            pins = np.array([0, n, n - 1, 2 * n - 1])  # both coordinates of two opposite corners
            E = sp.coo_matrix((np.ones(4), (np.arange(4), pins)), shape=(4, 2 * n))
            K = (self.M + E.T @ E).tocsr()
        else:
            self._N = np.zeros((2 * n, 0))
            K = self.M.tocsr()
        t1 = time.perf_counter()
        Kff = K[self._free][:, self._free]
        self._factor = SPDFactor(Kff, backend)
        t2 = time.perf_counter()
        self.assembly_ms = (t1 - t0) * 1e3
        self.factor_ms = (t2 - t1) * 1e3
        # caches
        self._slot: dict[int, int] = {}
        self._gamma = np.zeros((0, 0))
        self._samples_cache: dict[tuple, _Samples] = {}
        self._compiled_cache: dict[Constraint, CompiledConstraint] = {}
        self._a0_cache: dict[tuple, np.ndarray] = {}
        self._a0_full: dict[tuple, np.ndarray] = {}
        self._rows_cache: dict[Constraint, _Rows] = {}
        self._last_compiled = None
        self._last_changed = None
        self._a0_keys = None
        self._gamma_reset = False
        self._gamma_epoch = 0
        self._drag = None
        self.last_stats: dict = {}

    # --- sparse solves ---------------------------------------------------------------------
    def _solve_full(self, rhs: np.ndarray) -> np.ndarray:
        """``K^-1 rhs`` on the free coordinates, zero on the fixed ones; rhs (2n,) or (2n, k)."""
        out = np.zeros_like(rhs, dtype=float)
        out[self._free] = self._factor.solve(rhs[self._free])
        return out

    def _ensure_vertices(self, vertices: np.ndarray) -> int:
        """Add Green's-function entries for vertices not yet in ``Gamma``; returns the count."""
        new = [int(v) for v in np.unique(vertices) if int(v) not in self._slot]
        if not new:
            return 0
        if len(self._slot) + len(new) > self.max_cached_vertices:
            self._slot.clear()
            self._gamma = np.zeros((0, 0))
            self._a0_cache.clear()
            self._a0_full.clear()
            self._gamma_reset = True
            self._gamma_epoch += 1
            new = [int(v) for v in np.unique(vertices)]
        n = self._n
        old = len(self._slot)
        total = old + len(new)
        cap = self._gamma.shape[0] // 2
        if total > cap:
            grown = np.zeros((2 * max(total, 2 * cap, 64),) * 2)
            grown[: 2 * old, : 2 * old] = self._gamma[: 2 * old, : 2 * old]
            self._gamma = grown
        for k, v in enumerate(new):
            self._slot[v] = old + k
        verts = np.fromiter(self._slot.keys(), dtype=np.int64, count=total)
        slots = np.fromiter(self._slot.values(), dtype=np.int64, count=total)
        gamma_rows = np.empty(2 * total, dtype=np.int64)
        gamma_rows[0::2], gamma_rows[1::2] = 2 * slots, 2 * slots + 1
        dof_rows = np.empty(2 * total, dtype=np.int64)
        dof_rows[0::2], dof_rows[1::2] = verts, verts + n
        # in chunks: a dense right-hand side per vertex is 2n doubles (1.3 MB at 201^2)
        for lo in range(0, len(new), self.solve_chunk):
            chunk = np.asarray(new[lo : lo + self.solve_chunk])
            k = len(chunk)
            cols = np.empty((2 * n, 2 * k))
            if self._j_symmetric:
                rhs = np.zeros((2 * n, k))
                rhs[chunk, np.arange(k)] = 1.0
                colx = self._solve_full(rhs)
                cols[:, 0::2] = colx
                cols[:, 1::2] = np.concatenate([-colx[n:], colx[:n]])  # J colx
            else:
                rhs = np.zeros((2 * n, 2 * k))
                rhs[chunk, 2 * np.arange(k)] = 1.0
                rhs[chunk + n, 2 * np.arange(k) + 1] = 1.0
                cols = self._solve_full(rhs)
            new_idx = np.arange(2 * (old + lo), 2 * (old + lo + k))
            block = cols[dof_rows]  # (2 total, 2 k): entries at every kept vertex
            self._gamma[np.ix_(gamma_rows, new_idx)] = block
            self._gamma[np.ix_(new_idx, gamma_rows)] = block.T
        return len(new)

    def _gamma_index(self, smp: _Samples) -> np.ndarray:
        # slots only change when Gamma is rebuilt: keep the index with the samples until then
        if smp.gamma_epoch == self._gamma_epoch:
            return smp.gamma_index
        slots = np.array([self._slot[int(v)] for v in smp.vertices])
        out = np.empty(2 * len(slots), dtype=np.int64)
        out[0::2], out[1::2] = 2 * slots, 2 * slots + 1
        smp.gamma_index, smp.gamma_epoch = out, self._gamma_epoch
        return out

    # --- compiling constraints -------------------------------------------------------------
    def _compile(self, c: Constraint) -> CompiledConstraint:
        cc = self._compiled_cache.get(c)
        if cc is None:
            cc = compile_constraint(c, self.grid.extent, self.grid.cell_size, self.samples_per_cell)
            self._compiled_cache[c] = cc
        return cc

    def _sample_data(self, cc: CompiledConstraint) -> _Samples:
        smp = self._samples_cache.get(cc.moving_key)
        if smp is None:
            smp = _samples(self.grid, cc.samples)
            self._samples_cache[cc.moving_key] = smp
        return smp

    def _rows(self, c: Constraint, cc: CompiledConstraint, smp: _Samples) -> _Rows:
        rw = self._rows_cache.get(c)
        if rw is None:
            R = cc.T @ smp.Wd  # the rows on the coordinates of the vertices the samples touch
            t_row, t_col = np.nonzero(cc.T)
            rw = _Rows(
                R=R,
                B=R @ self._N[smp.dofs],
                rhs=cc.d - cc.T @ cc.samples.ravel(),
                t_row=t_row,
                t_col=t_col,
                t_val=cc.T[t_row, t_col],
            )
            self._rows_cache[c] = rw
        return rw

    # --- no collapse ---------------------------------------------------------------------
    def _collapses(self, compiled) -> bool:
        """Whether the only similarities that meet every row shrink the photo to one point.

        A similarity ``x(z) = t + s z`` meets the rows when ``G theta = d`` for ``theta =
        (t, s)``.  If the photo shrunk to a point (``s = 0``) is among the solutions and no
        solution has ``s != 0``, the least energy (zero) is only reached by collapsing: the
        rows fix no scale (two converging ``vertical`` lines, an ``on-line`` line alone).  When
        a non-degenerate similarity meets them (one point, one vertical line), the least-motion
        tie-break already picks it.
        """
        blocks = []
        for cc in compiled:
            p = cc.samples
            one, zero = np.ones(len(p)), np.zeros(len(p))
            basis = np.stack([np.c_[one, zero], np.c_[zero, one], p, np.c_[-p[:, 1], p[:, 0]]], axis=2)  # (s, 2, 4)
            blocks.append(cc.T @ basis.reshape(-1, 4))
        G = np.concatenate(blocks)
        d = np.concatenate([cc.d for cc in compiled])
        scale = max(1.0, float(np.abs(G).max()))
        theta, *_ = np.linalg.lstsq(G, d, rcond=None)
        if float(np.abs(G @ theta - d).max()) > VISIBLE_PX:
            return False  # no similarity meets the rows: they fix the shape, not only its scale
        _, sv, vt = np.linalg.svd(G, full_matrices=True)
        rank = int(np.sum(sv > 1e-9 * scale))
        free = vt[rank:]  # (4 - rank, 4): similarity parameters the rows leave free
        if free.shape[0] and float(np.abs(free[:, 2:]).max()) > 1e-9:
            return False  # a free direction changes s: a non-degenerate solution exists
        # every solution has the same s; collapse if that s is 0 (theta is minimum-norm)
        return float(np.hypot(theta[2], theta[3])) <= 1e-9

    def _scale_gauge(self):
        """The scaling motion ``n_s`` (unit, orthogonal to translations) and ``K^-1 n_s``."""
        if getattr(self, "_gauge_cache", None) is None:
            n_s = self._N[:, 2].copy()
            self._gauge_cache = (n_s, self._solve_full(n_s))
        return self._gauge_cache

    # --- the solve -------------------------------------------------------------------------
    def solve(
        self, constraints: Iterable[Constraint], *, strict: bool = False, precision: float | None | str = "warper"
    ) -> Warp:
        """Solve problem (4) for the given constraints and return the warp.

        Parameters
        ----------
        constraints : the complete current list.
        strict : raise :class:`ConstraintConflict` when the constraints contradict, instead of
            returning the least-squares warp with ``warp.conflicts`` filled in.
        precision : None (exact rows, the paper), a positive number of px (soft rows: the
            energy plus ``|C x - d|^2 / precision^2`` is minimised), or omitted to use the
            Warper's own ``precision``.

        Raises
        ------
        ConstraintError : a constraint is malformed (message names it).
        ConstraintConflict : only with ``strict``: the constraints cannot all hold (``ids``
            names those that miss visibly, largest miss first).
        """
        # The dense work is a few hundred rows: multi-threaded BLAS only adds hand-over cost
        # there, and under load (the GUI thread rendering) it was 10x slower (25 ms vs 1.8 ms
        # at 61^2), so the solve runs its BLAS on one thread.
        prec = self.precision if isinstance(precision, str) and precision == "warper" else _check_precision(precision)
        shift = 0.0 if prec is None else prec * prec
        constraints = list(constraints)
        with _single_thread_blas():
            try:
                return self._solve(constraints, strict, shift)
            except _NearDependent:
                pass
            except UnstableSolve:
                if shift:
                    raise
                if self._a_unresolved:
                    # rows A could not resolve were kept (see _factor_rows) and the result is
                    # meaningless: they are only independent by a hair; count them dependent
                    self._keep_unresolved = False
                    try:
                        return self._solve(constraints, strict, shift)
                    except UnstableSolve:
                        pass
                    finally:
                        self._keep_unresolved = True
            # The exact solve was meaningless (see _check_meaningful): rows the rounding-level
            # rank rule kept as independent were too close to hold.  Solve once more with rows
            # nearer than DEPENDENT_GAP counted as dependent: their misses are then shared in
            # least squares and named in ``conflicts``; if even that fails, the error stands.
            self._gap = DEPENDENT_GAP
            try:
                return self._solve(constraints, strict, shift)
            finally:
                self._gap = None

    def _solve(self, constraints: Iterable[Constraint], strict: bool = False, shift: float = 0.0) -> Warp:
        t_start = time.perf_counter()
        self._a_unresolved = False
        items = check_ids(constraints)
        compiled = [self._compile(c) for c in items]
        limits.check_solver_load([len(cc.samples) for cc in compiled], [])  # before any dense block
        smps = [self._sample_data(cc) for cc in compiled]
        limits.check_solver_load([], [s.vertices for s in smps])
        t_compile = time.perf_counter()
        keys = tuple(cc.moving_key for cc in compiled)
        if keys == self._a0_keys and not self._gamma_reset:
            new_vertices = 0  # same samples as the last solve: every vertex is in Gamma already
        else:
            all_vertices = np.concatenate([s.vertices for s in smps]) if smps else np.zeros(0, dtype=np.int64)
            new_vertices = self._ensure_vertices(all_vertices)
        t_gamma = time.perf_counter()
        fresh_blocks = 0
        a0_full = self._a0_full.get(keys)
        if a0_full is None:
            # sample-space matrix C0 K^-1 C0^T, assembled from blocks kept by moving geometry
            gidx = [self._gamma_index(s) for s in smps]
            sizes0 = [2 * len(cc.samples) for cc in compiled]
            off0 = np.concatenate([[0], np.cumsum(sizes0)]).astype(int)
            a0_full = np.empty((off0[-1], off0[-1]))
            for k in range(len(compiled)):
                missing = [l for l in range(k, len(compiled)) if (keys[k], keys[l]) not in self._a0_cache]
                if missing:
                    # one gather of Gamma for constraint k against every partner it lacks
                    cols = np.concatenate([gidx[l] for l in missing])
                    row_k = smps[k].Wd @ self._gamma[np.ix_(gidx[k], cols)]
                    start = dict(zip(missing, np.cumsum([0] + [len(gidx[l]) for l in missing[:-1]])))
                for l in range(k, len(compiled)):
                    key = (keys[k], keys[l])
                    blk = self._a0_cache.get(key)
                    if blk is None:
                        c0 = start[l]
                        blk = row_k[:, c0 : c0 + len(gidx[l])] @ smps[l].Wd.T
                        self._a0_cache[key] = blk
                        fresh_blocks += 1
                    a0_full[off0[k] : off0[k + 1], off0[l] : off0[l + 1]] = blk
                    a0_full[off0[l] : off0[l + 1], off0[k] : off0[k + 1]] = blk.T
            current = {(keys[k], keys[l]) for k in range(len(keys)) for l in range(k, len(keys))}
            for stale in [kk for kk in self._a0_cache if kk not in current]:
                del self._a0_cache[stale]
            live_keys = set(keys)
            for stale in [kk for kk in self._samples_cache if kk not in live_keys]:
                del self._samples_cache[stale]
            self._a0_full = {keys: a0_full}  # the last geometry only: a drag keeps it
            self._a0_keys = keys
            self._gamma_reset = False
        live = set(items)
        for stale in [c for c in self._compiled_cache if c not in live]:
            del self._compiled_cache[stale]
            self._rows_cache.pop(stale, None)
        t_blocks = time.perf_counter()

        rows = [self._rows(c, cc, smp) for c, cc, smp in zip(items, compiled, smps)]
        sizes = [len(cc.d) for cc in compiled]
        offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        m = int(offsets[-1])
        mc = m  # constraint rows; a gauge row (see _collapses) may follow them
        nnull = self._N.shape[1]
        sample_off = np.concatenate([[0], np.cumsum([2 * len(cc.samples) for cc in compiled])]).astype(int)
        if m:
            B = np.concatenate([rw.B for rw in rows])
            r = np.concatenate([rw.rhs for rw in rows])
        else:
            B, r = np.zeros((0, nnull)), np.zeros(0)
        lazy = {}

        def full_T():
            """The sparse rows ``T`` on all sample coordinates (built only when needed)."""
            if "T" not in lazy:
                # rows of each T_k come sorted from np.nonzero, so CSR can be built directly
                per_row = np.bincount(np.concatenate([rw.t_row + offsets[k] for k, rw in enumerate(rows)]), minlength=mc)
                lazy["T"] = sp.csr_matrix(
                    (
                        np.concatenate([rw.t_val for rw in rows]),
                        np.concatenate([rw.t_col + sample_off[k] for k, rw in enumerate(rows)]).astype(np.int32),
                        np.concatenate([[0], np.cumsum(per_row)]).astype(np.int32),
                    ),
                    shape=(mc, int(sample_off[-1])),
                )
            return lazy["T"]

        def full_A() -> np.ndarray:
            """``T A0 T^T``: the Schur complement's dense matrix (built only when needed)."""
            if "A" not in lazy:
                T = full_T()
                lazy["A"] = np.asarray(T @ (T @ a0_full).T)
            return lazy["A"]

        rows_of = [rw.R for rw in rows]
        owners = np.repeat(np.arange(len(compiled)), sizes)
        all_dofs = np.concatenate([smp.dofs for smp in smps]) if smps else np.zeros(0, dtype=np.int64)

        def A_cols(rows_i, cols_j) -> np.ndarray:
            """``A[rows_i][:, cols_j]`` off the diagonal, without building all of ``A``."""
            if "A" in lazy:
                return lazy["A"][np.ix_(rows_i, cols_j)]
            T = full_T()
            return np.asarray(T[rows_i] @ np.asarray(T[cols_j] @ a0_full).T)

        drag = self._drag_plan(compiled, keys, offsets, sample_off, a0_full, m, full_A, full_T, shift)
        if nnull and m and self._collapses(compiled):
            # No collapse: the constraints are met by the photo shrunk to one point, so they
            # leave its scale open and the least energy is at scale 0.  Hold the warp's
            # component along the scaling motion at the identity's: one more row, n_s^T delta = 0.
            n_s, y_s = self._scale_gauge()
            cg = np.concatenate([rows_of[k] @ y_s[smp.dofs] for k, smp in enumerate(smps)])
            base_A, _base_cols = full_A, A_cols
            drag, self._drag, self._last_changed = None, None, None

            def full_A():
                if "Ag" not in lazy:
                    lazy["Ag"] = np.block([[base_A(), cg[:, None]], [cg[None, :], np.array([[n_s @ y_s]])]])
                return lazy["Ag"]

            def A_cols(rows_i, cols_j):
                return full_A()[np.ix_(rows_i, cols_j)]

            B = np.vstack([B, self._N.T @ n_s])
            r = np.r_[r, 0.0]
            m += 1
        gauge = m > mc
        def c_rows():
            """The constraint rows as a sparse (mc, 2n) matrix on the free coordinates."""
            if "C" not in lazy:
                free = self._free_pos >= 0
                rr, cc_, vv = [], [], []
                for k, smp in enumerate(smps):
                    R = rows_of[k] * free[smp.dofs][None, :]
                    i, j = np.nonzero(R)
                    rr.append(i + offsets[k]), cc_.append(smp.dofs[j]), vv.append(R[i, j])
                lazy["C"] = sp.csr_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc_))),
                                          shape=(mc, 2 * self._n))
            return lazy["C"]

        sol = self._saddle(full_A, A_cols, B, r, drag, shift, c_rows, mc)
        lam, a = sol.lam, sol.a
        kept = np.zeros(m, dtype=bool)
        kept[sol.kept] = True
        t_dense = time.perf_counter()

        def back_substitute(lam, a):
            # C^T lam; lam is zero on dropped rows, so every row may take part
            parts = [rows_of[k].T @ lam[offsets[k] : offsets[k + 1]] for k in range(len(smps))]
            rhs = np.bincount(all_dofs, weights=np.concatenate(parts) if parts else None, minlength=2 * self._n)
            if gauge:
                rhs = rhs + lam[mc] * n_s
            return self._solve_full(rhs.astype(float)) + self._N @ a

        def row_residual(delta):
            out = np.empty(m)
            for k, smp in enumerate(smps):
                out[offsets[k] : offsets[k + 1]] = r[offsets[k] : offsets[k + 1]] - rows_of[k] @ delta[smp.dofs]
            if gauge:
                out[mc] = -(n_s @ delta)
            return out

        delta = back_substitute(lam, a)
        # Iterative refinement: K^-1 is applied with the rounding of an ill-conditioned factor
        # (beta -> 0), so the rows may miss by more than we accept.  Each step costs one
        # back-substitution and is skipped when the rows already hold.  The kept rows aim at
        # ``sol.target`` (their own right-hand side, moved by the least-squares share of any
        # contradiction) and, for soft rows, at ``C delta + shift lam = target``.
        refinements = 0
        tol = ROW_TOLERANCE
        final_miss = row_residual(delta) if m else np.zeros(0)

        def system_residual():
            return final_miss + (sol.target - r) - shift * lam

        def refine(limit):
            # GMRES on the kept rows, right-preconditioned by the dense factor: z -> C K^-1 C^T
            # applied through the sparse factor (one back-substitution per step) after the
            # dense solve.  Plain refinement is the first step of it; where the dense factor
            # is far from the sparse one (rows near-dependent, cond(A) near 1/eps) plain
            # refinement contracted by 0.98 a step (6e-3 px after 4, 1e-3 after 100), while
            # the Krylov space holds the few directions the dense factor gets wrong.
            nonlocal delta, lam, final_miss, refinements
            steps = 0
            goal = tol
            last_dep = np.inf
            while m and kept.any() and steps < limit:
                res = system_residual()[kept]
                if float(np.abs(res).max()) <= goal:
                    # Dependent rows follow the kept ones, C_d = W C_k: through a large W
                    # (near-dependent kept rows) a kept miss of 2e-6 px became a dependent
                    # one of 1.3e-4 px on a consistent facade.  Hold the kept rows tighter
                    # while that helps; a contradiction's miss does not shrink, and stops it.
                    dep = float(np.abs(final_miss[sol.dropped]).max()) if len(sol.dropped) and shift == 0.0 else 0.0
                    if dep <= tol or dep > 0.5 * last_dep or goal < 1e-12:
                        return
                    last_dep = dep
                    goal = max(goal * 0.3 * tol / dep, 1e-13)
                    if float(np.abs(res).max()) <= goal:
                        continue
                beta0 = float(np.linalg.norm(res))
                V = [res / beta0]
                H = np.zeros((limit - steps + 1, limit - steps))
                dirs = []
                j = 0
                while steps < limit:
                    v = np.zeros(m)
                    v[kept] = V[j]
                    dlam, da = sol.dense_solve(v)
                    dd = back_substitute(dlam, da)
                    dirs.append((dlam, dd))
                    w = ((r - row_residual(dd)) + shift * dlam)[kept]
                    for i in range(j + 1):
                        H[i, j] = float(V[i] @ w)
                        w = w - H[i, j] * V[i]
                    H[j + 1, j] = float(np.linalg.norm(w))
                    steps += 1
                    refinements += 1
                    e1 = np.zeros(j + 2)
                    e1[0] = beta0
                    y, *_ = np.linalg.lstsq(H[: j + 2, : j + 1], e1, rcond=None)
                    est = float(np.linalg.norm(e1 - H[: j + 2, : j + 1] @ y))
                    j += 1
                    if est <= 0.1 * goal or H[j, j - 1] <= 1e-300:
                        break
                    V.append(w / H[j, j - 1])
                for yi, (dlam, dd) in zip(y, dirs):
                    lam = lam + yi * dlam
                    delta = delta + yi * dd
                final_miss = row_residual(delta)

        refine(REFINE_STEPS)
        if len(sol.dropped) and shift == 0.0:
            # A row the Gram rank called dependent (within sqrt(m eps) of the others' span: the
            # Gram matrix squares distances) may still be independent in double precision; then
            # meeting the kept rows leaves it missing by (its distance) x (how far the warp moves),
            # 1e-4 px on consistent facades.  Such a row is promoted and the solve redone; a row
            # within rounding of the others' span (a point pinned twice) stays dependent.
            missing = sol.dropped[(np.abs(final_miss[sol.dropped]) > tol) & (sol.dropped < mc)]
            promote = self._independent_rows(c_rows, sol.kept, missing, mc) if len(missing) else missing
            if len(promote):
                first = (sol, lam, delta, final_miss, kept)
                sol = self._saddle(full_A, A_cols, B, r, None, shift, c_rows, mc, force=promote)
                lam = sol.lam
                kept = np.zeros(m, dtype=bool)
                kept[sol.kept] = True
                delta = back_substitute(lam, sol.a)
                final_miss = row_residual(delta)
                refine(REFINE_STEPS)
                if not (kept.any() and float(np.abs(system_residual()[kept]).max()) <= tol) or self._too_far(delta):
                    # the enlarged factor could not hold them, or only by a meaningless stretch
                    sol, lam, delta, final_miss, kept = first
                else:
                    self._drag = None  # the drag's factor has the old split
        if len(sol.dropped):
            # The dependent rows' misses once the kept ones hold, measured on the refined solve
            # (W itself carries the factor's rounding).  Beyond rounding they contradict: share.
            e = final_miss[sol.dropped]
            if float(np.abs(e).max()) > tol:
                e = np.where(np.abs(e) > tol, e, 0.0)  # rows already held stay out of it
                sol.target = sol.share(e)
                refine(6)
        if nnull:
            # tie-break: null-space motion the constraints leave free moves the grid least
            Z = sol.free_null
            if Z.shape[1]:
                delta -= self._N @ (Z @ (Z.T @ (self._N.T @ delta)))
        t_back = time.perf_counter()

        vertices = np.stack([self._g[: self._n] + delta[: self._n], self._g[self._n :] + delta[self._n :]], axis=1)
        # r - R delta = d - T p: each row's miss in px at the final vertices
        miss_abs = np.abs(final_miss[:mc])
        residuals = {
            cc.id: float(miss_abs[offsets[k] : offsets[k + 1]].max()) if sizes[k] else 0.0
            for k, cc in enumerate(compiled)
        }
        conflicts = {}
        if shift == 0.0 and len(sol.dropped):
            # only a contradiction can make a row miss visibly: the consistent part is exact
            conflicts = {cid: miss for cid, miss in residuals.items() if miss > VISIBLE_PX}
        # at the minimiser M delta = C^T lam, so delta^T M delta = lam . (C delta) = lam . (r - miss):
        # an m-vector product instead of a sparse one over the grid (rounding can dip below 0)
        energy = max(0.0, float(lam @ (r - final_miss))) if m else 0.0
        t_end = time.perf_counter()
        self.last_stats = {
            "constraints": len(compiled),
            "rows": mc,
            "rank": int(kept[:mc].sum()),
            "scale_held": gauge,
            "new_vertices": new_vertices,
            "fresh_blocks": fresh_blocks,
            "refinements": refinements,
            "ms_compile": (t_compile - t_start) * 1e3,
            "ms_green": (t_gamma - t_compile) * 1e3,
            "ms_blocks": (t_blocks - t_gamma) * 1e3,
            "ms_dense": (t_dense - t_blocks) * 1e3,
            "ms_back": (t_back - t_dense) * 1e3,
            "ms_total": (t_end - t_start) * 1e3,
        }
        if RETRY_FOLDS and self._gap is None and shift == 0.0 and mc and self._near_dependent_folds(vertices, c_rows, kept[:mc].sum()):
            raise _NearDependent()
        held = system_residual()[kept] if m and kept.any() else np.zeros(0)
        self._check_meaningful(vertices, held, conflicts, compiled, sol, owners, c_rows if shift == 0.0 else None)
        if conflicts and strict:
            self._raise_conflict(conflicts, sol, owners, compiled, m)
        return Warp(
            self.grid,
            vertices,
            energy=energy,
            residuals=residuals,
            solve_time_ms=(t_end - t_start) * 1e3,
            info=dict(self.last_stats, alpha=self.alpha, beta=self.beta, border=self.border,
                      precision=None if shift == 0.0 else float(np.sqrt(shift))),
            conflicts=conflicts,
        )

    #: below this many rows a fresh factorisation is as quick as the bookkeeping of a drag
    drag_min_rows = 64

    def _drag_plan(self, compiled, keys, offsets, sample_off, a0_full, m, full_A, full_T, shift=0.0):
        """Recognise a drag (the same constraint edited twice running) and prepare its factor."""
        prev, self._last_compiled = self._last_compiled, list(compiled)
        if prev is None or len(prev) != len(compiled) or m < self.drag_min_rows:
            self._drag, self._last_changed = None, None
            return None
        changed = [j for j, (a, b) in enumerate(zip(compiled, prev)) if a is not b]
        if len(changed) != 1:
            self._drag, self._last_changed = None, None
            return None
        k = changed[0]
        if self._last_changed != k:  # first edit of this constraint: plain factorisation
            self._drag, self._last_changed = None, k
            return None
        rows_k = np.arange(offsets[k], offsets[k + 1])
        rows_other = np.r_[np.arange(0, offsets[k]), np.arange(offsets[k + 1], m)]
        others = [c for j, c in enumerate(compiled) if j != k]
        dc = self._drag
        if (dc is None or dc["k"] != k or dc["shift"] != shift
                or any(a is not b for a, b in zip(dc["others"], others))):
            A = full_A()
            diag_max = float(np.max(np.diag(A))) + shift
            A11 = A[np.ix_(rows_other, rows_other)] + shift * np.eye(len(rows_other))
            U11, local1, local_dropped1 = _pivoted_cholesky(A11)
            dc = {"k": k, "others": others, "U11": U11, "local1": local1, "shift": shift,
                  "local_dropped1": local_dropped1, "pkey": None, "P": None, "diag_max": diag_max}
            self._drag = dc
        dc["kept1"] = rows_other[dc["local1"]]
        dc["dropped1"] = rows_other[dc["local_dropped1"]]
        sk = slice(sample_off[k], sample_off[k + 1])
        Tk = compiled[k].T  # dense (m_k, 2 s_k)

        def coupling(dc):
            # P = U11^-T T1 (C0 K^-1 C0^T)[others, k]: fixed while only k's reference side moves
            if dc["pkey"] != keys[k]:
                G = np.asarray(full_T()[dc["kept1"]] @ a0_full[:, sk])
                dc["P"] = _trsolve(dc["U11"], G, trans=1)
                dc["pkey"] = keys[k]
            return dc["P"] @ Tk.T

        A22 = Tk @ a0_full[sk, sk] @ Tk.T + shift * np.eye(len(rows_k))
        return rows_k, coupling, A22, dc["diag_max"]

    def _factor_rows(self, full_A, shift, drag=None, c_rows=None, force=None):
        """Rank-revealing factor of ``A`` (+ ``shift I``): kept rows, dependent rows, a solver.

        ``drag`` (see :meth:`_drag_factor`) reuses the factor of every row but those of the
        one constraint being dragged, and never builds the whole of ``A``.
        """
        if drag is not None:
            return self._drag_factor(*drag)
        A = full_A()
        if shift:
            A = A + shift * np.eye(A.shape[0])
        if shift or c_rows is None:
            U, kept, dropped = _pivoted_cholesky(A)
        else:
            # Which rows are dependent is a question about the rows (px), not about K: A's
            # pivots also shrink where the energy is soft (beta -> 0), and a rounding-level
            # threshold on A dropped independent rows (1e-4 px misses).  So the rank is taken
            # from the Gram matrix C C^T; A is then factored on the independent rows, stopping
            # only at pivots that are zero to its own rounding squared.
            C = c_rows()
            G = (C @ C.T).toarray()
            m = A.shape[0]
            # (a pivot of G is a squared distance of a row from the span of the rows before it)
            _, kg, dg = _pivoted_cholesky(G, rtol=None if self._gap is None else self._gap**2 / max(1, G.shape[0]))
            if force is not None:  # rows shown independent after all (see _independent_rows)
                kg, dg = np.r_[kg, force], dg[~np.isin(dg, force)]
            rows = np.sort(np.r_[kg, np.arange(C.shape[0], m)])  # a gauge row is independent
            Ar = A[np.ix_(rows, rows)]
            U, ka, da = _pivoted_cholesky(Ar, rtol=RANK_RTOL**2)
            self._a_unresolved = bool(len(da) and len(ka))
            if len(da) and len(ka) and self._keep_unresolved and self._gap is None:
                # The rows are independent (the Gram rank says so, in px) but A, built from
                # Gamma with the sparse factor's rounding, cannot resolve them: a pivot of A
                # came out at or below its rounding (a row 6e-6 px from the others' span, beta
                # 10).  Dropping it left it missing by 7e-5 px.  Keep every row and factor A
                # shifted by its rounding: the factor is then only the preconditioner of the
                # refinement, which applies the true C K^-1 C^T through the sparse factor.
                # (A's own rounding can make it indefinite by more than eps: grow the shift)
                mu = RANK_RTOL * len(rows) * float(np.max(np.diag(Ar)))
                for _ in range(6):
                    U2, ka2, da2 = _pivoted_cholesky(Ar + mu * np.eye(len(rows)), rtol=RANK_RTOL**2)
                    if not len(da2):
                        U, ka, da = U2, ka2, da2
                        break
                    mu *= 100.0
            kept, dropped = rows[ka], np.r_[dg, rows[da]].astype(np.int64)

        def a_solve(rhs):
            return _trsolve(U, _trsolve(U, rhs, trans=1))

        return kept, dropped, a_solve

    def _drag_factor(self, rows_k, P, A22, diag_max):
        """Block factor for a drag of constraint ``k``: ``A11`` (all other rows) is kept.

        ``A = [[A11, A12], [A21, A22]]`` with ``A11 = U11^T U11`` cached, ``W = U11^-T A12``
        and the Schur complement ``S = A22 - W^T W`` factored afresh (its size is one
        constraint's rows).  ``P`` gives ``W`` without touching ``A11``.
        """
        dc = self._drag
        W = P(dc)
        S = A22 - W.T @ W
        # the same rank rule as the full factor, relative to the whole of A
        c, piv, rank, info = lapack.dpstrf(S, tol=RANK_RTOL * (len(dc["kept1"]) + len(rows_k)) * diag_max, lower=0)
        _check_info("dpstrf", info)
        piv = piv[: len(rows_k)] - 1
        U2 = np.triu(c[:rank, :rank])
        Wp = W[:, piv[:rank]]
        U11 = dc["U11"]
        r1 = U11.shape[0]

        def a_solve(rhs):
            b1, b2 = rhs[:r1], rhs[r1:]
            z1 = _trsolve(U11, b1, trans=1)
            z2 = _trsolve(U2, b2 - Wp.T @ z1, trans=1)
            y2 = _trsolve(U2, z2)
            y1 = _trsolve(U11, z1 - Wp @ y2)
            return np.concatenate([y1, y2])

        order_kept = np.concatenate([dc["kept1"], rows_k[piv[:rank]]])
        dropped = np.concatenate([dc["dropped1"], rows_k[piv[rank:]]])
        return order_kept, dropped, a_solve

    @staticmethod
    def _independent_rows(c_rows, kept, rows, mc):
        """Those of ``rows`` farther than rounding (``PROMOTE_RTOL`` of their norm) from the span
        of the kept constraint rows that share a coordinate with them (least squares, px metric)."""
        C = c_rows()
        out = []
        kc = kept[kept < mc]
        for i in rows:
            cd = C[int(i)]
            cols = cd.indices
            if not len(cols):
                continue
            touch = kc[np.asarray(abs(C[kc][:, cols]).sum(axis=1)).ravel() > 0]
            norm = float(np.linalg.norm(cd.data))
            if not len(touch):
                out.append(int(i))
                continue
            Ck = C[touch]
            used = np.unique(np.r_[Ck.indices, cols])
            Ak = Ck[:, used].toarray().T
            ad = cd[:, used].toarray().ravel()
            w, *_ = np.linalg.lstsq(Ak, ad, rcond=None)
            if float(np.linalg.norm(Ak @ w - ad)) > PROMOTE_RTOL * norm:
                out.append(int(i))
        return np.asarray(out, dtype=np.int64)

    @staticmethod
    def _dependency(c_rows, kept, dropped, mc):
        """``W^T`` with ``C_d = W C_k``, from the rows themselves (px metric), or None.

        Computed on the kept rows that share a coordinate with the dependent ones (a snapped
        vertex, a point pinned twice): there ``W`` is exact to rounding, whereas ``A``'s factor
        would give it with ``cond(A) eps`` (1e-5) of noise spread over every row.
        """
        C = c_rows()
        d_rows = dropped[dropped < mc]
        if len(d_rows) != len(dropped):
            return None
        Cd = C[d_rows]
        cols = np.unique(Cd.indices)
        touch = np.flatnonzero(np.asarray(abs(C[:, cols]).sum(axis=1)).ravel() > 0)
        local = np.flatnonzero(np.isin(kept, touch) & (kept < mc))
        if not len(local):
            return np.zeros((len(kept), len(dropped)))
        Ck = C[kept[local]]
        used = np.unique(np.r_[Ck.indices, Cd.indices])
        Ak = Ck[:, used].toarray().T
        Ad = Cd[:, used].toarray().T
        Wl, *_ = np.linalg.lstsq(Ak, Ad, rcond=None)
        if float(np.abs(Ak @ Wl - Ad).max()) > 1e-9 * max(1.0, float(np.abs(Ad).max())):
            return None  # not a local dependency: use A's metric
        Wt = np.zeros((len(kept), len(dropped)))
        Wt[local] = Wl
        return Wt

    def _saddle(self, full_A, A_cols, B, r, drag=None, shift=0.0, c_rows=None, mc=None, force=None):
        """Solve ``[[A, B], [B^T, 0]] [lam; a] = [t; 0]`` on the independent rows.

        The rank-revealing factor splits the rows into independent (kept) and dependent ones
        (``C_d = W C_k`` to rounding, ``W = A_dk A_kk^-1``).  The dependent rows are met when
        their right-hand side agrees, ``e = r_d - W r_k = 0``; otherwise the rows' misses are
        shared in the least-squares sense: the kept rows aim at ``t = r_k + W^T y`` with
        ``(I + W W^T) y = e``, which minimises the sum of squared misses (px) of kept and
        dependent rows together, and everything independent is still met exactly.
        """
        m, nnull = B.shape
        if m == 0:
            return _Saddle(np.zeros(0), np.zeros(nnull), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                           None, np.eye(nnull), r.copy(), None)
        order_kept, dropped, a_solve = self._factor_rows(full_A, shift, drag, c_rows, force)

        Bk = B[order_kept]
        if nnull and len(Bk):
            # full_matrices only when there are fewer rows than null-space motions: the full U
            # of a tall B is (m x m) and cost milliseconds at 201^2
            _, sv, vt = np.linalg.svd(Bk, full_matrices=len(Bk) < nnull)
            brank = int(np.sum(sv > 1e-9 * sv[0])) if len(sv) else 0
        else:
            brank, vt = 0, np.zeros((0, nnull))
        Ub = vt[:brank].T  # (nnull, brank): the null-space motions the rows see
        Bt = Bk @ Ub
        Y = a_solve(Bt) if len(order_kept) else np.zeros((0, brank))
        S4 = Bt.T @ Y

        def dense_solve(rhs_rows):
            """(lam, a) for right-hand side ``rhs_rows`` (length m) on the kept rows."""
            lam = np.zeros(m)
            if not len(order_kept):
                return lam, np.zeros(nnull)
            z = a_solve(rhs_rows[order_kept])
            at = np.linalg.solve(S4, Bt.T @ z) if brank else np.zeros(0)
            lam[order_kept] = z - Y @ at
            return lam, Ub @ at

        def share(e):
            """Right-hand side of the kept rows that shares the dependent rows' misses ``e``."""
            target = r.copy()
            if len(order_kept):
                Wt = self._dependency(c_rows, order_kept, dropped, mc)
                if Wt is None:
                    Wt = a_solve(A_cols(order_kept, dropped))  # (kept, dropped): W^T in A's metric
                y = np.linalg.solve(np.eye(len(dropped)) + Wt.T @ Wt, e)
                target[order_kept] += Wt @ y
            return target

        lam, a = dense_solve(r)
        free_null = vt[brank:].T if nnull else np.zeros((0, 0))
        return _Saddle(lam, a, order_kept, dropped, dense_solve, free_null, r.copy(), share)

    def _near_dependent_folds(self, vertices, c_rows, rank) -> bool:
        """True when the warp folds and some kept rows lie within ``DEPENDENT_GAP`` of others.

        Then the fold is the price of meeting rows that are one point to the warp (noisy lines
        sharing an end): 2 lines 1e-3 px apart asked 1.4 px apart fold 304 cells, 19,564 px out.
        """
        quads = vertices[np.asarray(self.grid.cells)]
        if not np.any(corner_jacobians(quads).min(axis=1) <= 1e-12 * self.grid.cell_size**2):
            return False
        C = c_rows()
        G = (C @ C.T).toarray()
        _, kg, _ = _pivoted_cholesky(G, rtol=DEPENDENT_GAP**2 / max(1, G.shape[0]))
        return len(kg) < rank

    def _too_far(self, delta) -> bool:
        """Whether a displacement is not finite or moves a vertex over ``MAX_EXTENT`` photo sizes."""
        x0, y0, x1, y1 = self.grid.extent
        return not (np.all(np.isfinite(delta)) and float(np.abs(delta).max()) <= MAX_EXTENT * max(x1 - x0, y1 - y0))

    def _check_meaningful(self, vertices, held, conflicts, compiled, sol, owners, c_rows=None):
        """Raise :class:`UnstableSolve` when the result is numerically meaningless.

        The rule (docs/architecture.md, "Meaningless solves"): a warp is never returned when a
        vertex is not finite, lies more than ``MAX_EXTENT`` photo sizes outside the photo, or
        when a row the solve claims to meet (a kept row, met to its target) misses by more
        than ``VISIBLE_PX``.  Any of these means the dense factor could not hold the rows.
        """
        x0, y0, x1, y1 = self.grid.extent
        size = max(x1 - x0, y1 - y0)
        reason = None
        if not np.all(np.isfinite(vertices)) or (len(held) and not np.all(np.isfinite(held))):
            reason = "has no finite solution"
        else:
            far = max(float(np.max(x0 - vertices[:, 0])), float(np.max(vertices[:, 0] - x1)),
                      float(np.max(y0 - vertices[:, 1])), float(np.max(vertices[:, 1] - y1)), 0.0)
            if far > MAX_EXTENT * size:
                reason = f"sends the photo {far / size:.2g} photo sizes away"
            elif len(held) and float(np.abs(held).max()) > VISIBLE_PX:
                reason = f"misses rows it should meet by {float(np.abs(held).max()):.3g} px"
        if reason is None:
            return
        ids = self._near_dependent_ids(c_rows, owners, compiled) if c_rows is not None else []
        if not ids and conflicts:
            ids = sorted(conflicts, key=lambda i: -conflicts[i])
        ids = ids or [cc.id for cc in compiled]
        names = ", ".join(str(i) for i in ids[:6]) + (f" and {len(ids) - 6} more" if len(ids) > 6 else "")
        verb = "constraint {} is too close to another" if len(ids) == 1 else "constraints {} are too close to each other"
        raise UnstableSolve(
            f"the solve {reason}: {verb.format(names)} to hold exactly "
            "(move or remove one of them, or use soft constraints)", tuple(ids))

    @staticmethod
    def _near_dependent_ids(c_rows, owners, compiled) -> list:
        """Ids of the constraints whose rows come within ``1e-3`` of a cell of each other.

        Read off the eigenvectors of ``C C^T`` with eigenvalues below ``(1e-3)^2`` of the
        largest (only on failure: a dense eigen-decomposition of the rows' Gram matrix).
        """
        C = c_rows()
        if C.shape[0] == 0:
            return []
        ev, vec = np.linalg.eigh((C @ C.T).toarray())
        small = vec[:, ev < 1e-6 * max(float(ev[-1]), 1e-300)]
        if not small.shape[1]:
            return []
        weight = np.abs(small).max(axis=1)
        ks = np.unique(owners[: C.shape[0]][weight > 0.1])
        return [compiled[k].id for k in ks]

    def _raise_conflict(self, conflicts, sol, owners, compiled, m):
        ids = sorted(conflicts, key=lambda i: -conflicts[i])
        miss = max(conflicts.values())
        names = ", ".join(str(i) for i in ids)
        if self.border != "free" and len(ids) == 1:
            if len(sol.kept) == 0:
                msg = f"constraint {names} asks to move a point that the {self.border} border holds in place"
            else:
                # its rows only disagree once the border's coordinates are held in place
                msg = f"constraint {names} cannot hold together with the {self.border} border"
        elif len(ids) == 1:
            msg = f"constraint {names} contradicts itself"
        else:
            msg = f"constraints {names} cannot all hold at once"
        msg += f" (they miss by up to {miss:.3g} px)"
        raise ConstraintConflict(msg, tuple(ids), float(miss))


class _NearDependent(Exception):
    """Internal: the exact solve folds because it meets near-dependent rows; solve again."""


@dataclass
class _Saddle:
    """The dense solve's outcome: multipliers, null-space motion, the row split, a re-solver."""

    lam: np.ndarray
    a: np.ndarray
    kept: np.ndarray  # independent rows, in factor order
    dropped: np.ndarray  # numerically dependent rows
    dense_solve: object
    free_null: np.ndarray  # null-space motions no row sees
    target: np.ndarray  # right-hand side the kept rows are met to
    share: object  # e -> target sharing the dependent rows' misses e in least squares
