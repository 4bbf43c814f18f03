"""Rows no photo-scale warp can hold: the reach of an exact solve (issue 8, contradictory scenes).

An exact solve of rows ``C x = r`` that are nearly dependent amplifies any disagreement of their
targets by the inverse of how nearly dependent they are.  Along a direction ``u_k`` of the rows'
space (an eigenvector of the Gram matrix ``C C^T``, eigenvalue ``s_k^2``) every exact solution
moves the vertices by at least ``|u_k . r| / s_k`` px, whatever the energy: ``u_k^T C = s_k
v_k^T`` with ``|v_k| = 1``, so ``|u_k . r| = s_k |v_k . x|``.  The least such motion over all
directions together is the minimum-norm solution ``x_mn = C^T G^+ r``; its largest entry is the
*reach* of the rows, the same quantity by which the tests' oracle
(:func:`asapcore.experiments.robustness.rows_consistent`) calls a scene consistent (reach within
the photo's diagonal).

The rule: when the reach exceeds the photo's diagonal, no warp of photo scale meets the rows, so
no person meant all of them exactly (two line ends 1e-3 px apart asked 1.4 px apart need 14,794
px).  The directions that need the most motion per px of target are given up, one at a time,
until what is left reaches no farther than the diagonal; the rows that span them are then counted
as dependent and their disagreement shared in least squares (named in ``Warp.conflicts``).  A
scene the oracle calls consistent has an exact solution within the diagonal, so its reach is
within the diagonal too and the rule never touches it: it cannot produce a false conflict.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

__all__ = ["Reach", "OutOfReach", "unreachable_rows", "beyond_photo"]


class OutOfReach(Exception):
    """Internal: an exact solve needs rows no photo-scale warp holds; solve again without them."""

    def __init__(self, rows: np.ndarray):
        super().__init__(f"{len(rows)} rows out of reach")
        self.rows = rows


def beyond_photo(extent: tuple[float, float, float, float], delta: np.ndarray) -> float | None:
    """The photo's diagonal (px) if the displacement ``delta`` moves a vertex farther, else None.

    The cheap test made after every exact solve: a solve that moves no vertex beyond the
    diagonal is itself an exact solution of photo scale, and needs no further look.
    """
    x0, y0, x1, y1 = extent
    diagonal = float(np.hypot(x1 - x0, y1 - y0))
    return diagonal if float(np.abs(delta).max(initial=0.0)) > diagonal else None


@dataclass(frozen=True)
class Reach:
    """What :func:`unreachable_rows` found.

    ``rows``: rows to count as dependent (positions in ``C``), sorted; empty when the rows
    reach no farther than allowed.  ``before`` / ``after``: the minimum-norm reach (px) of all
    the rows and of what is left once the given-up directions are removed.
    """

    rows: np.ndarray
    before: float
    after: float


def unreachable_rows(C: sp.spmatrix, r: np.ndarray, limit_px: float) -> Reach:
    """The rows along which meeting ``C x = r`` exactly needs a motion beyond ``limit_px``.

    Parameters
    ----------
    C : (m, k) sparse rows on the free coordinates (held border coordinates removed or zero).
    r : (m,) what each row asks of the displacement (px).
    limit_px : largest vertex motion (px) a photo-scale warp may need (the photo's diagonal).

    Notes
    -----
    Directions at the Gram matrix's rounding (eigenvalue below ``m eps`` of the largest) are
    left out: those rows are dependent already, and the solver shares their misses.  The rows
    given up are chosen by a pivoted QR of the given-up directions' components: the rows that
    carry the most of them, one row per direction.
    """
    C = sp.csr_matrix(C)
    m = C.shape[0]
    if m == 0:
        return Reach(np.zeros(0, dtype=np.int64), 0.0, 0.0)
    G = (C @ C.T).toarray()
    ev, U = np.linalg.eigh(G)
    top = float(ev[-1]) if len(ev) else 0.0
    valid = ev > m * np.finfo(float).eps * top
    if not top > 0 or not valid.any():
        return Reach(np.zeros(0, dtype=np.int64), 0.0, 0.0)
    q = U.T @ np.asarray(r, dtype=float)
    safe = np.where(valid, ev, 1.0)
    coef = np.where(valid, q / safe, 0.0)  # x_mn = C^T U coef
    need = np.where(valid, np.abs(q) / np.sqrt(safe), 0.0)  # px of motion each direction needs
    CT = C.T.tocsr()

    def reach(c):
        return float(np.abs(CT @ (U @ c)).max())

    before = after = reach(coef)
    given_up: list[int] = []
    for k in np.argsort(-need):
        if after <= limit_px or need[k] <= 0.0:
            break
        coef[k] = 0.0
        given_up.append(int(k))
        after = reach(coef)
    if not given_up:
        return Reach(np.zeros(0, dtype=np.int64), before, after)
    _, _, piv = sla.qr(U[:, given_up].T, pivoting=True, mode="economic")
    return Reach(np.sort(piv[: len(given_up)]).astype(np.int64), before, after)
