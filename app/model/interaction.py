"""Mouse and key handling of one photo's canvas as plain code (no Qt), fed small event values.

The view turns Qt events into :class:`Pointer` values in image coordinates and calls
:meth:`CanvasController.press` / ``move`` / ``release``.  During a drag the controller sets the
model's session with phase ``"changing"`` (live re-solves follow); on release it hands one
``commit(before, after, text, merge_key)`` to the undo stack.  Tests can drive it with
Pointer values directly; the GUI tests drive the same code through real QMouseEvents.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Collection, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal, Protocol, TypedDict

import numpy as np

from asapcore import LinePair, PointPair
from asapcore.limits import MIN_SEGMENT_PX

from . import edits
from .edits import Point
from .model import Selection, SessionModel, ViewOptions

if TYPE_CHECKING:
    from asapcore.io.session import Session

__all__ = ["Pointer", "Hit", "CanvasController", "snap_point", "nearest_on_segments", "TwoWayMap",
           "EndpointDrag", "SegmentDrag", "DrawDrag", "Drag"]


@dataclass(frozen=True)
class Pointer:
    """A mouse event in image pixel coordinates.

    ``tolerance`` is how far (image pixels) counts as "on" something: a few screen pixels at the
    view's current zoom.
    """

    x: float
    y: float
    button: str | None = "left"
    shift: bool = False
    ctrl: bool = False
    alt: bool = False
    tolerance: float = 6.0

    @property
    def xy(self) -> tuple[float, float]:
        return (self.x, self.y)


@dataclass(frozen=True)
class Hit:
    pair_id: object
    part: int | None  # endpoint index, or None for the segment's body
    distance: float


class TwoWayMap(edits.PointMap, Protocol):
    """The current warp as the canvas uses it: moving -> reference points, and back."""

    def inverse(self, points: np.ndarray, /) -> np.ndarray: ...


# The drag in progress, one kind of dict per gesture (the Qt view reads ``kind`` and ``pair_id``).
class EndpointDrag(TypedDict):
    kind: Literal["endpoint"]
    before: Session
    pair_id: object
    part: int
    carry: list[tuple[object, int]]  # coincident endpoints that move with it
    offset: Point  # pointer minus endpoint at the press
    moved: bool


class SegmentDrag(TypedDict):
    kind: Literal["segment"]
    before: Session
    pair_id: object
    origin: list[Point]  # the pair's points on this side at the press
    start: Point
    moved: bool


class DrawDrag(TypedDict):
    kind: Literal["draw"]
    before: Session
    start: Point
    warp: TwoWayMap | None  # the warp at the press proposes the other side
    pair_id: object  # None until the new pair exists
    tool: str
    moved: bool


Drag = EndpointDrag | SegmentDrag | DrawDrag
Move = tuple[object, str, int, Point]


def _collapses(session: Session, moves: Iterable[Move]) -> bool:
    """True when ``moves`` leave a line shorter than the engine accepts (the file would refuse it)."""
    for pid, side, _part, _xy in moves:
        pair = edits.find_pair(session, pid)
        pts = None if pair is None else edits.pair_points(pair, side)
        if pts is not None and len(pts) == 2 and _dist(pts[0], pts[1]) < MIN_SEGMENT_PX:
            return True
    return False


def _dist(a: Sequence[float], b: Sequence[float]) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


def _point_segment(p: Sequence[float], a: Sequence[float], b: Sequence[float]) -> tuple[float, Point]:
    ax, ay = a
    dx, dy = b[0] - ax, b[1] - ay
    den = dx * dx + dy * dy
    t = 0.0 if den == 0 else max(0.0, min(1.0, ((p[0] - ax) * dx + (p[1] - ay) * dy) / den))
    q = (ax + t * dx, ay + t * dy)
    return _dist(p, q), q


def nearest_on_segments(p: Sequence[float], segments: np.ndarray | None, tol: float) -> Point | None:
    """Snap target on detected segments (n, 4): an endpoint within ``tol``, else the foot point.

    Returns ``(x, y)`` or None.
    """
    if segments is None or len(segments) == 0:
        return None
    s = np.asarray(segments, dtype=float).reshape(-1, 4)
    a, b = s[:, :2], s[:, 2:]
    q = np.asarray(p, dtype=float)
    ends = np.concatenate([a, b])
    de = np.hypot(*(ends - q).T)
    k = int(np.argmin(de))
    if de[k] <= tol:
        return float(ends[k, 0]), float(ends[k, 1])
    d = b - a
    den = np.maximum((d * d).sum(axis=1), 1e-12)
    t = np.clip(((q - a) * d).sum(axis=1) / den, 0.0, 1.0)
    foot = a + t[:, None] * d
    df = np.hypot(*(foot - q).T)
    k = int(np.argmin(df))
    if df[k] <= tol:
        return float(foot[k, 0]), float(foot[k, 1])
    return None


def snap_point(session: Session | None, side: str, xy: Sequence[float], tol: float,
               exclude: Collection[tuple[object, int]] = (), endpoints: bool = True,
               detected: np.ndarray | None = None) -> tuple[Point, str | None]:
    """Where ``xy`` snaps to: ``(point, what)`` with what in {"endpoint", "line", None}.

    ``exclude`` holds ``(pair_id, part)`` endpoints that must not attract (the dragged ones).
    With ``detected`` (segments (n, 4)) the detected line segments attract first.
    """
    if detected is not None:
        hit = nearest_on_segments(xy, detected, tol)
        if hit is not None:
            return hit, "line"
    if endpoints and session is not None:
        best, best_d = None, tol
        for pair in edits.all_pairs(session):
            pts = edits.pair_points(pair, side)
            if pts is None:
                continue
            for k, p in enumerate(pts):
                if (pair.id, k) in exclude:
                    continue
                d = _dist(p, xy)
                if d <= best_d:
                    best, best_d = p, d
        if best is not None:
            return (float(best[0]), float(best[1])), "endpoint"
    return (float(xy[0]), float(xy[1])), None


class CanvasController:
    """Editing logic of one side's canvas.

    Parameters
    ----------
    model, options : the session model and the view options.
    side : "moving" or "reference".
    commit : ``commit(before, after, text, merge_key)`` pushes one undo command.
    detected_lines : ``detected_lines(side)`` -> ndarray (n, 4) or None, for Ctrl-snapping.
    """

    def __init__(self, model: SessionModel, options: ViewOptions, side: str, commit: Callable,
                 detected_lines: Callable | None = None):
        if side not in edits.SIDES:
            raise ValueError(f"side must be one of {edits.SIDES}")
        self.model = model
        self.options = options
        self.side = side
        self.other = "reference" if side == "moving" else "moving"
        self._commit = commit
        self._detected = detected_lines or (lambda side: None)
        self.drag: Drag | None = None
        #: called with a one-line message when an event is refused (the view shows it)
        self.refused: Callable[[str], None] = lambda message: None
        #: last snap target during a drag, for drawing a marker: ((x, y), what) or None
        self.snap_marker: tuple[Point, str] | None = None

    # --- geometry helpers ------------------------------------------------------------------
    def hit_test(self, xy: Sequence[float], tol: float) -> Hit | None:
        session = self.model.session
        if session is None:
            return None
        sel = self.model.selection
        best: Hit | None = None
        body: Hit | None = None
        for pair in edits.all_pairs(session):
            pts = edits.pair_points(pair, self.side)
            if pts is None:
                continue
            bonus = 0.5 if sel is not None and sel.pair_id == pair.id else 0.0  # the selection wins ties
            for k, p in enumerate(pts):
                d = _dist(p, xy) - bonus
                if d <= tol and (best is None or d < best.distance):
                    best = Hit(pair.id, k, d)
            if len(pts) == 2:
                d, _ = _point_segment(xy, pts[0], pts[1])
                d -= bonus
                if d <= tol and (body is None or d < body.distance):
                    body = Hit(pair.id, None, d)
        return best or body

    def _clamp(self, side: str, xy: Sequence[float]) -> Point:
        """Points stay on their photo: the grid covers only the moving photo, and a reference point
        off the vintage photo has nothing to match there."""
        photo = self.model.photos.get(side)
        if photo is None:
            return (float(xy[0]), float(xy[1]))
        x = min(max(xy[0], -0.5), photo.width - 0.5)
        y = min(max(xy[1], -0.5), photo.height - 0.5)
        return (float(x), float(y))

    def on_photo(self, xy: Sequence[float], slack: float = 0.0) -> bool:
        """True when ``xy`` lies on this side's photo (within ``slack`` image pixels)."""
        photo = self.model.photos.get(self.side)
        if photo is None:
            return False
        return (-0.5 - slack <= xy[0] <= photo.width - 0.5 + slack
                and -0.5 - slack <= xy[1] <= photo.height - 0.5 + slack)

    def propose(self, points, warp: TwoWayMap | None = None, clamp: bool = True) -> list[tuple[float, float]]:
        """Counterparts on the other side of ``points`` on this side, through the current warp
        (kept on the other photo unless ``clamp`` is False: a view centre may lie off it)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        warp = warp if warp is not None else self.model.warp
        out = None
        if warp is not None:
            out = warp(pts) if self.side == "moving" else warp.inverse(pts)
        src, dst = self.model.photos.get(self.side), self.model.photos.get(self.other)
        if src is not None and dst is not None:
            scale = np.array([dst.width / src.width, dst.height / src.height])
        else:
            scale = np.ones(2)
        fallback = (pts + 0.5) * scale - 0.5
        if out is None:
            out = fallback
        else:
            out = np.where(np.isfinite(out), out, fallback)
        if not clamp:
            return [(float(x), float(y)) for x, y in out]
        return [self._clamp(self.other, p) for p in out]

    def _snap(self, ev: Pointer, exclude: Collection[tuple[object, int]] = (), session: Session | None = None) -> Point:
        """Snap target of ``ev``; ``session`` (default: the current one) holds the attracting endpoints."""
        detected = self._detected(self.side) if ev.ctrl else None
        xy, what = snap_point(session if session is not None else self.model.session, self.side, ev.xy, ev.tolerance * 1.5, exclude,
                              endpoints=self.options.snap and not ev.alt, detected=detected)
        self.snap_marker = (xy, what) if what else None
        return self._clamp(self.side, xy)

    # --- events ----------------------------------------------------------------------------
    def press(self, ev: Pointer) -> bool:
        """Start a drag; returns True when the event was used."""
        session = self.model.session
        if session is None or ev.button != "left" or not self.model.ready:
            return False
        hit = self.hit_test(ev.xy, ev.tolerance)
        if hit is not None:
            pair = edits.find_pair(session, hit.pair_id)
            pts = None if pair is None else edits.pair_points(pair, self.side)
            if pts is None:  # hit_test found the pair's points in this very session
                return False
            if hit.part is not None:
                self.model.select(Selection(hit.pair_id, self.side, hit.part))
                carry = [] if ev.alt else [
                    c for c in edits.coincident_parts(session, self.side, pts[hit.part]) if c != (hit.pair_id, hit.part)
                ]
                self.drag = EndpointDrag(kind="endpoint", before=session, pair_id=hit.pair_id, part=hit.part, carry=carry,
                                         offset=(ev.x - pts[hit.part][0], ev.y - pts[hit.part][1]), moved=False)
            else:
                self.model.select(Selection(hit.pair_id, self.side, None))
                self.drag = SegmentDrag(kind="segment", before=session, pair_id=hit.pair_id, origin=pts, start=ev.xy,
                                        moved=False)
            return True
        if not self.on_photo(ev.xy, ev.tolerance):
            # a constraint off the photo would bend the warp for nothing the user can see
            self.refused("Click on the photo: pairs cannot start outside it.")
            return True
        start = self._snap(ev)
        draw = self.drag = DrawDrag(kind="draw", before=session, start=start, warp=self.model.warp, pair_id=None,
                                    tool=self.options.tool, moved=False)
        if self.options.tool == "point":
            self._place_new(draw, start)
        return True

    def move(self, ev: Pointer) -> bool:
        d = self.drag
        if d is None:
            return False
        before = d["before"]
        if d["kind"] == "endpoint":
            pid, part = d["pair_id"], d["part"]
            exclude = {(pid, part), *d["carry"]}
            pair = edits.find_pair(before, pid)
            if isinstance(pair, LinePair):
                exclude.add((pid, 1 - part))
            xy = self._snap(Pointer(ev.x - d["offset"][0], ev.y - d["offset"][1], ev.button, ev.shift, ev.ctrl,
                                    ev.alt, ev.tolerance), exclude)
            moves = [(pid, self.side, part, xy)] + [(cid, self.side, cpart, xy) for cid, cpart in d["carry"]]
            session = edits.move_parts(before, moves)
            if _collapses(session, moves):
                return True  # onto the other end: keep the last position that is still a line
        elif d["kind"] == "segment":
            delta = (ev.x - d["start"][0], ev.y - d["start"][1])
            photo = self.model.photos.get(self.side)
            if photo is not None:
                xs = [p[0] for p in d["origin"]]
                ys = [p[1] for p in d["origin"]]
                dx = min(max(delta[0], -0.5 - min(xs)), photo.width - 0.5 - max(xs))
                dy = min(max(delta[1], -0.5 - min(ys)), photo.height - 0.5 - max(ys))
                delta = (dx, dy)
            session = edits.translate_pair(before, d["pair_id"], self.side, delta, d["origin"])
        else:
            if d["tool"] == "point":
                self._place_new(d, self._snap(ev, session=before))
                return True
            end = self._snap(ev, session=before)  # not the pair being drawn: it would attract itself
            if d["pair_id"] is None and _dist(end, d["start"]) < max(ev.tolerance, 2.0):
                return True
            self._place_new(d, end)
            return True
        d["moved"] = True
        self.model.set_session(session, "changing")
        return True

    def _place_new(self, d: DrawDrag, end: Point) -> None:
        """The pair being drawn, from the press to ``end``, placed in the model (phase "changing")."""
        before = d["before"]
        pid = d["pair_id"] if d["pair_id"] is not None else edits.next_id(before)
        pair: edits.Pair
        if d["tool"] == "point":
            here = [end]
            there = self.propose(here, d["warp"])
            moving, reference = (here[0], there[0]) if self.side == "moving" else (there[0], here[0])
            pair = PointPair(moving=moving, reference=reference, id=pid)
            part = 0
        else:
            here = [d["start"], end]
            there = self.propose(here, d["warp"])
            kind = self.options.new_kind
            drawn, proposed = (here[0], here[1]), (there[0], there[1])
            seg_moving, seg_reference = (drawn, proposed) if self.side == "moving" else (proposed, drawn)
            if kind in edits.DIRECTION_KINDS and self.side == "reference":
                kind = "flexible"  # a direction needs the moving segment: drawn here, it is a proposal
            pair = LinePair(moving=seg_moving, reference=seg_reference, kind=kind, id=pid,
                            angle=edits.segment_angle(seg_reference) if kind == "angle" else None)
            part = 1
        d["pair_id"] = pid
        d["moved"] = True
        self.model.set_session(edits.add_pair(before, pair), "changing")
        self.model.select(Selection(pid, self.side, part))

    def release(self, ev: Pointer | None = None) -> bool:
        d = self.drag
        if d is None:
            return False
        self.drag = None
        self.snap_marker = None
        before, after = d["before"], self.model.session
        if not d["moved"] or after is before:
            if d["kind"] == "draw":
                self.model.select(None)
            if self.model.phase == "changing":
                self.model.set_session(before, "changed")
            return True
        pid = d["pair_id"]
        if d["kind"] == "draw":
            what = "point pair" if d["tool"] == "point" else "line pair"
            self._commit(before, after, f"Add {what} {pid}", None)
        elif d["kind"] == "endpoint":
            self._commit(before, after, f"Move endpoint of pair {pid}", ("move", pid, self.side, d["part"]))
        else:
            self._commit(before, after, f"Move pair {pid}", ("move", pid, self.side, None))
        return True

    def cancel(self) -> bool:
        """Abandon the drag in progress (Escape): the session returns to where it started."""
        d = self.drag
        if d is None:
            return False
        self.drag = None
        self.snap_marker = None
        self.model.set_session(d["before"], "changed")
        return True

    # --- keyboard --------------------------------------------------------------------------
    def nudge(self, dx: float, dy: float) -> bool:
        """Move the selected endpoint (or the whole selected segment) on this side by (dx, dy)."""
        sel = self.model.selection
        session = self.model.session
        if sel is None or session is None or sel.side != self.side or self.drag is not None:
            return False
        pair = edits.find_pair(session, sel.pair_id)
        pts = edits.pair_points(pair, self.side) if pair is not None else None
        if pts is None:
            return False
        if sel.part is not None:
            xy = self._clamp(self.side, (pts[sel.part][0] + dx, pts[sel.part][1] + dy))
            carry = [c for c in edits.coincident_parts(session, self.side, pts[sel.part]) if c != (sel.pair_id, sel.part)]
            moves = [(sel.pair_id, self.side, sel.part, xy)] + [(c, self.side, k, xy) for c, k in carry]
            after = edits.move_parts(session, moves)
            if _collapses(after, moves):
                return True
            text = f"Move endpoint of pair {sel.pair_id}"
        else:
            after = edits.translate_pair(session, sel.pair_id, self.side, (dx, dy))
            text = f"Move pair {sel.pair_id}"
        if after == session:
            return True
        self._commit(session, after, text, ("move", sel.pair_id, self.side, sel.part))
        return True
