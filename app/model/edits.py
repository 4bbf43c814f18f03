"""Pure edits of a session value: each function takes a Session and returns a new one (no Qt).

This is the one edit API of the app (issue 9): the core's ``Session`` is a plain frozen value
changed with ``dataclasses.replace``, and has no shorthands of its own that could drift from these.

A *side* is ``"moving"`` (the modern photo) or ``"reference"`` (the vintage photo).  A *part* of
a pair on one side is an endpoint index (0 or 1) of a line pair, 0 for a point pair, or None
for the whole segment.
"""
from __future__ import annotations

import math
import os
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from asapcore import LinePair, PointPair
from asapcore.solve.constraints import DIRECTION_KINDS

if TYPE_CHECKING:
    from asapcore.io.session import Session

__all__ = [
    "SIDES",
    "DIRECTION_KINDS",
    "EDITABLE_KINDS",
    "Pair",
    "Point",
    "PointMap",
    "all_pairs",
    "find_pair",
    "next_id",
    "add_pair",
    "remove_pair",
    "replace_pair",
    "put_pair",
    "relink",
    "set_view",
    "pair_points",
    "with_points",
    "move_parts",
    "translate_pair",
    "set_kind",
    "set_enabled",
    "set_method",
    "coincident_parts",
    "segment_angle",
]

SIDES = ("moving", "reference")
#: kinds offered in the user interface, in menu order
EDITABLE_KINDS = ("flexible", "linear", "vertical", "horizontal", "angle", "on-line")

Pair = LinePair | PointPair
Point = tuple[float, float]


class PointMap(Protocol):
    """A map of moving-photo points (n, 2) into the reference frame: a grid warp or any method's transform."""

    def __call__(self, points: np.ndarray, /) -> np.ndarray: ...


def all_pairs(session: Session) -> tuple[Pair, ...]:
    return (*session.line_pairs, *session.point_pairs)


def find_pair(session: Session, pair_id: object) -> Pair | None:
    for p in all_pairs(session):
        if p.id == pair_id:
            return p
    return None


def next_id(session: Session) -> int:
    """The smallest integer id larger than every integer id in use (ids are shared by both lists)."""
    ints = [p.id for p in all_pairs(session) if isinstance(p.id, int) and not isinstance(p.id, bool)]
    return max(ints, default=0) + 1


def _existing(session: Session, pair_id: object) -> Pair:
    pair = find_pair(session, pair_id)
    if pair is None:
        raise KeyError(f"no pair with id {pair_id!r}")
    return pair


def add_pair(session: Session, pair: Pair) -> Session:
    if find_pair(session, pair.id) is not None:
        raise ValueError(f"a pair with id {pair.id!r} exists already")
    if isinstance(pair, LinePair):
        return replace(session, line_pairs=(*session.line_pairs, pair))
    return replace(session, point_pairs=(*session.point_pairs, pair))


def remove_pair(session: Session, pair_id: object) -> Session:
    return replace(
        session,
        line_pairs=tuple(p for p in session.line_pairs if p.id != pair_id),
        point_pairs=tuple(p for p in session.point_pairs if p.id != pair_id),
    )


def replace_pair(session: Session, pair: Pair) -> Session:
    """The session with the pair of the same id replaced by ``pair`` (order kept)."""
    if isinstance(pair, LinePair):
        return replace(session, line_pairs=tuple(pair if p.id == pair.id else p for p in session.line_pairs))
    return replace(session, point_pairs=tuple(pair if p.id == pair.id else p for p in session.point_pairs))


def put_pair(session: Session, pair: Pair) -> Session:
    """The session with ``pair`` replacing the pair of its id (in place), or added after the others."""
    return replace_pair(session, pair) if find_pair(session, pair.id) is not None else add_pair(session, pair)


def relink(session: Session, side: str, path: os.PathLike | str) -> Session:
    """The session with photo ``side`` ("reference" or "moving") at ``path`` (made absolute); in
    a perspective session both roles are the one photo."""
    absolute = Path(os.path.abspath(path))
    if side == "reference":
        return replace(session, reference_path=absolute)
    return replace(session, moving_path=absolute)


def set_view(session: Session, view: Mapping[str, Any]) -> Session:
    """The session with another ``view`` (what the views showed when it was saved)."""
    return replace(session, view=view)


def pair_points(pair: Pair, side: str) -> list[Point] | None:
    """The pair's points drawn on ``side``: two endpoints, one point, or None (nothing there).

    A vertical or horizontal line has nothing to edit on the reference side (a reference segment
    it may keep from an earlier kind is unused); an angle line shows its reference segment, whose
    direction is the angle.
    """
    if isinstance(pair, PointPair):
        return [pair.moving if side == "moving" else pair.reference]
    if side == "reference" and pair.kind in ("vertical", "horizontal"):
        return None
    seg = pair.moving if side == "moving" else pair.reference
    return None if seg is None else [seg[0], seg[1]]


def with_points(pair: Pair, side: str, points: Sequence[Point]) -> Pair:
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    pts = [(float(x), float(y)) for x, y in points]
    if isinstance(pair, PointPair):
        return replace(pair, moving=pts[0]) if side == "moving" else replace(pair, reference=pts[0])
    if side == "moving":
        return replace(pair, moving=(pts[0], pts[1]))
    line = replace(pair, reference=(pts[0], pts[1]))
    if line.kind == "angle":
        return replace(line, angle=segment_angle((pts[0], pts[1])))
    return line


def move_parts(session: Session, moves: Iterable[tuple[object, str, int, Point]]) -> Session:
    """Move endpoints: ``moves`` holds ``(pair_id, side, part, (x, y))``; one new session."""
    for pair_id, side, part, xy in moves:
        pair = _existing(session, pair_id)
        pts = pair_points(pair, side)
        if pts is None:
            continue
        pts = list(pts)
        pts[part] = xy
        session = replace_pair(session, with_points(pair, side, pts))
    return session


def translate_pair(session: Session, pair_id: object, side: str, delta: Point,
                   origin: Sequence[Point] | None = None) -> Session:
    """Move all of a pair's points on ``side`` by ``delta``; ``origin`` gives the points to start from."""
    pair = _existing(session, pair_id)
    pts = origin if origin is not None else pair_points(pair, side)
    if pts is None:
        return session
    moved = [(x + delta[0], y + delta[1]) for x, y in pts]
    return replace_pair(session, with_points(pair, side, moved))


def segment_angle(segment: Sequence[Point]) -> float:
    """Degrees from +x, counter-clockwise as seen on screen (y down), folded into (-90, 90]."""
    (x0, y0), (x1, y1) = segment
    a = math.degrees(math.atan2(-(y1 - y0), x1 - x0))
    while a <= -90:
        a += 180
    while a > 90:
        a -= 180
    return a


def set_kind(session: Session, pair_id: object, kind: str, warp: PointMap | None = None) -> Session:
    """Change a line pair's kind; a reference segment is proposed (through ``warp``) where needed."""
    pair = find_pair(session, pair_id)
    if not isinstance(pair, LinePair) or pair.kind == kind:
        return session
    reference = pair.reference
    if reference is None:
        if warp is not None:
            mapped = np.asarray(warp(np.asarray(pair.moving, dtype=float)))
            reference = ((float(mapped[0, 0]), float(mapped[0, 1])), (float(mapped[1, 0]), float(mapped[1, 1])))
        else:
            reference = pair.moving
    angle = pair.angle
    if kind == "angle":
        angle = segment_angle(reference)
    new = replace(pair, kind=kind, reference=reference, angle=angle)
    return replace_pair(session, new)


def set_enabled(session: Session, pair_id: object, enabled: bool) -> Session:
    pair = find_pair(session, pair_id)
    if pair is None or pair.enabled == bool(enabled):
        return session
    return replace_pair(session, replace(pair, enabled=bool(enabled)))


def set_method(session: Session, **changes: Any) -> Session:
    """The session with ``Method`` fields changed by name.  The values are ``Any`` because the
    field is chosen at run time (a panel's spin box); ``Method`` checks each value it is given."""
    return replace(session, method=replace(session.method, **changes))


def coincident_parts(session: Session, side: str, xy: Point, exclude: Collection[tuple[object, int]] = (),
                     tol: float = 1e-6) -> list[tuple[object, int]]:
    """``(pair_id, part)`` of every endpoint on ``side`` at ``xy`` (snapped common vertices)."""
    out: list[tuple[object, int]] = []
    for pair in all_pairs(session):
        pts = pair_points(pair, side)
        if pts is None:
            continue
        for k, p in enumerate(pts):
            if (pair.id, k) in exclude:
                continue
            if math.hypot(p[0] - xy[0], p[1] - xy[1]) <= tol:
                out.append((pair.id, k))
    return out

