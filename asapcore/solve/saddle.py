"""The dense saddle solve on the independent rows and its refinement (GMRES) to ``ROW_TOLERANCE``.

``[[A, B], [B^T, 0]] [lam; a] = [t; 0]`` with ``A = C K^-1 C^T`` on the kept rows, ``B = C N``.
As beta -> 0, ``K^-1`` has large entries and the first pass can miss the rows by 1e-4 px on a
201^2 grid, so :class:`Refinement` runs GMRES on the kept rows, right-preconditioned by the
dense factor (each step one dense solve and one back-substitution), until every row holds to
``ROW_TOLERANCE``; dependent rows follow the kept ones, which are held tighter while that helps.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .rank import DenseSolve, RowMatrix, dependency, independent_rows
from .system import RowSystem

__all__ = ["ROW_TOLERANCE", "REFINE_STEPS", "Saddle", "solve_saddle", "Refinement"]

#: largest miss (px) of a constraint row accepted without another refinement step
ROW_TOLERANCE = 2e-6
#: GMRES steps that must halve the refinement's residual, else it has stalled at rounding
REFINE_STEPS = 24

#: ``() -> (kept rows in factor order, dependent rows, a_solve)``
RowFactor = Callable[[], tuple[np.ndarray, np.ndarray, DenseSolve]]


@dataclass
class Saddle:
    """The dense solve's outcome: multipliers, null-space motion, the row split, a re-solver."""

    lam: np.ndarray
    a: np.ndarray
    kept: np.ndarray  # independent rows, in factor order
    dropped: np.ndarray  # numerically dependent rows
    dense_solve: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None
    free_null: np.ndarray  # null-space motions no row sees
    target: np.ndarray  # right-hand side the kept rows are met to
    share: Callable[[np.ndarray], np.ndarray] | None  # e -> target sharing the dependent rows' misses e


def solve_saddle(factor: RowFactor, A_cols: Callable[[np.ndarray, np.ndarray], np.ndarray], B: np.ndarray,
                 r: np.ndarray, c_rows: RowMatrix, mc: int, given_up: np.ndarray | None = None) -> Saddle:
    """Solve ``[[A, B], [B^T, 0]] [lam; a] = [t; 0]`` on the independent rows.

    The rank-revealing ``factor`` splits the rows into independent (kept) and dependent ones
    (``C_d = W C_k`` to rounding, ``W = A_dk A_kk^-1``).  The dependent rows are met when
    their right-hand side agrees, ``e = r_d - W r_k = 0``; otherwise the rows' misses are
    shared in the least-squares sense: the kept rows aim at ``t = r_k + W^T y`` with
    ``(I + W W^T) y = e``, which minimises the sum of squared misses (px) of kept and
    dependent rows together, and everything independent is still met exactly.
    """
    m, nnull = B.shape
    if m == 0:
        return Saddle(np.zeros(0), np.zeros(nnull), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64),
                      None, np.eye(nnull), r.copy(), None)
    order_kept, dropped, a_solve = factor()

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

    def dense_solve(rhs_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lam, a) for right-hand side ``rhs_rows`` (length m) on the kept rows."""
        lam = np.zeros(m)
        if not len(order_kept):
            return lam, np.zeros(nnull)
        z = a_solve(rhs_rows[order_kept])
        at = np.linalg.solve(S4, Bt.T @ z) if brank else np.zeros(0)
        lam[order_kept] = z - Y @ at
        return lam, Ub @ at

    def share(e: np.ndarray) -> np.ndarray:
        """Right-hand side of the kept rows that shares the dependent rows' misses ``e``."""
        target = r.copy()
        if len(order_kept):
            loose = given_up is not None and bool(np.isin(dropped, given_up).any())
            Wt = dependency(c_rows, order_kept, dropped, mc, loose)
            if Wt is None:
                Wt = a_solve(A_cols(order_kept, dropped))  # (kept, dropped): W^T in A's metric
            y = np.linalg.solve(np.eye(len(dropped)) + Wt.T @ Wt, e)
            target[order_kept] += Wt @ y
        return target

    lam, a = dense_solve(r)
    free_null = vt[brank:].T if nnull else np.zeros((0, 0))
    return Saddle(lam, a, order_kept, dropped, dense_solve, free_null, r.copy(), share)


class Refinement:
    """The solve's state while it is refined: the saddle, ``lam``, ``delta``, the rows' misses.

    ``shift`` is ``precision^2`` for soft rows (0 for exact ones), one number for every row or
    an array over the rows (a mixed solve): the kept rows then aim at ``C delta + shift lam =
    target``.
    """

    def __init__(self, system: RowSystem, sol: Saddle, shift: float | np.ndarray):
        self.system = system
        self.shift = shift
        #: some rows are held exactly: dependent rows (all exact) must follow the kept ones
        self.exact = bool(np.any(np.asarray(shift) == 0.0))
        self.tol = ROW_TOLERANCE
        self.refinements = 0
        self.adopt(sol)

    def adopt(self, sol: Saddle) -> None:
        """Start from the saddle ``sol``: its multipliers, one back-substitution, the misses."""
        self.sol = sol
        self.lam = sol.lam
        self.kept = np.zeros(self.system.m, dtype=bool)
        self.kept[sol.kept] = True
        self.delta = self.system.back_substitute(self.lam, sol.a)
        self.final_miss = self.system.row_residual(self.delta) if self.system.m else np.zeros(0)

    def snapshot(self) -> tuple:
        return self.sol, self.lam, self.delta, self.final_miss, self.kept

    def restore(self, state: tuple) -> None:
        self.sol, self.lam, self.delta, self.final_miss, self.kept = state

    def system_residual(self) -> np.ndarray:
        """What the rows still miss of their aim (``target``, soft rows: ``- shift lam``)."""
        return self.final_miss + (self.sol.target - self.system.r) - self.shift * self.lam

    def refine(self, limit: int | None = None) -> None:
        """GMRES on the kept rows until they hold or it stalls (see the module's docstring).

        ``limit`` bounds the steps; by default as many as there are kept rows (where GMRES
        ends in exact arithmetic), at least ``REFINE_STEPS``.
        """
        # GMRES on the kept rows, right-preconditioned by the dense factor: z -> C K^-1 C^T
        # applied through the sparse factor (one back-substitution per step) after the
        # dense solve.  Plain refinement is the first step of it; where the dense factor
        # is far from the sparse one (rows near-dependent, cond(A) near 1/eps) plain
        # refinement contracted by 0.98 a step (6e-3 px after 4, 1e-3 after 100), while
        # the Krylov space holds the directions the dense factor gets wrong.  How many
        # those are depends on the scene, so no fixed count of steps is right: a cap of 24
        # left consistent scenes at 1e-5..5e-5 px (a junction scene at beta 3 on 60 cells
        # needs 32 steps, a facade at beta 10 on 90 cells 46).  GMRES therefore runs until
        # the rows hold or it stalls: REFINE_STEPS steps that do not halve its residual, or
        # a restart from the true residual that did not halve it (the floor set by the
        # back-substitution's own rounding, where more steps cannot help).
        system, shift, tol = self.system, self.shift, self.tol
        m, r = system.m, system.r
        if limit is None:
            limit = max(REFINE_STEPS, int(self.kept.sum()))
        steps = 0
        goal = tol
        last_dep = np.inf
        last_res = np.inf
        while m and self.kept.any() and steps < limit:
            sol, kept = self.sol, self.kept
            res = self.system_residual()[kept]
            res_max = float(np.abs(res).max())
            if res_max <= goal:
                # Dependent rows follow the kept ones, C_d = W C_k: through a large W
                # (near-dependent kept rows) a kept miss of 2e-6 px became a dependent
                # one of 1.3e-4 px on a consistent facade.  Hold the kept rows tighter
                # while that helps; a contradiction's miss does not shrink, and stops it.
                dep = float(np.abs(self.final_miss[sol.dropped]).max()) if len(sol.dropped) and self.exact else 0.0
                if dep <= tol or dep > 0.5 * last_dep or goal < 1e-12:
                    return
                last_dep = dep
                goal = max(goal * 0.3 * tol / dep, 1e-13)
                last_res = np.inf
                if res_max <= goal:
                    continue
            elif res_max > 0.5 * last_res:
                return  # the last run of GMRES did not halve the miss: rounding's floor
            last_res = res_max
            assert sol.dense_solve is not None  # m > 0
            beta0 = float(np.linalg.norm(res))
            V = [res / beta0]
            cols: list[np.ndarray] = []  # the Hessenberg matrix's columns, rotated to triangular
            cs: list[float] = []
            sn: list[float] = []
            g = [beta0]  # the rotated right-hand side: after step j, |g[j]| is the residual's norm
            norms = [beta0]
            dirs = []
            j = 0
            while steps < limit:
                v = np.zeros(m)
                v[kept] = V[j]
                dlam, da = sol.dense_solve(v)
                dd = system.back_substitute(dlam, da)
                dirs.append((dlam, dd))
                w = ((r - system.row_residual(dd)) + shift * dlam)[kept]
                h = np.zeros(j + 2)
                for i in range(j + 1):  # modified Gram-Schmidt
                    h[i] = float(V[i] @ w)
                    w = w - h[i] * V[i]
                h[j + 1] = float(np.linalg.norm(w))
                steps += 1
                self.refinements += 1
                breakdown = h[j + 1] <= 1e-300
                if not breakdown:
                    V.append(w / h[j + 1])
                for i in range(j):  # the earlier Givens rotations, then a new one
                    h[i], h[i + 1] = cs[i] * h[i] + sn[i] * h[i + 1], -sn[i] * h[i] + cs[i] * h[i + 1]
                rho = float(np.hypot(h[j], h[j + 1]))
                c_j, s_j = (h[j] / rho, h[j + 1] / rho) if rho > 0 else (1.0, 0.0)
                cs.append(c_j)
                sn.append(s_j)
                h[j], h[j + 1] = rho, 0.0
                cols.append(h)
                g.append(-s_j * g[j])
                g[j] = c_j * g[j]
                j += 1
                norms.append(abs(g[j]))
                if norms[j] <= 0.1 * goal or breakdown:
                    break
                if j >= REFINE_STEPS and norms[j] > 0.5 * norms[j - REFINE_STEPS]:
                    break  # REFINE_STEPS steps without halving: stalled at rounding
            y = np.zeros(j)
            for i in range(j - 1, -1, -1):  # back-substitution in the rotated (triangular) Hessenberg
                acc = g[i] - sum(cols[k][i] * y[k] for k in range(i + 1, j))
                y[i] = acc / cols[i][i] if cols[i][i] != 0 else 0.0
            for yi, (dlam, dd) in zip(y, dirs):
                self.lam = self.lam + yi * dlam
                self.delta = self.delta + yi * dd
            self.final_miss = system.row_residual(self.delta)

    def settle(self, resolve: Callable[[np.ndarray], Saddle], too_far: Callable[[np.ndarray], bool],
               given_up: np.ndarray | None = None, may_promote: bool = True) -> bool:
        """Refine, promote dependent rows that are independent after all, share contradictions.

        ``resolve(force)`` is the saddle solved again with the rows ``force`` counted
        independent; ``too_far(delta)`` says a displacement is meaningless; ``given_up``: rows
        counted dependent by the reach rule (:mod:`asapcore.solve.reach`), never promoted;
        ``may_promote`` False keeps the row split as it is (rows were counted dependent on
        purpose, see ``DEPENDENT_GAP``).  Returns whether rows were promoted (the row split changed).
        """
        # Iterative refinement: K^-1 is applied with the rounding of an ill-conditioned factor
        # (beta -> 0), so the rows may miss by more than we accept.  Each step costs one
        # back-substitution and is skipped when the rows already hold.  The kept rows aim at
        # ``sol.target`` (their own right-hand side, moved by the least-squares share of any
        # contradiction) and, for soft rows, at ``C delta + shift lam = target``.
        tol, mc = self.tol, self.system.mc
        promoted = False
        self.refine()
        if may_promote and len(self.sol.dropped) and self.exact:
            # A row the Gram rank called dependent (within sqrt(m eps) of the others' span: the
            # Gram matrix squares distances) may still be independent in double precision; then
            # meeting the kept rows leaves it missing by (its distance) x (how far the warp moves),
            # 1e-4 px on consistent facades.  Such a row is promoted and the solve redone; a row
            # within rounding of the others' span (a point pinned twice) stays dependent.
            dropped = self.sol.dropped
            missing = dropped[(np.abs(self.final_miss[dropped]) > tol) & (dropped < mc)]
            if given_up is not None:
                missing = missing[~np.isin(missing, given_up)]  # independent, but out of reach
            promote = independent_rows(self.system.C, self.sol.kept, missing, mc) if len(missing) else missing
            if len(promote):
                first = self.snapshot()
                self.adopt(resolve(promote))
                self.refine()
                if (not (self.kept.any() and float(np.abs(self.system_residual()[self.kept]).max()) <= tol)
                        or too_far(self.delta)):
                    # the enlarged factor could not hold them, or only by a meaningless stretch
                    self.restore(first)
                else:
                    promoted = True
        sol = self.sol
        if len(sol.dropped):
            # The dependent rows' misses once the kept ones hold, measured on the refined solve
            # (W itself carries the factor's rounding).  Beyond rounding they contradict: share.
            e = self.final_miss[sol.dropped]
            if float(np.abs(e).max()) > tol:
                e = np.where(np.abs(e) > tol, e, 0.0)  # rows already held stay out of it
                assert sol.share is not None  # rows were dropped, so there are rows
                sol.target = sol.share(e)
                self.refine()
        return promoted
