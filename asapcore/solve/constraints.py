"""User constraints (paper section 3.5 and beyond) and their compilation into linear rows.

Every constraint is written as rows on the *sample positions* ``p`` (the images of points
sampled on the moving-photo feature): ``T p = d``.  The samples themselves are fixed by the
moving side alone, so a drag on the reference side changes only ``T`` and ``d`` (the paper's
``C = T C0`` factorisation that the solver exploits).
"""
from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field, fields, replace
from typing import ClassVar

import numpy as np

from ..errors import ConstraintError
from ..limits import MAX_SAMPLES, MIN_SEGMENT_PX

__all__ = [
    "LinePair",
    "PointPair",
    "Constraint",
    "LINE_KINDS",
    "BORDER_CONDITIONS",
    "CompiledConstraint",
    "compile_constraint",
    "clip_segment",
]

#: flexible and linear tie a moving segment to a reference segment; on-line puts it on the
#: reference *line* with both ends free to slide along it; vertical, horizontal and angle only
#: ask the moving segment's image to be straight in that direction.
LINE_KINDS = ("flexible", "linear", "vertical", "horizontal", "angle", "on-line")
DIRECTION_KINDS = ("vertical", "horizontal", "angle")
BORDER_CONDITIONS = ("free", "fixed", "sliding")

Point = tuple[float, float]


def _as_point(value, what: str, cid) -> tuple[float, float]:
    try:
        arr = np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ConstraintError(f"constraint {cid}: {what} must be two numbers", (cid,)) from None
    if arr.shape != (2,):
        raise ConstraintError(f"constraint {cid}: {what} must be two numbers, got {value!r}", (cid,))
    if not np.all(np.isfinite(arr)):
        raise ConstraintError(f"constraint {cid}: {what} is not finite ({value!r})", (cid,))
    return float(arr[0]), float(arr[1])


def _as_segment(value, what: str, cid) -> tuple[Point, Point]:
    try:
        a, b = value
    except (TypeError, ValueError):
        raise ConstraintError(f"constraint {cid}: {what} must be two endpoints", (cid,)) from None
    return _as_point(a, f"{what} start", cid), _as_point(b, f"{what} end", cid)


def _cache_hash(pair) -> None:
    values = tuple(getattr(pair, f.name) for f in fields(pair))
    object.__setattr__(pair, "_hash", hash((type(pair).__name__, values)))


@dataclass(frozen=True)
class LinePair:
    """A segment in the moving photo and what its image must do.

    Parameters
    ----------
    moving : ((x0, y0), (x1, y1))
        The segment in the moving (modern) photo, pixels.
    reference : ((u0, v0), (u1, v1)) or None
        Its counterpart in the reference (vintage) frame; unused (may be None) for the
        direction kinds.
    kind : {"flexible", "linear", "vertical", "horizontal", "angle"}
        ``flexible`` (default): samples slide along the reference line, endpoints pinned to
        the reference endpoints.  ``linear``: sample j goes to the j-th linear sample of the
        reference segment.  ``on-line``: every sample, the ends too, lands on the reference
        segment's line, and the ends may slide along it (an edge whose ends are hidden or cut
        by the frame; Hugin's straight-line control points).  ``vertical`` / ``horizontal`` / ``angle``: the samples stay on one
        straight line of that direction wherever it ends up (perspective correction).
    id : hashable
        Stable identity, used in messages and to recognise edits.
    angle : float
        Degrees from the +x axis, counter-clockwise as seen on screen (y down), for
        ``kind="angle"``.
    samples_per_cell : float or None
        Sampling density along the segment; None takes the warper's default (about one
        sample per cell crossed).
    enabled : bool
        Disabled pairs are kept in a session but ignored by the solver.
    """

    moving: tuple[Point, Point]
    reference: tuple[Point, Point] | None = None
    kind: str = "flexible"
    id: object = None
    angle: float | None = None
    samples_per_cell: float | None = None
    enabled: bool = True

    def __post_init__(self) -> None:
        cid = self.id
        if self.kind not in LINE_KINDS:
            raise ConstraintError(
                f"constraint {cid}: unknown kind {self.kind!r} (expected one of {', '.join(LINE_KINDS)})", (cid,)
            )
        object.__setattr__(self, "moving", _as_segment(self.moving, "moving segment", cid))
        if self.kind in DIRECTION_KINDS:
            if self.reference is not None:
                object.__setattr__(self, "reference", _as_segment(self.reference, "reference segment", cid))
        else:
            if self.reference is None:
                raise ConstraintError(f"constraint {cid}: a {self.kind} line needs a reference segment", (cid,))
            object.__setattr__(self, "reference", _as_segment(self.reference, "reference segment", cid))
        if self.kind == "angle":
            if self.angle is None or not math.isfinite(float(self.angle)):
                raise ConstraintError(f"constraint {cid}: an angle line needs a finite angle in degrees", (cid,))
            object.__setattr__(self, "angle", float(self.angle))
        if self.samples_per_cell is not None:
            spc = float(self.samples_per_cell)
            if not (math.isfinite(spc) and spc > 0):
                raise ConstraintError(f"constraint {cid}: samples_per_cell must be positive", (cid,))
            object.__setattr__(self, "samples_per_cell", spc)
        _cache_hash(self)

    #: the hash, set once per instance by _cache_hash (not a field: equality and replace ignore it)
    _hash: ClassVar[int]

    def __hash__(self) -> int:  # computed once: solvers look pairs up on every edit
        return self._hash


@dataclass(frozen=True)
class PointPair:
    """A point of the moving photo pinned to a point of the reference frame."""

    moving: Point
    reference: Point
    id: object = None
    enabled: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "moving", _as_point(self.moving, "moving point", self.id))
        object.__setattr__(self, "reference", _as_point(self.reference, "reference point", self.id))
        _cache_hash(self)

    _hash: ClassVar[int]  # see LinePair

    def __hash__(self) -> int:
        return self._hash


Constraint = LinePair | PointPair


# --- compilation ---------------------------------------------------------------------------


@dataclass(frozen=True)
class CompiledConstraint:
    """Rows ``T p = d`` on the positions ``p`` of samples taken on the moving side.

    Attributes
    ----------
    id : the constraint's id.
    samples : ndarray of shape (s, 2), sample points in the moving photo.
    moving_key : hashable, equal for two constraints with the same samples.
    T : ndarray of shape (m, 2 s), acting on ``(x_0, y_0, x_1, y_1, ...)``.
    d : ndarray of shape (m,).
    """

    id: object
    samples: np.ndarray
    moving_key: tuple
    T: np.ndarray
    d: np.ndarray
    row_names: tuple = field(default=())


def clip_segment(p0, p1, box) -> tuple[float, float] | None:
    """Parameter interval ``[t0, t1]`` of ``p0 + t (p1 - p0)`` inside ``box``, or None.

    ``box`` is ``(x_min, y_min, x_max, y_max)`` (Liang-Barsky).
    """
    x0, y0 = p0
    dx, dy = p1[0] - x0, p1[1] - y0
    t0, t1 = 0.0, 1.0
    for p, q in ((-dx, x0 - box[0]), (dx, box[2] - x0), (-dy, y0 - box[1]), (dy, box[3] - y0)):
        if p == 0:
            if q < 0:
                return None
            continue
        r = q / p
        if p < 0:
            t0 = max(t0, r)
        else:
            t1 = min(t1, r)
        if t0 > t1:
            return None
    return t0, t1


def _unit_normal(a, b) -> np.ndarray:
    d = np.subtract(b, a)
    return np.array([-d[1], d[0]]) / math.hypot(d[0], d[1])


def compile_constraint(c: Constraint, box, cell_size: float, samples_per_cell: float = 1.0) -> CompiledConstraint:
    """Sample ``c`` on the moving side and write its rows.

    Parameters
    ----------
    box : (x_min, y_min, x_max, y_max) of the grid; segments are clipped to it.
    cell_size : grid cell side in pixels, for the sampling density.
    samples_per_cell : default density, overridden by the constraint's own.

    Raises
    ------
    ConstraintError
        Zero-length segments, points or segments entirely outside the grid.
    """
    cid = c.id
    if isinstance(c, PointPair):
        x, y = c.moving
        if not (box[0] - 1e-9 <= x <= box[2] + 1e-9 and box[1] - 1e-9 <= y <= box[3] + 1e-9):
            raise ConstraintError(f"constraint {cid}: moving point ({x:.1f}, {y:.1f}) lies outside the grid", (cid,))
        return CompiledConstraint(
            cid,
            np.array([[x, y]]),
            ("point", x, y),
            np.eye(2),
            np.array(c.reference, dtype=float),
            ("x", "y"),
        )

    (a, b) = c.moving
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    if length < MIN_SEGMENT_PX:
        what = "has zero length" if length < 1e-6 else f"is shorter than {MIN_SEGMENT_PX:g} px"
        raise ConstraintError(f"constraint {cid}: the moving segment {what}", (cid,))
    if c.reference is not None and c.kind not in DIRECTION_KINDS:
        (ua, va), (ub, vb) = c.reference
        ref_length = math.hypot(ub - ua, vb - va)
        if ref_length < MIN_SEGMENT_PX:
            what = "has zero length" if ref_length < 1e-6 else f"is shorter than {MIN_SEGMENT_PX:g} px"
            raise ConstraintError(f"constraint {cid}: the reference segment {what}", (cid,))
    interval = clip_segment(a, b, box)
    if interval is None or (interval[1] - interval[0]) * length < 1e-6:
        raise ConstraintError(f"constraint {cid}: the moving segment lies entirely outside the grid", (cid,))
    t0, t1 = interval
    spc = c.samples_per_cell if c.samples_per_cell is not None else samples_per_cell
    count = max(1, math.ceil((t1 - t0) * length / cell_size * spc - 1e-9))  # l in the paper
    if count > MAX_SAMPLES:
        raise ConstraintError(f"constraint {cid}: {count} samples along the line, more than the {MAX_SAMPLES} one "
                              "solve can hold; lower its samples_per_cell", (cid,))
    t = t0 + (t1 - t0) * np.arange(count + 1) / count
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    samples = pa[None, :] * (1 - t[:, None]) + pb[None, :] * t[:, None]
    s = len(samples)
    moving_key = ("line", a, b, spc, count)
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    names: list[str] = []

    def row(weights: dict[int, float], value: float, name: str) -> None:
        r = np.zeros(2 * s)
        for k, w in weights.items():
            r[k] = w
        rows.append(r)
        rhs.append(value)
        names.append(name)

    if c.kind == "on-line":
        ra, rb = (np.asarray(p, dtype=float) for p in c.reference)
        normal = _unit_normal(ra, rb)
        offset = float(normal @ ra)
        for j in range(s):
            row({2 * j: normal[0], 2 * j + 1: normal[1]}, offset, f"sample {j} on line")
    elif c.kind in ("linear", "flexible"):
        ra, rb = (np.asarray(p, dtype=float) for p in c.reference)
        target = ra[None, :] * (1 - t[:, None]) + rb[None, :] * t[:, None]
        normal = _unit_normal(ra, rb)
        offset = float(normal @ ra)
        for j in range(s):
            pinned = c.kind == "linear" or (j == 0 and t0 == 0.0) or (j == s - 1 and t1 == 1.0)
            if pinned:
                row({2 * j: 1.0}, target[j, 0], f"sample {j} x")
                row({2 * j + 1: 1.0}, target[j, 1], f"sample {j} y")
            else:
                row({2 * j: normal[0], 2 * j + 1: normal[1]}, offset, f"sample {j} on line")
    else:
        if c.kind == "vertical":
            normal = np.array([1.0, 0.0])
        elif c.kind == "horizontal":
            normal = np.array([0.0, 1.0])
        else:
            assert c.angle is not None  # LinePair checks an angle line has one
            th = math.radians(c.angle)
            direction = np.array([math.cos(th), -math.sin(th)])  # y points down on screen
            normal = np.array([-direction[1], direction[0]])
        for j in range(1, s):
            row(
                {2 * j: normal[0], 2 * j + 1: normal[1], 0: -normal[0], 1: -normal[1]},
                0.0,
                f"sample {j} in line with sample 0",
            )
    return CompiledConstraint(cid, samples, moving_key, np.array(rows), np.array(rhs), tuple(names))


def check_ids(constraints: Iterable[Constraint]) -> list[Constraint]:
    """The enabled constraints, refusing duplicate ids; missing ids get their list position."""
    out: list[Constraint] = []
    seen: set = set()
    for k, c in enumerate(constraints):
        if not isinstance(c, (LinePair, PointPair)):
            raise ConstraintError(f"item {k} is not a LinePair or PointPair: {c!r}")
        if not c.enabled:
            continue
        cid = c.id if c.id is not None else f"#{k}"
        if cid in seen:
            raise ConstraintError(f"two constraints share the id {cid!r}", (cid,))
        seen.add(cid)
        if c.id is None:
            c = replace(c, id=cid)
        out.append(c)
    return out
