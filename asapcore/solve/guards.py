"""What a solve may not return: meaningless results, and conflicts said in words.

The rule (docs/architecture.md, "Meaningless solves"): a warp is never returned when a vertex
is not finite, lies more than ``MAX_EXTENT`` photo sizes outside the photo, or when a row the
solve claims to meet misses by more than ``VISIBLE_PX``; then the Warper retries with rows
closer than ``DEPENDENT_GAP`` counted as dependent, and failing that raises
:class:`UnstableSolve` naming the near-dependent constraints.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from ..errors import ConstraintConflict, UnstableSolve
from ..mesh.grid import Grid
from ..transforms.grid_warp import corner_jacobians
from .constraints import CompiledConstraint
from .rank import pivoted_cholesky

__all__ = ["VISIBLE_PX", "DEPENDENT_GAP", "RETRY_FOLDS", "MAX_EXTENT", "NearDependent", "near_dependent_folds",
           "too_far", "check_meaningful", "near_dependent_ids", "raise_conflict"]

#: a dependent row that misses by more than this (px) is a contradiction.  A hundredth of a
#: pixel: invisible even at 8x zoom (1/12 of a screen pixel), and 10^4 times the solve's own
#: rounding (1e-6 px), so rounding never reads as a conflict and no visible miss goes unnamed.
VISIBLE_PX = 0.01
#: when an exact solve is meaningless (see :func:`check_meaningful`), it is redone with rows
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

RowMatrix = Callable[[], sp.csr_matrix]


class NearDependent(Exception):
    """Internal: the exact solve folds because it meets near-dependent rows; solve again."""


def near_dependent_folds(grid: Grid, vertices: np.ndarray, c_rows: RowMatrix, rank: int) -> bool:
    """True when the warp folds and some kept rows lie within ``DEPENDENT_GAP`` of others.

    Then the fold is the price of meeting rows that are one point to the warp (noisy lines
    sharing an end): 2 lines 1e-3 px apart asked 1.4 px apart fold 304 cells, 19,564 px out.
    """
    quads = vertices[np.asarray(grid.cells)]
    if not np.any(corner_jacobians(quads).min(axis=1) <= 1e-12 * grid.cell_size**2):
        return False
    C = c_rows()
    G = (C @ C.T).toarray()
    _, kg, _ = pivoted_cholesky(G, rtol=DEPENDENT_GAP**2 / max(1, G.shape[0]))
    return len(kg) < rank


def too_far(grid: Grid, delta: np.ndarray) -> bool:
    """Whether a displacement is not finite or moves a vertex over ``MAX_EXTENT`` photo sizes."""
    x0, y0, x1, y1 = grid.extent
    return not (np.all(np.isfinite(delta)) and float(np.abs(delta).max()) <= MAX_EXTENT * max(x1 - x0, y1 - y0))


def check_meaningful(grid: Grid, vertices: np.ndarray, held: np.ndarray, conflicts: dict,
                     compiled: Sequence[CompiledConstraint], owners: np.ndarray,
                     c_rows: RowMatrix | None = None) -> None:
    """Raise :class:`UnstableSolve` when the result is numerically meaningless.

    A warp is never returned when a vertex is not finite, lies more than ``MAX_EXTENT``
    photo sizes outside the photo, or when a row the solve claims to meet (a kept row, met to
    its target, misses ``held``) misses by more than ``VISIBLE_PX``.  Any of these means the
    dense factor could not hold the rows.
    """
    x0, y0, x1, y1 = grid.extent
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
    ids = near_dependent_ids(c_rows, owners, compiled) if c_rows is not None else []
    if not ids and conflicts:
        ids = sorted(conflicts, key=lambda i: -conflicts[i])
    ids = ids or [cc.id for cc in compiled]
    names = ", ".join(str(i) for i in ids[:6]) + (f" and {len(ids) - 6} more" if len(ids) > 6 else "")
    verb = "constraint {} is too close to another" if len(ids) == 1 else "constraints {} are too close to each other"
    raise UnstableSolve(
        f"the solve {reason}: {verb.format(names)} to hold exactly "
        "(move or remove one of them, or use soft constraints)", tuple(ids))


def near_dependent_ids(c_rows: RowMatrix, owners: np.ndarray, compiled: Sequence[CompiledConstraint]) -> list:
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


def raise_conflict(conflicts: dict, border: str, any_kept: bool, folds: int = 0) -> None:
    """Raise :class:`ConstraintConflict` for ``conflicts`` ({id: miss px}), said in words.

    ``any_kept``: whether some row was independent (else a lone constraint only asks what a
    held ``border`` forbids).  ``folds``: the pairs could all hold, but only by folding this
    many cells (the fold rule, :mod:`asapcore.solve.fold_rule`).
    """
    ids = sorted(conflicts, key=lambda i: -conflicts[i])
    miss = max(conflicts.values())
    names = ", ".join(str(i) for i in ids)
    if folds:
        noun = "constraint" if len(ids) == 1 else "constraints"
        msg = (f"{noun} {names} can only hold exactly by folding the photo ({folds} cells): "
               f"held within {miss:.2g} px instead")
        raise ConstraintConflict(msg, tuple(ids), float(miss))
    if border != "free" and len(ids) == 1:
        if not any_kept:
            msg = f"constraint {names} asks to move a point that the {border} border holds in place"
        else:
            # its rows only disagree once the border's coordinates are held in place
            msg = f"constraint {names} cannot hold together with the {border} border"
    elif len(ids) == 1:
        msg = f"constraint {names} contradicts itself"
    else:
        msg = f"constraints {names} cannot all hold at once"
    msg += f" (they miss by up to {miss:.3g} px)"
    raise ConstraintConflict(msg, tuple(ids), float(miss))
