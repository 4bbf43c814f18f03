"""The drag state: while one constraint is edited on consecutive solves, keep everyone else's factor.

``A = [[A11, A12], [A21, A22]]`` with ``A11`` (every row but the dragged constraint's) factored
once, ``A11 = U11^T U11``, and the coupling ``P = U11^-T T1 A0[others, k]`` kept while only the
dragged constraint's reference side moves; each event factors only the Schur complement
``S = A22 - W^T W`` (``W = P T_k^T``), whose size is one constraint's rows.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import lapack

from .constraints import CompiledConstraint
from .rank import RANK_RTOL, DenseSolve, check_info, pivoted_cholesky, trsolve
from .system import RowSystem

__all__ = ["DragFactor", "DragStep", "DragTracker", "drag_factor"]


@dataclass
class DragFactor:
    """The kept factor of every row but those of the dragged constraint ``k``."""

    k: int
    others: list  # the other constraints (compiled), by identity
    U11: np.ndarray
    local1: np.ndarray  # kept rows of A11, positions among the others' rows
    local_dropped1: np.ndarray
    shift: float
    diag_max: float  # of the whole A (+ shift): the rank rule is relative to it
    pkey: object = None  # moving-side key of k for which P holds
    P: np.ndarray | None = None
    kept1: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))  # rows of A
    dropped1: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))


@dataclass
class DragStep:
    """What one drag event needs: the dragged rows, the coupling's source, ``A22``."""

    rows_k: np.ndarray
    Tk: np.ndarray  # the dragged constraint's dense T (m_k, 2 s_k)
    sk: slice  # its sample coordinates
    key: object  # its moving-side key
    A22: np.ndarray


class DragTracker:
    """Recognises a drag (the same constraint edited twice running) and keeps its factor."""

    def __init__(self) -> None:
        self.last_compiled: list | None = None
        self.last_changed: int | None = None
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
        changed = [j for j, (a, b) in enumerate(zip(compiled, prev)) if a is not b]
        if len(changed) != 1:
            self.forget()
            return None
        k = changed[0]
        if self.last_changed != k:  # first edit of this constraint: plain factorisation
            self.state, self.last_changed = None, k
            return None
        offsets, sample_off = system.offsets, system.sample_off
        rows_k = np.arange(offsets[k], offsets[k + 1])
        rows_other = np.r_[np.arange(0, offsets[k]), np.arange(offsets[k + 1], m)]
        others = [c for j, c in enumerate(compiled) if j != k]
        dc = self.state
        if (dc is None or dc.k != k or dc.shift != shift
                or any(a is not b for a, b in zip(dc.others, others))):
            A = system.A()
            diag_max = float(np.max(np.diag(A))) + shift
            A11 = A[np.ix_(rows_other, rows_other)] + shift * np.eye(len(rows_other))
            U11, local1, local_dropped1 = pivoted_cholesky(A11)
            dc = DragFactor(k, others, U11, local1, local_dropped1, shift, diag_max)
            self.state = dc
        dc.kept1 = rows_other[dc.local1]
        dc.dropped1 = rows_other[dc.local_dropped1]
        sk = slice(sample_off[k], sample_off[k + 1])
        Tk = compiled[k].T
        A22 = Tk @ system.a0_full[sk, sk] @ Tk.T + shift * np.eye(len(rows_k))
        return DragStep(rows_k, Tk, sk, keys[k], A22)


def coupling(dc: DragFactor, step: DragStep, system: RowSystem) -> np.ndarray:
    """``W = U11^-T A12``; ``P = U11^-T T1 A0[others, k]`` is fixed while only k's reference side moves."""
    if dc.pkey != step.key or dc.P is None:
        G = np.asarray(system.T()[dc.kept1] @ system.a0_full[:, step.sk])
        dc.P = trsolve(dc.U11, G, trans=1)
        dc.pkey = step.key
    return dc.P @ step.Tk.T


def drag_factor(dc: DragFactor, step: DragStep, system: RowSystem) -> tuple[np.ndarray, np.ndarray, DenseSolve]:
    """Block factor for a drag of constraint ``k``: ``A11`` (all other rows) is kept.

    Returns ``(kept, dropped, a_solve)`` like :func:`asapcore.solve.rank.factor_rows`, kept
    rows in the factor's order.
    """
    rows_k = step.rows_k
    W = coupling(dc, step, system)
    S = step.A22 - W.T @ W
    # the same rank rule as the full factor, relative to the whole of A
    c, piv, rank, info = lapack.dpstrf(S, tol=RANK_RTOL * (len(dc.kept1) + len(rows_k)) * dc.diag_max, lower=0)
    check_info("dpstrf", info)
    piv = piv[: len(rows_k)] - 1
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
