"""Which constraint rows are independent: the rank decision, in pixels (docs/architecture.md).

The rank is read off the rows' Gram matrix ``C C^T`` by a pivoted Cholesky (LAPACK ``dpstrf``
with its own numerical-rank rule), not off ``A = C K^-1 C^T``, whose pivots also shrink where
the energy is soft.  ``A`` is then factored on the independent rows.  A dependent row that the
Gram matrix (which squares distances) could not resolve is *promoted* when it lies farther
than ``PROMOTE_RTOL`` from the span of the kept rows; ``dependency`` gives ``C_d = W C_k``
from the rows where the dependency is local.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack

__all__ = ["RANK_RTOL", "PROMOTE_RTOL", "pivoted_cholesky", "trsolve", "factor_rows", "independent_rows",
           "dependency"]

#: relative pivot (per row of A) below which a row is numerically dependent: machine epsilon
RANK_RTOL = float(np.finfo(float).eps)
#: a row farther than this (relative to its norm) from the span of the others is independent in
#: double precision: 1e4 machine epsilons, well clear of the rounding of a least-squares fit
PROMOTE_RTOL = 1e4 * float(np.finfo(float).eps)

#: ``rhs -> A^-1 rhs`` on the kept rows, from a dense factor
DenseSolve = Callable[[np.ndarray], np.ndarray]
#: the constraint rows as a sparse (mc, 2n) matrix, built on first use
RowMatrix = Callable[[], sp.csr_matrix]


def check_info(routine: str, info: int) -> None:
    """LAPACK's ``info``: < 0 is a bad argument (our bug), > 0 a singular triangle."""
    if info < 0:
        raise RuntimeError(f"LAPACK {routine}: argument {-info} is invalid")
    if info > 0 and routine != "dpstrf":  # dpstrf's info = 1 only says "rank deficient"
        raise np.linalg.LinAlgError(f"LAPACK {routine}: the matrix is singular (info {info})")


def trsolve(U: np.ndarray, b: np.ndarray, trans: int = 0) -> np.ndarray:
    """``U^-1 b`` (or ``U^-T b``) for upper-triangular ``U``: LAPACK directly, it is called often."""
    if U.shape[0] == 0:
        return np.zeros_like(b, dtype=float)
    x, info = lapack.dtrtrs(U, b, lower=0, trans=trans)
    check_info("dtrtrs", info)
    return x


def pivoted_cholesky(A: np.ndarray, rtol: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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
    check_info("dpstrf", info)
    piv = piv[:m] - 1
    return np.triu(c[:rank, :rank]), piv[:rank], piv[rank:]


def factor_rows(A: np.ndarray, shift: float | np.ndarray, c_rows: RowMatrix, gap: float | None = None,
                keep_unresolved: bool = True, force: np.ndarray | None = None,
                demote: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, DenseSolve, bool | None]:
    """Rank-revealing factor of ``A`` (+ ``shift I``): kept rows, dependent rows, a solver.

    Returns ``(kept, dropped, a_solve, unresolved)``; ``unresolved`` (None for soft rows, whose
    rank comes from ``A + shift I`` alone) says whether ``A`` could not resolve some rows the
    Gram rank calls independent.  ``shift``: ``precision^2`` of every row (a number), or of each
    row (an array over ``A``'s rows, 0 for the rows held exactly: a mixed solve, see
    :mod:`asapcore.solve.fold_rule`); only exact rows can be dependent.  ``gap``: rows nearer
    than this to others count as dependent (None: rounding); ``force``: rows shown independent
    after all (see :func:`independent_rows`); ``demote``: rows no photo-scale warp can hold,
    counted as dependent (see :func:`asapcore.solve.reach.unreachable_rows`).
    """
    unresolved = None
    per_row = np.ndim(shift) > 0
    if not per_row and shift:
        A = A + shift * np.eye(A.shape[0])
        U, kept, dropped = pivoted_cholesky(A)
    else:
        # Which rows are dependent is a question about the rows (px), not about K: A's
        # pivots also shrink where the energy is soft (beta -> 0), and a rounding-level
        # threshold on A dropped independent rows (1e-4 px misses).  So the rank is taken
        # from the Gram matrix C C^T; A is then factored on the independent rows, stopping
        # only at pivots that are zero to its own rounding squared.
        C = c_rows()
        m = A.shape[0]
        if per_row:
            # soft rows are never dependent (their shift makes A + shift positive on them):
            # the rank is the exact rows' own
            row_shift = np.asarray(shift, dtype=float)
            soft = np.flatnonzero(row_shift[: C.shape[0]] > 0)
            exact = np.flatnonzero(row_shift[: C.shape[0]] == 0)
            Ce = C[exact]
            G = (Ce @ Ce.T).toarray()
        else:
            G = (C @ C.T).toarray()
        # (a pivot of G is a squared distance of a row from the span of the rows before it)
        _, kg, dg = pivoted_cholesky(G, rtol=None if gap is None else gap**2 / max(1, G.shape[0]))
        if per_row:
            kg, dg = np.r_[exact[kg], soft], exact[dg]
        if force is not None:
            kg, dg = np.r_[kg, force], dg[~np.isin(dg, force)]
        if demote is not None and len(demote):
            given_up = np.isin(kg, demote)
            kg, dg = kg[~given_up], np.r_[dg, kg[given_up]]
        rows = np.sort(np.r_[kg, np.arange(C.shape[0], m)])  # a gauge row is independent
        Ar = A[np.ix_(rows, rows)]
        if per_row:
            Ar = Ar + np.diag(row_shift[rows])
        U, ka, da = pivoted_cholesky(Ar, rtol=RANK_RTOL**2)
        unresolved = bool(len(da) and len(ka))
        if len(da) and len(ka) and keep_unresolved and gap is None:
            # The rows are independent (the Gram rank says so, in px) but A, built from
            # Gamma with the sparse factor's rounding, cannot resolve them: a pivot of A
            # came out at or below its rounding (a row 6e-6 px from the others' span, beta
            # 10).  Dropping it left it missing by 7e-5 px.  Keep every row and factor A
            # shifted by its rounding: the factor is then only the preconditioner of the
            # refinement, which applies the true C K^-1 C^T through the sparse factor.
            # (A's own rounding can make it indefinite by more than eps: grow the shift)
            mu = RANK_RTOL * len(rows) * float(np.max(np.diag(Ar)))
            for _ in range(6):
                U2, ka2, da2 = pivoted_cholesky(Ar + mu * np.eye(len(rows)), rtol=RANK_RTOL**2)
                if not len(da2):
                    U, ka, da = U2, ka2, da2
                    break
                mu *= 100.0
        kept, dropped = rows[ka], np.r_[dg, rows[da]].astype(np.int64)

    def a_solve(rhs: np.ndarray) -> np.ndarray:
        return trsolve(U, trsolve(U, rhs, trans=1))

    return kept, dropped, a_solve, unresolved


def independent_rows(c_rows: RowMatrix, kept: np.ndarray, rows: np.ndarray, mc: int) -> np.ndarray:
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


def dependency(c_rows: RowMatrix, kept: np.ndarray, dropped: np.ndarray, mc: int,
               loose: bool = False) -> np.ndarray | None:
    """``W^T`` with ``C_d = W C_k``, from the rows themselves (px metric), or None.

    Computed on the kept rows that share a coordinate with the dependent ones (a snapped
    vertex, a point pinned twice): there ``W`` is exact to rounding, whereas ``A``'s factor
    would give it with ``cond(A) eps`` (1e-5) of noise spread over every row.  ``loose``: some
    dropped rows were given up by the reach rule, dependent only nearly; their local least-squares
    fit is taken as it is (``A``'s metric would spread their miss over rows far away: 0.06 px
    on lines 200 px from two points 1e-3 px apart).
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
    if not loose and float(np.abs(Ak @ Wl - Ad).max()) > 1e-9 * max(1.0, float(np.abs(Ad).max())):
        return None  # not a local dependency: use A's metric
    Wt = np.zeros((len(kept), len(dropped)))
    Wt[local] = Wl
    return Wt
