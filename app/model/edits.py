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
from collections.abc import Iterable
from dataclasses import replace

import numpy as np

from asapcore import LinePair, PointPair
from asapcore.solve.constraints import DIRECTION_KINDS

__all__ = [
    "SIDES",
    "DIRECTION_KINDS",
    "EDITABLE_KINDS",
    "Pair",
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


def all_pairs(session) -> tuple:
    return (*session.line_pairs, *session.point_pairs)


def find_pair(session, pair_id) -> Pair | None:
    for p in all_pairs(session):
        if p.id == pair_id:
            return p
    return None


def next_id(session) -> int:
    """The smallest integer id larger than every integer id in use (ids are shared by both lists)."""
    ints = [p.id for p in all_pairs(session) if isinstance(p.id, int) and not isinstance(p.id, bool)]
    return max(ints, default=0) + 1


def add_pair(session, pair: Pair):
    if find_pair(session, pair.id) is not None:
        raise ValueError(f"a pair with id {pair.id!r} exists already")
    if isinstance(pair, LinePair):
        return replace(session, line_pairs=(*session.line_pairs, pair))
    return replace(session, point_pairs=(*session.point_pairs, pair))


def remove_pair(session, pair_id):
    return replace(
        session,
        line_pairs=tuple(p for p in session.line_pairs if p.id != pair_id),
        point_pairs=tuple(p for p in session.point_pairs if p.id != pair_id),
    )


def replace_pair(session, pair: Pair):
    """The session with the pair of the same id replaced by ``pair`` (order kept)."""
    if isinstance(pair, LinePair):
        return replace(session, line_pairs=tuple(pair if p.id == pair.id else p for p in session.line_pairs))
    return replace(session, point_pairs=tuple(pair if p.id == pair.id else p for p in session.point_pairs))


def put_pair(session, pair: Pair):
    """The session with ``pair`` replacing the pair of its id (in place), or added after the others."""
    return replace_pair(session, pair) if find_pair(session, pair.id) is not None else add_pair(session, pair)


def relink(session, side: str, path):
    """The session with photo ``side`` ("reference" or "moving") at ``path`` (made absolute); in
    a perspective session both roles are the one photo."""
    field = "reference_path" if side == "reference" else "moving_path"
    return replace(session, **{field: os.path.abspath(path)})


def set_view(session, view):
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


def with_points(pair: Pair, side: str, points: list[Point]) -> Pair:
    pts = [(float(x), float(y)) for x, y in points]
    if isinstance(pair, PointPair):
        return replace(pair, **{side: pts[0]})
    pair = replace(pair, **{side: (pts[0], pts[1])})
    if pair.kind == "angle" and side == "reference":
        return replace(pair, angle=segment_angle(pair.reference))
    return pair


def move_parts(session, moves: Iterable[tuple[object, str, int, Point]]):
    """Move endpoints: ``moves`` holds ``(pair_id, side, part, (x, y))``; one new session."""
    for pair_id, side, part, xy in moves:
        pair = find_pair(session, pair_id)
        pts = pair_points(pair, side)
        if pts is None:
            continue
        pts = list(pts)
        pts[part] = xy
        session = replace_pair(session, with_points(pair, side, pts))
    return session


def translate_pair(session, pair_id, side: str, delta: Point, origin=None):
    """Move all of a pair's points on ``side`` by ``delta``; ``origin`` gives the points to start from."""
    pair = find_pair(session, pair_id)
    pts = origin if origin is not None else pair_points(pair, side)
    if pts is None:
        return session
    moved = [(x + delta[0], y + delta[1]) for x, y in pts]
    return replace_pair(session, with_points(pair, side, moved))


def segment_angle(segment) -> float:
    """Degrees from +x, counter-clockwise as seen on screen (y down), folded into (-90, 90]."""
    (x0, y0), (x1, y1) = segment
    a = math.degrees(math.atan2(-(y1 - y0), x1 - x0))
    while a <= -90:
        a += 180
    while a > 90:
        a -= 180
    return a


def set_kind(session, pair_id, kind: str, warp=None):
    """Change a line pair's kind; a reference segment is proposed (through ``warp``) where needed."""
    pair = find_pair(session, pair_id)
    if not isinstance(pair, LinePair) or pair.kind == kind:
        return session
    reference = pair.reference
    if reference is None:
        if warp is not None:
            mapped = np.asarray(warp(np.asarray(pair.moving, dtype=float)))
            reference = (tuple(map(float, mapped[0])), tuple(map(float, mapped[1])))
        else:
            reference = pair.moving
    angle = pair.angle
    if kind == "angle":
        angle = segment_angle(reference)
    new = replace(pair, kind=kind, reference=reference, angle=angle)
    return replace_pair(session, new)


def set_enabled(session, pair_id, enabled: bool):
    pair = find_pair(session, pair_id)
    if pair is None or pair.enabled == bool(enabled):
        return session
    return replace_pair(session, replace(pair, enabled=bool(enabled)))


def set_method(session, **changes):
    return replace(session, method=replace(session.method, **changes))


def coincident_parts(session, side: str, xy: Point, exclude=(), tol: float = 1e-6) -> list[tuple]:
    """``(pair_id, part)`` of every endpoint on ``side`` at ``xy`` (snapped common vertices)."""
    out = []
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

