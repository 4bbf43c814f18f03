"""The drag state: while the same constraints are edited on consecutive solves, keep everyone else's factor.

``A = [[A11, A12], [A21, A22]]`` with ``A11`` (every row but the dragged constraints') factored
once, ``A11 = U11^T U11``, and the coupling ``P = U11^-T T1 A0[others, k]`` kept while only the
dragged constraints' reference sides move; each event factors only the Schur complement
``S = A22 - W^T W`` (``W = P T_k^T``), whose size is the dragged rows'.  Usually one constraint
is dragged; an endpoint shared by several lines (the canvas grabs every endpoint under the
pointer) drags them all, and ``k`` is then the set of them.

Which rows are dependent is decided as in the plain solve (:func:`asapcore.solve.rank.factor_rows`),
on the rows' Gram matrix ``C C^T``: ``A11`` is factored on the other rows the Gram rank keeps
(once per drag), and when the Schur complement ``S`` finds a dependent row among the dragged
ones, the Gram matrix's own Schur complement says which ones are dependent.  Where it names
other rows (two dragged rows dependent on each other: either may go), ``S`` is factored on the
rows the Gram rank keeps; where even those are not independent by ``S`` (or ``A11`` cannot
resolve a row the Gram rank keeps) the frame takes the plain factorisation instead.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import block_diag, lapack

from .constraints import CompiledConstraint
from .rank import RANK_RTOL, DenseSolve, check_info, pivoted_cholesky, trsolve
from .system import RowSystem

__all__ = ["DragFactor", "DragStep", "DragTracker", "drag_factor", "MAX_DRAGGED"]

#: most constraints one drag moves together and still keeps the others' factor (a shared
#: endpoint moves every line that ends there; past a handful, the Schur complement is as large
#: as the plain factorisation)
MAX_DRAGGED = 6


@dataclass
class DragFactor:
    """The kept factor of every row but those of the dragged constraints ``k`` (positions)."""

    k: tuple[int, ...]
    others: list  # the other constraints (compiled), by identity
    U11: np.ndarray
    local1: np.ndarray  # kept rows of A11, positions among the others' rows
    local_dropped1: np.ndarray
    shift: float
    diag_max: float  # of the whole A (+ shift): the rank rule is relative to it
    pkey: object = None  # moving-side keys of k for which P holds
    P: np.ndarray | None = None
    #: exact rows: the Gram factor of the other rows it keeps (``Ug``, in its pivot order), those
    #: rows of ``C`` (positions of A), and the other rows' Gram matrix's largest diagonal entry
    Ug: np.ndarray | None = None
    gram_local: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # among the others
    gram_diag: float = 0.0
    gram_rows: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # rows of A, this solve
    kept1: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # rows of A
    dropped1: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@dataclass
class DragStep:
    """What one drag event needs: the dragged rows, the coupling's source, ``A22``."""

    rows_k: np.ndarray
    Tk: np.ndarray  # the dragged constraints' dense T (m_k, 2 s_k), block diagonal for several
    sk: slice | np.ndarray  # their sample coordinates
    key: object  # their moving-side keys
    A22: np.ndarray


class DragTracker:
    """Recognises a drag (the same constraint edited twice running) and keeps its factor."""

    def __init__(self) -> None:
        self.last_compiled: list | None = None
        self.last_changed: tuple[int, ...] | None = None
        self.state: DragFactor | None = None

    def forget(self) -> None:
        """No drag now: the next edit starts afresh."""
        self.state, self.last_changed = None, None

    def plan(self, compiled: Sequence[CompiledConstraint], keys: tuple, system: RowSystem, shift: float,
             min_rows: int) -> DragStep | None:
        """The drag step for this solve, or None for a plain factorisation."""
        m = system.m
        prev, self.last_compiled = self.last_compiled, list(compiled)
        if prev is None or len(prev) != len(compiled) or m < min_rows:
            self.forget()
            return None
        k = tuple(j for j, (a, b) in enumerate(zip(compiled, prev)) if a is not b)
        if not k or len(k) > MAX_DRAGGED:
            self.forget()
            return None
        if self.last_changed != k:  # first edit of these constraints: plain factorisation
            self.state, self.last_changed = None, k
            return None
        offsets, sample_off = system.offsets, system.sample_off
        dragged = set(k)
        rows_k = np.concatenate([np.arange(offsets[j], offsets[j + 1]) for j in k])
        rows_other = np.concatenate([np.arange(offsets[j], offsets[j + 1]) for j in range(len(compiled))
                                     if j not in dragged] + [np.arange(offsets[len(compiled)], m)])
        others = [c for j, c in enumerate(compiled) if j not in dragged]
        dc = self.state
        if (dc is None or dc.k != k or dc.shift != shift
                or any(a is not b for a, b in zip(dc.others, others))):
            A = system.A()
            diag_max = float(np.max(np.diag(A))) + shift
            A11 = A[np.ix_(rows_other, rows_other)] + shift * np.eye(len(rows_other))
            if shift:  # soft rows: the rank of A + shift I, as in the plain solve
                U11, local1, local_dropped1 = pivoted_cholesky(A11)
                dc = DragFactor(k, others, U11, local1, local_dropped1, shift, diag_max)
            else:
                dc = _exact_factor(k, others, A11, rows_other, system, diag_max)
                if dc is None:  # A cannot resolve rows the Gram rank keeps: plain factorisations
                    self.state = None
                    return None
            self.state = dc
        dc.kept1 = rows_other[dc.local1]
        dc.dropped1 = rows_other[dc.local_dropped1]
        dc.gram_rows = rows_other[dc.gram_local]  # (the dragged rows' count can change: positions move)
        if len(k) == 1:
            sk: slice | np.ndarray = slice(sample_off[k[0]], sample_off[k[0] + 1])
            Tk = compiled[k[0]].T
            a0 = system.a0_full[sk, sk]
        else:
            sk = np.concatenate([np.arange(sample_off[j], sample_off[j + 1]) for j in k])
            Tk = block_diag(*(compiled[j].T for j in k))
            a0 = system.a0_full[np.ix_(sk, sk)]
        A22 = Tk @ a0 @ Tk.T + shift * np.eye(len(rows_k))
        return DragStep(rows_k, Tk, sk, tuple(keys[j] for j in k), A22)


def _exact_factor(k: tuple[int, ...], others: list, A11: np.ndarray, rows_other: np.ndarray, system: RowSystem,
                  diag_max: float) -> DragFactor | None:
    """The kept factor of exact rows: the Gram rank on the other rows, ``A11`` on those it keeps.

    None when ``A11`` finds a kept row dependent after all (the plain solve then keeps it with a
    shifted factor, see :func:`asapcore.solve.rank.factor_rows`, which a drag does not do).
    """
    C = system.C()
    Co = C[rows_other[rows_other < system.mc]]
    if len(rows_other) != Co.shape[0]:
        return None  # a gauge row: the plain solve
    Go = (Co @ Co.T).toarray()
    Ug, kg, dg = pivoted_cholesky(Go)
    gram_diag = float(np.max(np.diag(Go), initial=0.0))
    rows = np.sort(kg)  # A11's own order: with no dependent row, the factor of all of A11 as before
    U11, ka, da = pivoted_cholesky(A11[np.ix_(rows, rows)], rtol=RANK_RTOL**2)
    if len(da):
        return None
    return DragFactor(k, others, U11, rows[ka], dg, 0.0, diag_max, Ug=Ug, gram_local=kg, gram_diag=gram_diag)


def _gram_dependent(dc: DragFactor, step: DragStep, system: RowSystem) -> np.ndarray:
    """Positions (among the dragged rows) the Gram rank calls dependent on all the other rows."""
    C = system.C()
    Ck = C[step.rows_k]
    G12 = np.asarray((C[dc.gram_rows] @ Ck.T).todense())
    assert dc.Ug is not None
    Wg = trsolve(dc.Ug, G12, trans=1)
    Gk = np.asarray((Ck @ Ck.T).todense())
    Sg = Gk - Wg.T @ Wg
    # the plain solve's rule on the whole Gram matrix: a pivot below m eps max(diag G) is zero
    tol = RANK_RTOL * system.mc * max(dc.gram_diag, float(np.max(np.diag(Gk), initial=0.0)))
    _, piv, rank, info = lapack.dpstrf(Sg, tol=tol, lower=0)
    check_info("dpstrf", info)
    return np.sort(piv[rank : len(step.rows_k)] - 1)


def coupling(dc: DragFactor, step: DragStep, system: RowSystem) -> np.ndarray:
    """``W = U11^-T A12``; ``P = U11^-T T1 A0[others, k]`` is fixed while only k's reference side moves."""
    if dc.pkey != step.key or dc.P is None:
        G = np.asarray(system.T()[dc.kept1] @ system.a0_full[:, step.sk])
        dc.P = trsolve(dc.U11, G, trans=1)
        dc.pkey = step.key
    return dc.P @ step.Tk.T


def drag_factor(dc: DragFactor, step: DragStep, system: RowSystem
                ) -> tuple[np.ndarray, np.ndarray, DenseSolve] | None:
    """Block factor for a drag of the constraints ``k``: ``A11`` (all other rows) is kept.

    Returns ``(kept, dropped, a_solve)`` like :func:`asapcore.solve.rank.factor_rows`, kept
    rows in the factor's order, the dropped ones those the Gram rank drops; None when ``S`` on
    the rows the Gram rank keeps is not of full rank (the frame then takes the plain
    factorisation).
    """
    rows_k = step.rows_k
    W = coupling(dc, step, system)
    S = step.A22 - W.T @ W
    # the same rank rule as the full factor, relative to the whole of A
    tol = RANK_RTOL * (len(dc.kept1) + len(rows_k)) * dc.diag_max
    c, piv, rank, info = lapack.dpstrf(S, tol=tol, lower=0)
    check_info("dpstrf", info)
    piv = piv[: len(rows_k)] - 1
    if dc.shift == 0.0 and rank < len(rows_k):
        # S found a dependent row: the rows' own (Gram) rank says which ones are dependent
        gram_dropped = _gram_dependent(dc, step, system)
        if not np.array_equal(np.sort(piv[rank:]), gram_dropped):
            # two dragged constraints dependent on each other (a shared endpoint's samples):
            # either row of such a pair may be the dropped one, and S picked the other one.
            # Factor S on the rows the Gram rank keeps; it must find them independent.
            keep = np.setdiff1d(np.arange(len(rows_k)), gram_dropped)
            c, piv_keep, rank, info = lapack.dpstrf(S[np.ix_(keep, keep)], tol=tol, lower=0)
            check_info("dpstrf", info)
            if rank < len(keep):
                return None
            piv = np.concatenate([keep[piv_keep[: len(keep)] - 1], gram_dropped])
    U2 = np.triu(c[:rank, :rank])
    Wp = W[:, piv[:rank]]
    U11 = dc.U11
    r1 = U11.shape[0]

    def a_solve(rhs: np.ndarray) -> np.ndarray:
        b1, b2 = rhs[:r1], rhs[r1:]
        z1 = trsolve(U11, b1, trans=1)
        z2 = trsolve(U2, b2 - Wp.T @ z1, trans=1)
        y2 = trsolve(U2, z2)
        y1 = trsolve(U11, z1 - Wp @ y2)
        return np.concatenate([y1, y2])

    order_kept = np.concatenate([dc.kept1, rows_k[piv[:rank]]])
    dropped = np.concatenate([dc.dropped1, rows_k[piv[rank:]]])
    return order_kept, dropped, a_solve
