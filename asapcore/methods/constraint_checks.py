"""What every method does with its constraints before and after solving: split them by type,
refuse zero-length segments, measure how far a map misses each one."""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable

import numpy as np

from ..errors import ConstraintError
from ..solve.constraints import DIRECTION_KINDS, Constraint, LinePair, PointPair, check_ids, compile_constraint

__all__ = ["constraint_residuals", "check_segments", "split_constraints"]


def constraint_residuals(fn: Callable[[np.ndarray], np.ndarray], constraints: Iterable[Constraint],
                         image_size: tuple[int, int], spacing: float | None = None) -> dict[object, float]:
    """Largest miss (px) of each enabled constraint under the map ``fn``.

    The constraint is sampled as the engine samples it (about one sample per ``spacing`` px,
    default 1/60 of the long side) and its rows ``T p = d`` are evaluated at the mapped
    samples; the rows are in px (unit normals), so the miss is a distance.
    """
    w, h = image_size
    box = (-0.5, -0.5, w - 0.5, h - 0.5)
    spacing = spacing or max(w, h) / 60.0
    out = {}
    for c in check_ids(constraints):
        try:
            cc = compile_constraint(c, box, spacing)
        except ConstraintError:
            continue
        p = fn(cc.samples)
        if not np.all(np.isfinite(p)):
            out[c.id] = math.inf
            continue
        miss = cc.T @ p.ravel() - cc.d
        out[c.id] = float(np.abs(miss).max()) if len(miss) else 0.0
    return out


def check_segments(items: Iterable[Constraint]) -> None:
    """Refuse zero-length segments (moving, and reference for the two-sided kinds) with the
    engine's message, for every method alike."""
    for c in items:
        if not isinstance(c, LinePair) or not c.enabled:
            continue
        sides = [("moving", c.moving)]
        if c.kind not in DIRECTION_KINDS and c.reference is not None:  # a direction kind has no reference segment
            sides.append(("reference", c.reference))
        for side, (a, b) in sides:
            if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-6:
                raise ConstraintError(f"constraint {c.id}: the {side} segment has zero length", (c.id,))


def split_constraints(items: Iterable[Constraint]) -> tuple[list[LinePair], list[PointPair]]:
    """The enabled line pairs and point pairs of ``items`` (ids filled in), in two lists."""
    checked = check_ids(items)
    return [c for c in checked if isinstance(c, LinePair)], [c for c in checked if isinstance(c, PointPair)]

