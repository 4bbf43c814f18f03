"""The prefactored, exact constrained solve (paper sections 3.5 and 3.6): the public :class:`Warper`.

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

The parts, one module each in :mod:`asapcore.solve`:

- ``rows``: border-held coordinates, where samples sit, each constraint's rows;
- ``gamma``: the Green's-function cache ``Gamma`` and the ``A0`` blocks kept by moving geometry
  (a reference-side edit needs no new sparse solve, a moving-side edit only its new vertices);
- ``system``: one solve's rows, the dense ``A`` built on demand, the back-substitution;
- ``rank``: which rows are independent (pivoted Cholesky of the rows' Gram matrix), promotion;
- ``drag``: while one constraint is dragged, the factor of all other rows is kept and only the
  dragged constraint's Schur complement is factored;
- ``saddle``: the dense saddle solve and its GMRES refinement to ``ROW_TOLERANCE`` (``K^-1``
  has large entries as beta -> 0: the first pass can miss by 1e-4 px at 201^2, beta 1e-3);
- ``gauge``: the no-collapse rule; ``guards``: meaningless solves and conflicts said in words.
"""
from __future__ import annotations

import time
from collections.abc import Iterable
from contextlib import AbstractContextManager
from dataclasses import replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from .. import limits
from ..errors import UnstableSolve
from ..mesh.assembly import assemble_grid, real_form
from ..mesh.grid import Grid
from ..transforms.grid_warp import Warp
from . import guards
from .constraints import CompiledConstraint, Constraint, check_ids, compile_constraint
from .drag import DragFactor, DragStep, DragTracker, drag_factor
from .factor import SPDFactor
from .fold_rule import HAND_PX as HAND_PX
from .fold_rule import degrade as degrade_folding
from .gamma import GreensCache
from .gauge import collapses
from .guards import DEPENDENT_GAP as DEPENDENT_GAP
from .guards import MAX_EXTENT as MAX_EXTENT
from .guards import RETRY_FOLDS as RETRY_FOLDS
from .guards import VISIBLE_PX as VISIBLE_PX
from .rank import PROMOTE_RTOL as PROMOTE_RTOL
from .rank import RANK_RTOL as RANK_RTOL
from .rank import DenseSolve, factor_rows
from .reach import OutOfReach, beyond_photo, unreachable_rows
from .rows import Rows, Samples, fixed_dofs, samples
from .rows import constraint_rows as constraint_rows
from .saddle import REFINE_STEPS as REFINE_STEPS
from .saddle import ROW_TOLERANCE as ROW_TOLERANCE
from .saddle import Refinement, Saddle, solve_saddle
from .system import RowSystem

__all__ = ["Warper", "fixed_dofs", "constraint_rows"]
# (the rules' constants, imported "as" themselves above, stay importable from here too)

_controller: Any = None


def _single_thread_blas() -> AbstractContextManager:
    """Context limiting BLAS to one thread (threadpoolctl; about 13 us to enter)."""
    global _controller
    if _controller is None:
        from threadpoolctl import ThreadpoolController

        _controller = ThreadpoolController()
    return _controller.limit(limits=1, user_api="blas")


def _check_precision(precision: object) -> float | None:
    if precision is None:
        return None
    try:
        value = float(precision)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise ValueError(f"precision must be None or a positive number of pixels, got {precision!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"precision must be None or a positive number of pixels, got {precision!r}")
    return value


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
    precision : None (exact rows) or the px of soft rows for every solve.
    fold_rule : hold exact rows exactly unless that folds the photo while the same rows at the
        hand's precision ``HAND_PX`` do not; then the fewest pairs are solved softly (named in
        ``warp.conflicts``, see :mod:`asapcore.solve.fold_rule`).  False: the paper's exact
        minimiser of problem (4), folds and all.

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
    _gap: float | None = None
    #: keep rows that the Gram rank calls independent but A cannot resolve (see rank.factor_rows)
    _keep_unresolved = True
    #: the last exact factor had such rows
    _a_unresolved = False
    #: rows the reach rule gave up (counted dependent, never promoted); None: the rule may run
    _given_up: np.ndarray | None = None
    #: the fold rule's own solves are running (they leave the drag's state alone)
    _fold_pass = False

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
        fold_rule: bool = True,
    ) -> None:
        t0 = time.perf_counter()
        self.precision = _check_precision(precision)
        #: degrade an exact solve that folds while the rows at hand precision do not (the fold
        #: rule, :mod:`asapcore.solve.fold_rule`); False: the paper's exact minimiser, folds and all
        self.fold_rule = bool(fold_rule)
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
        self._greens = GreensCache(n, self._j_symmetric, self._solve_full)
        self._samples_cache: dict[tuple, Samples] = {}
        self._compiled_cache: dict[Constraint, CompiledConstraint] = {}
        self._rows_cache: dict[Constraint, Rows] = {}
        self._drags = DragTracker()
        self._gauge_cache: tuple[np.ndarray, np.ndarray] | None = None
        self._dragged = 0  # constraints the last solve treated as dragged (its info["dragged"])
        self.last_stats: dict = {}

    @property
    def _drag(self) -> DragFactor | None:
        """The kept factor of a drag in progress (None: no drag)."""
        return self._drags.state

    # --- sparse solves ---------------------------------------------------------------------
    def _solve_full(self, rhs: np.ndarray) -> np.ndarray:
        """``K^-1 rhs`` on the free coordinates, zero on the fixed ones; rhs (2n,) or (2n, k)."""
        out = np.zeros_like(rhs, dtype=float)
        out[self._free] = self._factor.solve(rhs[self._free])
        return out

    def _scale_gauge(self) -> tuple[np.ndarray, np.ndarray]:
        """The scaling motion ``n_s`` (unit, orthogonal to translations) and ``K^-1 n_s``."""
        if self._gauge_cache is None:
            n_s = self._N[:, 2].copy()
            self._gauge_cache = (n_s, self._solve_full(n_s))
        return self._gauge_cache

    # --- compiling constraints -------------------------------------------------------------
    def _compile(self, c: Constraint) -> CompiledConstraint:
        cc = self._compiled_cache.get(c)
        if cc is None:
            cc = compile_constraint(c, self.grid.extent, self.grid.cell_size, self.samples_per_cell)
            self._compiled_cache[c] = cc
        return cc

    def _sample_data(self, cc: CompiledConstraint) -> Samples:
        smp = self._samples_cache.get(cc.moving_key)
        if smp is None:
            smp = samples(self.grid, cc.samples)
            self._samples_cache[cc.moving_key] = smp
        return smp

    def _rows(self, c: Constraint, cc: CompiledConstraint, smp: Samples) -> Rows:
        rw = self._rows_cache.get(c)
        if rw is None:
            R = cc.T @ smp.Wd  # the rows on the coordinates of the vertices the samples touch
            t_row, t_col = np.nonzero(cc.T)
            rw = Rows(
                R=R,
                B=R @ self._N[smp.dofs],
                rhs=cc.d - cc.T @ cc.samples.ravel(),
                t_row=t_row,
                t_col=t_col,
                t_val=cc.T[t_row, t_col],
            )
            self._rows_cache[c] = rw
        return rw

    # --- the solve -------------------------------------------------------------------------
    def solve(
        self, constraints: Iterable[Constraint], *, strict: bool = False, precision: float | None | str = "warper",
        fold_rule: bool | None = None,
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
        fold_rule : None (the Warper's own setting), or False to leave the fold rule out of this
            solve: a live drag frame, which must come quickly (the rule costs 4-6 more solves); an
            exact warp that folds then carries ``info["fold_rule"]["deferred"]``, and the settled
            solve after the drag applies the rule.

        Notes
        -----
        Exact rows whose exact warp folds while the same rows at ``HAND_PX`` do not are
        degraded by the fold rule (unless the Warper was made with ``fold_rule=False``): the
        fewest pairs are solved softly, the rest held exactly; ``warp.info["fold_rule"]`` says
        what it did and ``warp.conflicts`` names the pairs held only within a visible miss.

        Raises
        ------
        ConstraintError : a constraint is malformed (message names it).
        ConstraintConflict : only with ``strict``: the constraints cannot all hold (``ids``
            names those that miss visibly, largest miss first), or only by folding the photo.
        """
        # The dense work is a few hundred rows: multi-threaded BLAS only adds hand-over cost
        # there, and under load (the GUI thread rendering) it was 10x slower (25 ms vs 1.8 ms
        # at 61^2), so the solve runs its BLAS on one thread.
        prec = self.precision if isinstance(precision, str) and precision == "warper" else _check_precision(precision)
        shift = 0.0 if prec is None else prec * prec
        constraints = list(constraints)
        with _single_thread_blas():
            warp = self._solve_rows(constraints, strict, shift)
            if shift == 0.0 and self.fold_rule and len(warp.folded_cells):
                if fold_rule is None or fold_rule:
                    warp = self._fold_rule(constraints, strict, warp)
                else:
                    rule = {"acted": False, "deferred": True, "folded_before": len(warp.folded_cells)}
                    warp = replace(warp, info=dict(warp.info, fold_rule=rule))
        return warp

    def _solve_rows(self, constraints: list[Constraint], strict: bool, shift: float) -> Warp:
        """The solve of the rows as they are (exact or soft), with the reach rule and the
        retries of a meaningless solve; the fold rule comes after it (see :meth:`solve`)."""
        try:
            return self._solve(constraints, strict, shift)
        except OutOfReach as out:
            return self._solve_within_reach(constraints, strict, shift, out.rows)
        except guards.NearDependent:
            pass
        except UnstableSolve:
            if shift:
                raise
            if self._a_unresolved:
                # rows A could not resolve were kept (see rank.factor_rows) and the result is
                # meaningless: they are only independent by a hair; count them dependent
                self._keep_unresolved = False
                try:
                    return self._solve(constraints, strict, shift)
                except UnstableSolve:
                    pass
                finally:
                    self._keep_unresolved = True
        # The exact solve was meaningless (see guards.check_meaningful): rows the rounding-level
        # rank rule kept as independent were too close to hold.  Solve once more with rows
        # nearer than DEPENDENT_GAP counted as dependent: their misses are then shared in
        # least squares and named in ``conflicts``; if even that fails, the error stands.
        self._gap = guards.DEPENDENT_GAP
        try:
            return self._solve(constraints, strict, shift)
        finally:
            self._gap = None

    def _fold_rule(self, constraints: list[Constraint], strict: bool, exact: Warp) -> Warp:
        """The fold rule (:mod:`asapcore.solve.fold_rule`) on the folding exact warp ``exact``.

        Returns ``exact`` (its ``info["fold_rule"]`` says why it stands) or the degraded warp;
        with ``strict`` a degraded result raises :class:`ConstraintConflict` instead.
        """
        t0 = time.perf_counter()
        stats = self.last_stats
        shift = HAND_PX**2
        self._fold_pass = True
        try:
            out = degrade_folding(exact, lambda soft_ids: self._solve(constraints, False, shift, soft_ids))
        finally:
            self._fold_pass = False
        ms = (time.perf_counter() - t0) * 1e3
        info = dict(out.info(), ms=ms)
        self.last_stats = dict(stats, fold_rule=info)  # the exact solve's figures, and the rule's
        warp = exact if out.warp is None else out.warp
        if out.warp is not None and strict and warp.conflicts:
            guards.raise_conflict(dict(warp.conflicts), self.border, True, folds=out.folded_before)
        return replace(warp, info=dict(warp.info, fold_rule=info), solve_time_ms=exact.solve_time_ms + ms)

    def _solve_within_reach(self, constraints: list[Constraint], strict: bool, shift: float,
                            given_up: np.ndarray) -> Warp:
        """The exact solve again with the rows ``given_up`` counted dependent (reach rule).

        Their disagreement is then shared in least squares and named in ``conflicts``.  Should
        that solve be meaningless, the exact solve stands (solved again, the rule off).
        """
        self._drags.forget()  # the drag's factor has the old split
        self._given_up = given_up
        try:
            return self._solve(constraints, strict, shift)
        except UnstableSolve:
            self._given_up = np.zeros(0, dtype=np.int64)
            return self._solve(constraints, strict, shift)
        finally:
            self._given_up = None

    def _out_of_reach(self, system: RowSystem, delta: np.ndarray) -> None:
        """Raise :class:`OutOfReach` when no photo-scale warp meets the rows exactly.

        The rule of :mod:`asapcore.solve.reach`: only when this exact solve moves a vertex
        beyond the photo's diagonal is the rows' minimum-norm reach computed; if that is beyond
        the diagonal too, the directions out of reach are given up.
        """
        diagonal = beyond_photo(self.grid.extent, delta)
        if diagonal is None:
            return
        found = unreachable_rows(system.C(), system.r[: system.mc], diagonal)
        if len(found.rows):
            raise OutOfReach(found.rows)

    def _solve(self, constraints: Iterable[Constraint], strict: bool = False, shift: float = 0.0,
               soft_ids: frozenset | None = None) -> Warp:
        """One solve of the rows.  ``soft_ids``: a mixed solve (the fold rule's): the pairs with
        these ids are soft at ``precision^2 = shift``, every other pair is held exactly."""
        t_start = time.perf_counter()
        self._a_unresolved = False
        items = check_ids(constraints)
        compiled = [self._compile(c) for c in items]
        limits.check_solver_load([len(cc.samples) for cc in compiled], [])  # before any dense block
        smps = [self._sample_data(cc) for cc in compiled]
        limits.check_solver_load([], [s.vertices for s in smps])
        t_compile = time.perf_counter()
        keys = tuple(cc.moving_key for cc in compiled)
        greens = self._greens
        if greens.current(keys):
            new_vertices = 0  # same samples as the last solve: every vertex is in Gamma already
        else:
            all_vertices = np.concatenate([s.vertices for s in smps]) if smps else np.zeros(0, dtype=np.int64)
            new_vertices = greens.ensure(all_vertices, self.max_cached_vertices, self.solve_chunk)
        t_gamma = time.perf_counter()
        a0_full, fresh_blocks, new_geometry = greens.sample_matrix(keys, compiled, smps)
        if new_geometry:
            live_keys = set(keys)
            for stale in [kk for kk in self._samples_cache if kk not in live_keys]:
                del self._samples_cache[stale]
        live = set(items)
        for stale_c in [c for c in self._compiled_cache if c not in live]:
            del self._compiled_cache[stale_c]
            self._rows_cache.pop(stale_c, None)
        t_blocks = time.perf_counter()

        rows = [self._rows(c, cc, smp) for c, cc, smp in zip(items, compiled, smps)]
        system = RowSystem(rows, smps, [len(cc.samples) for cc in compiled], a0_full, self._free_pos, self._N,
                           self._solve_full)
        mc = system.mc  # constraint rows; a gauge row (see gauge.collapses) may follow them
        nnull = self._N.shape[1]
        owners = np.repeat(np.arange(len(compiled)), system.sizes)
        mixed = soft_ids is not None and shift > 0.0
        # the fold rule's solves leave the drag alone: the drag's factor is the exact rows'
        drag = None if self._fold_pass else self._drags.plan(compiled, keys, system, shift, self.drag_min_rows)
        if self._given_up is not None and len(self._given_up):
            drag = None  # the drag's factor holds the rows given up
        if nnull and mc and collapses(compiled):
            # No collapse: the constraints are met by the photo shrunk to one point, so they
            # leave its scale open and the least energy is at scale 0.  Hold the warp's
            # component along the scaling motion at the identity's: one more row, n_s^T delta = 0.
            system.add_scale_gauge(*self._scale_gauge())
            drag = None
            if not self._fold_pass:
                self._drags.forget()
        m = system.m
        gauge = m > mc
        row_shift: float | np.ndarray = shift
        if mixed:
            assert soft_ids is not None
            row_shift = np.zeros(m)  # the gauge row, if any, is exact
            for k, cc in enumerate(compiled):
                if cc.id in soft_ids:
                    row_shift[system.offsets[k] : system.offsets[k + 1]] = shift
            drag = None
        exact_rows = shift == 0.0 or mixed  # some rows are held exactly

        self._dragged = 0
        ref = Refinement(system, self._saddle(system, drag, row_shift), row_shift)
        t_dense = time.perf_counter()
        # rows the DEPENDENT_GAP retry counts dependent stay so: promoting them again (they are
        # farther than rounding from the others' span) brought back the meaningless solve
        if ref.settle(lambda promote: self._saddle(system, None, row_shift, force=promote),
                      lambda d: guards.too_far(self.grid, d), self._given_up, may_promote=self._gap is None):
            if not self._fold_pass:
                self._drags.state = None  # rows were promoted: the drag's factor has the old split
        sol = ref.sol
        delta, lam, final_miss, kept = ref.delta, ref.lam, ref.final_miss, ref.kept
        if nnull:
            # tie-break: null-space motion the constraints leave free moves the grid least
            Z = sol.free_null
            if Z.shape[1]:
                delta -= self._N @ (Z @ (Z.T @ (self._N.T @ delta)))
        t_back = time.perf_counter()

        vertices = np.stack([self._g[: self._n] + delta[: self._n], self._g[self._n :] + delta[self._n :]], axis=1)
        # r - R delta = d - T p: each row's miss in px at the final vertices
        miss_abs = np.abs(final_miss[:mc])
        offsets, sizes = system.offsets, system.sizes
        residuals = {
            cc.id: float(miss_abs[offsets[k] : offsets[k + 1]].max()) if sizes[k] else 0.0
            for k, cc in enumerate(compiled)
        }
        conflicts = {}
        if (shift == 0.0 and len(sol.dropped)) or mixed:
            # only a contradiction can make a row miss visibly: the consistent part is exact
            # (a mixed solve: the soft pairs, and exact ones only through a contradiction)
            conflicts = {cid: miss for cid, miss in residuals.items() if miss > guards.VISIBLE_PX}
        # at the minimiser M delta = C^T lam, so delta^T M delta = lam . (C delta) = lam . (r - miss):
        # an m-vector product instead of a sparse one over the grid (rounding can dip below 0)
        energy = max(0.0, float(lam @ (system.r - final_miss))) if m else 0.0
        t_end = time.perf_counter()
        self.last_stats = {
            "constraints": len(compiled),
            "rows": mc,
            "rank": int(kept[:mc].sum()),
            "scale_held": gauge,
            "new_vertices": new_vertices,
            "fresh_blocks": fresh_blocks,
            "refinements": ref.refinements,
            # constraints this solve treated as dragged (the others' factor kept, asapcore.solve.drag)
            "dragged": self._dragged,
            "given_up": 0 if self._given_up is None else len(self._given_up),  # rows out of reach (reach rule)
            "ms_compile": (t_compile - t_start) * 1e3,
            "ms_green": (t_gamma - t_compile) * 1e3,
            "ms_blocks": (t_blocks - t_gamma) * 1e3,
            "ms_dense": (t_dense - t_blocks) * 1e3,
            "ms_back": (t_back - t_dense) * 1e3,
            "ms_total": (t_end - t_start) * 1e3,
        }
        if (guards.RETRY_FOLDS and self._gap is None and shift == 0.0 and mc
                and guards.near_dependent_folds(self.grid, vertices, system.C, int(kept[:mc].sum()))):
            raise guards.NearDependent()
        held = ref.system_residual()[kept] if m and kept.any() else np.zeros(0)
        guards.check_meaningful(self.grid, vertices, held, conflicts, compiled, owners,
                                system.C if exact_rows else None)
        if shift == 0.0 and mc and self._given_up is None and self._gap is None and self._keep_unresolved:
            self._out_of_reach(system, delta)
        if conflicts and strict:
            guards.raise_conflict(conflicts, self.border, bool(len(sol.kept)))
        return Warp(
            self.grid,
            vertices,
            energy=energy,
            residuals=residuals,
            solve_time_ms=(t_end - t_start) * 1e3,
            info=dict(self.last_stats, alpha=self.alpha, beta=self.beta, border=self.border,
                      precision=None if exact_rows else float(np.sqrt(shift))),
            conflicts=conflicts,
        )

    #: below this many rows a fresh factorisation is as quick as the bookkeeping of a drag
    drag_min_rows = 64

    def _saddle(self, system: RowSystem, drag: DragStep | None, shift: float | np.ndarray,
                force: np.ndarray | None = None) -> Saddle:
        """The dense saddle solve of ``system``'s rows (:func:`asapcore.solve.saddle.solve_saddle`).

        Its factor: the drag's (see :mod:`asapcore.solve.drag`) during a drag, which reuses
        the factor of every row but the dragged constraint's and never builds the whole of
        ``A``; else the rank-revealing factor of :func:`asapcore.solve.rank.factor_rows`.
        """

        def factor() -> tuple[np.ndarray, np.ndarray, DenseSolve]:
            if drag is not None:
                assert self._drags.state is not None  # a DragStep comes with its factor
                split = drag_factor(self._drags.state, drag, system)
                if split is not None:
                    self._dragged = len(self._drags.state.k)
                    return split
                # the Gram rank and the drag's factor disagree on a dependent row: plain factor
            kept, dropped, a_solve, unresolved = factor_rows(system.A(), shift, system.C, self._gap,
                                                             self._keep_unresolved, force, self._given_up)
            if unresolved is not None:
                self._a_unresolved = unresolved
            return kept, dropped, a_solve

        return solve_saddle(factor, system.A_cols, system.B, system.r, system.C, system.mc, self._given_up)
