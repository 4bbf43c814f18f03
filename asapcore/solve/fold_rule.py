"""The fold rule (issue 8): a hard constraint set is held exactly unless exactness folds the photo.

A photographer never wants a folded warp: a fold lays the photo over itself, and no line held
to a thousandth of a pixel is worth that.  The misses the rule accepts are named, with their
size, and are not always small: 0.1-1.7 px on hand-placed (noisy) facades, up to 26.5 px on the
harness's generated scenes whose exact warps fold (docs/architecture.md).  Lines placed by hand carry about ``HAND_PX`` of noise; where an endpoint of one line
lies on another (a ledge meeting a wall, a T-junction) the rows are nearly dependent, and
holding them exactly turns a disagreement well below a pixel into a stretch that folds hundreds
of cells.  Generated *consistent* facades fold the same way (a homography is not bilinear: a
junction asks a bilinear cell for the same half pixel that hand noise asks), and no rule on the
rows and targets alone tells the two apart.  So the rule looks at the result instead, and runs
only on an exact solve (after the reach rule) whose warp folds:

1. The same rows are solved softly at ``HAND_PX``.  If that warp folds too, the folds are the
   energy's (a high beta, an extreme perspective), not the rows': the exact warp stands.
2. Otherwise the rows are *consistent only through a fold* and are degraded like a
   contradiction.  The pairs are ranked by how far the soft warp misses them (the ones it gave
   way on most first), and the fewest leading pairs are solved softly at ``HAND_PX`` (every
   other pair held exactly) for which the warp folds nothing, found by bisection on their
   count; the all-soft warp is the fallback, so the result never folds.  The soft pairs whose
   miss a person could see (``VISIBLE_PX``) are the warp's ``conflicts``.

Strict callers get :class:`~asapcore.errors.ConstraintConflict` instead (the Warper raises it).
"""
from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass

from ..errors import UnstableSolve
from ..transforms.grid_warp import Warp

__all__ = ["HAND_PX", "FoldOutcome", "softening_order", "degrade", "held_against_folding"]

#: the precision (px) of a line placed by hand at 100% zoom: a person puts an endpoint on the
#: pixel they mean, so about one photo pixel.  The soft solves of the rule use it.
HAND_PX = 1.0

#: ``soft_ids -> warp``: the rows solved with the pairs ``soft_ids`` soft at ``HAND_PX`` and
#: every other pair held exactly (all ids: the soft warp)
MixedSolve = Callable[[frozenset], Warp]


@dataclass(frozen=True)
class FoldOutcome:
    """What :func:`degrade` decided.

    ``warp``: the degraded warp, or None when the exact warp stands (the soft one folds too).
    ``folded_before``: the exact warp's folded cells; ``folded_soft``: the soft warp's;
    ``softened``: the ids solved softly in ``warp``; ``solves``: solves the rule made.
    """

    warp: Warp | None
    folded_before: int
    folded_soft: int
    softened: tuple
    solves: int

    def info(self) -> dict:
        """The summary kept in ``warp.info["fold_rule"]``."""
        return {
            "acted": self.warp is not None,
            "folded_before": self.folded_before,
            "folded_after": self.folded_before if self.warp is None else len(self.warp.folded_cells),
            "folded_soft": self.folded_soft,
            "softened": list(self.softened),
            "solves": self.solves,
            "hand_px": HAND_PX,
        }


def softening_order(soft: Warp) -> list[Hashable]:
    """The pairs' ids, the one the soft warp misses most first (its rows' largest miss, px).

    Ties keep the constraints' own order, so the order is reproducible.
    """
    ids = list(soft.residuals)
    return sorted(ids, key=lambda i: -float(soft.residuals[i]))


#: a mixed warp is accepted only if holding its pairs exactly costs at most this many times the
#: soft warp's energy (None: any fold-free mixed warp is accepted)
ENERGY_FACTOR: float | None = 2.0


def _folds(warp: Warp | None) -> bool:
    return warp is None or len(warp.folded_cells) > 0


def _acceptable(trial: Warp | None, soft: Warp) -> bool:
    if _folds(trial):
        return False
    assert trial is not None
    return ENERGY_FACTOR is None or not trial.energy > ENERGY_FACTOR * soft.energy


def degrade(exact: Warp, solve: MixedSolve) -> FoldOutcome:
    """Apply the rule to the folding exact warp ``exact`` (see the module's docstring).

    ``solve(soft_ids)`` solves the same rows with the pairs ``soft_ids`` soft at ``HAND_PX``
    and the others exact.  A mixed solve that the Warper finds meaningless counts as folding.
    """
    folded = len(exact.folded_cells)
    all_ids = frozenset(exact.residuals)
    try:
        soft = solve(all_ids)
    except UnstableSolve:
        return FoldOutcome(None, folded, -1, (), 1)  # no soft warp to compare with: exact stands
    solves = 1
    if _folds(soft):
        return FoldOutcome(None, folded, len(soft.folded_cells), (), solves)
    order = softening_order(soft)
    # bisection on how many of the leading pairs are soft: lo folds (0: the exact warp),
    # hi does not (all: the soft warp)
    lo, hi, best = 0, len(order), soft
    while hi - lo > 1:
        mid = (lo + hi) // 2
        try:
            trial: Warp | None = solve(frozenset(order[:mid]))
        except UnstableSolve:
            trial = None
        solves += 1
        if not _acceptable(trial, soft):
            lo = mid
        else:
            assert trial is not None
            hi, best = mid, trial
    return FoldOutcome(best, folded, 0, tuple(order[:hi]), solves)


def held_against_folding(transform: object) -> bool:
    """Whether the conflicts of ``transform`` (a Warp, or a method's transform carrying its
    ``info``) are the fold rule's: pairs held only within their miss so that the photo does not
    fold, rather than pairs that contradict each other."""
    rule = (getattr(transform, "info", None) or {}).get("fold_rule") or {}
    return bool(rule.get("acted"))
