"""The perspective mode's one view: the photo with its segments, and the corrected photo beside it.

The view draws what the window's state holds and turns mouse gestures into edits:

- with a drawing tool (vertical, horizontal, angle, move line), press-drag-release draws a
  segment; with the pin tool a click pins a point;
- with the select tool, a click picks a constraint or a suggestion, and dragging a handle
  moves it (a moved line's target ends, a direction line's ends, a pin).

While a handle is dragged the window is shown the state as it would be (``preview_state``);
on release the edit is committed once, as one undo step.
"""
from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import replace
from typing import TYPE_CHECKING, cast

import numpy as np
from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QBrush, QColor, QImage, QKeyEvent, QMouseEvent, QPainter, QPainterPath, QPaintEvent, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from asapcore import PointPair
from asapcore.io.session import Session

from ..model.perspective_live import PerspectiveResult
from .canvas.drawing import array_to_qimage

if TYPE_CHECKING:
    from .perspective_window import PerspectiveState, PerspectiveWindow

from ..model import edits

__all__ = ["PerspectiveCanvas", "KIND_COLOURS", "TOOLS"]

TOOLS = ("select", "vertical", "horizontal", "angle", "move", "pin")
KIND_COLOURS = {
    "vertical": QColor(40, 220, 90),
    "horizontal": QColor(60, 160, 255),
    "angle": QColor(255, 160, 30),
    "flexible": QColor(235, 60, 220),
    "linear": QColor(235, 60, 220),
    "point": QColor(255, 60, 60),
    "suggestion": QColor(255, 230, 0),
}
HANDLE_PX = 9.0
MARGIN = 12
#: a draggable handle: ("line" or "point", constraint id, end index, (x, y) in photo pixels)
Handle = tuple[str, object, int, tuple[float, float]]
#: what a press hits: ("handle", kind, id, part) or ("body", "line" or "suggestion", id or index, None)
Hit = tuple[str, str, object, int | None]


class _Pane:
    """Where an image of ``width`` x ``height`` (in its own pixel units, origin ``x0, y0``) is drawn."""

    def __init__(self, rect: QRectF, x0: float, y0: float, width: float, height: float):
        s = min(rect.width() / max(width, 1), rect.height() / max(height, 1))
        self.scale = s
        self.ox = rect.left() + (rect.width() - width * s) / 2 - x0 * s
        self.oy = rect.top() + (rect.height() - height * s) / 2 - y0 * s
        self.target = QRectF(self.ox + x0 * s, self.oy + y0 * s, width * s, height * s)

    def to_widget(self, x: float, y: float) -> QPointF:
        # pixel centres sit at whole numbers: pixel i covers [i - 0.5, i + 0.5]
        return QPointF(self.ox + (x + 0.5) * self.scale, self.oy + (y + 0.5) * self.scale)

    def to_image(self, p: QPointF) -> tuple[float, float]:
        return ((p.x() - self.ox) / self.scale - 0.5, (p.y() - self.oy) / self.scale - 0.5)


class PerspectiveCanvas(QWidget):
    """Original (left) and corrected (right), or only the original when ``beside`` is off."""

    toolChanged = Signal(str)

    def __init__(self, window: PerspectiveWindow, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("perspective_canvas")
        self.window_ = window
        self.tool = "select"
        self.beside = True
        self.over = False  # the corrected photo drawn over the original (same pixel frame), half opaque
        self.over_opacity = 0.6
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumSize(400, 300)
        self._photo_img: QImage | None = None
        self._result_img: QImage | None = None
        self._compare_img: QImage | None = None
        self.compare = False  # a third pane: the global homography from the same segments
        self._drawing: tuple[tuple[float, float], tuple[float, float]] | None = None  # (start, end) in photo pixels while a segment is drawn
        self._drag: tuple[str, object, int, PerspectiveState] | None = None  # (kind, id, part, start_state) while a handle moves

    # --- what to show ---------------------------------------------------------------------------
    def set_photo(self, display: np.ndarray | None) -> None:
        self._photo_img = None if display is None else array_to_qimage(display)
        self.update()

    def set_result(self, image: np.ndarray | None, compare: np.ndarray | None = None) -> None:
        if image is not None:
            self._result_img = array_to_qimage(image)
        self._compare_img = None if compare is None else array_to_qimage(compare)
        self.update()

    def set_tool(self, tool: str) -> None:
        if tool not in TOOLS:
            raise ValueError(tool)
        self.tool = tool
        self.setCursor(Qt.CursorShape.ArrowCursor if tool == "select" else Qt.CursorShape.CrossCursor)
        self.toolChanged.emit(tool)

    # --- geometry -------------------------------------------------------------------------------
    def compare_pane(self) -> _Pane | None:
        """The pane of the homography's result when the comparison is shown, else None."""
        w = self.window_
        res: PerspectiveResult | None = w.result
        if not (self.beside and self.compare and res is not None and res.compare is not None and res.compare.frame):
            return None
        r = QRectF(self.rect()).adjusted(MARGIN, MARGIN, -MARGIN, -MARGIN)
        third = (r.width() - 2 * MARGIN) / 3
        fr = res.compare.frame
        return _Pane(QRectF(r.left() + 2 * (third + MARGIN), r.top(), third, r.height()), fr.x0 - 0.5, fr.y0 - 0.5,
                     fr.width, fr.height)

    def panes(self) -> tuple[_Pane | None, _Pane | None]:
        """(left pane over the photo, right pane over the corrected frame or None)."""
        w = self.window_
        if w.photo_size is None:
            return None, None
        pw, ph = w.photo_size
        r = QRectF(self.rect()).adjusted(MARGIN, MARGIN, -MARGIN, -MARGIN)
        if not self.beside:
            return _Pane(r, 0, 0, pw, ph), None
        res: PerspectiveResult | None = w.result
        thirds = self.compare and res is not None and res.compare is not None
        half = (r.width() - 2 * MARGIN) / 3 if thirds else (r.width() - MARGIN) / 2
        left = _Pane(QRectF(r.left(), r.top(), half, r.height()), -0.5, -0.5, pw, ph)
        right: _Pane | None = None
        if res is not None and res.frame is not None:
            fr = res.frame
            right = _Pane(QRectF(r.left() + half + MARGIN, r.top(), half, r.height()), fr.x0 - 0.5, fr.y0 - 0.5, fr.width, fr.height)
        return left, right

    def widget_point(self, x: float, y: float) -> QPointF:
        """Where photo pixel ``(x, y)`` is drawn (tests aim real mouse events with it)."""
        left, _ = self.panes()
        return left.to_widget(x, y)

    # --- painting ---------------------------------------------------------------------------------
    def paintEvent(self, event: QPaintEvent) -> None:
        p = QPainter(self)
        p.setRenderHint(QPainter.RenderHint.Antialiasing)
        p.fillRect(self.rect(), QColor(48, 48, 52))
        left, right = self.panes()
        if left is None:
            p.setPen(QColor(200, 200, 200))
            p.drawText(self.rect(), Qt.AlignmentFlag.AlignCenter, "Loading the photo\u2026")
            return
        if self._photo_img is not None:
            p.drawImage(left.target, self._photo_img)
        res: PerspectiveResult | None = self.window_.result
        if self.over and res is not None and res.frame is not None and self._result_img is not None:
            # the corrected photo lives in the photo's own pixel frame: draw it where it lands
            fr = res.frame
            tl = left.to_widget(fr.x0 - 0.5, fr.y0 - 0.5)
            br = left.to_widget(fr.x1 - 0.5, fr.y1 - 0.5)
            p.setOpacity(self.over_opacity)
            p.drawImage(QRectF(tl, br), self._result_img)
            p.setOpacity(1.0)
        self._paint_constraints(p, left)
        if right is not None and res is not None:  # a right pane is the result's frame
            self._paint_result(p, right, res, self._result_img, "AAAP" if self.window_.method == "grid" else "")
        third = self.compare_pane()
        if third is not None and self._compare_img is not None and res is not None and res.compare is not None:
            self._paint_result(p, third, res.compare, self._compare_img, "global homography")
        p.end()

    def _pen(self, colour: QColor, width: float = 2.0, dashed: bool = False) -> QPen:
        pen = QPen(colour, width)
        if dashed:
            pen.setStyle(Qt.PenStyle.DashLine)
        return pen

    def _paint_constraints(self, p: QPainter, pane: _Pane) -> None:
        w = self.window_
        sel = w.selected
        for k, s in enumerate(w.state.suggestions):
            a, b = s.segment
            chosen = sel == ("suggestion", k)
            p.setPen(self._pen(KIND_COLOURS["suggestion"], 3.0 if chosen else 1.5, dashed=True))
            p.drawLine(pane.to_widget(*a), pane.to_widget(*b))
        for line in _session(w.state).line_pairs:
            colour = KIND_COLOURS[line.kind]
            if not line.enabled:
                colour = QColor(150, 150, 150)
            chosen = sel == ("line", line.id)
            a, b = line.moving
            p.setPen(self._pen(colour, 4.0 if chosen else 2.5))
            p.drawLine(pane.to_widget(*a), pane.to_widget(*b))
            if line.kind in ("flexible", "linear") and line.reference is not None:
                ra, rb = line.reference
                p.setPen(self._pen(colour, 2.0, dashed=True))
                p.drawLine(pane.to_widget(*ra), pane.to_widget(*rb))
                for m, r in ((a, ra), (b, rb)):
                    p.setPen(self._pen(colour, 1.0, dashed=True))
                    p.drawLine(pane.to_widget(*m), pane.to_widget(*r))
                handles = (ra, rb)
            else:
                handles = (a, b)
            p.setPen(self._pen(QColor(255, 255, 255), 1.0))
            p.setBrush(QBrush(colour))
            for h in handles:
                p.drawEllipse(pane.to_widget(*h), 4.0, 4.0)
            p.setBrush(Qt.BrushStyle.NoBrush)
        for pt in _session(w.state).point_pairs:
            chosen = sel == ("point", pt.id)
            p.setPen(self._pen(KIND_COLOURS["point"], 3.0 if chosen else 2.0))
            c = pane.to_widget(*pt.reference)
            p.drawEllipse(c, 6.0, 6.0)
            p.drawLine(c + QPointF(-9, 0), c + QPointF(9, 0))
            p.drawLine(c + QPointF(0, -9), c + QPointF(0, 9))
        if self._drawing is not None:
            a, b = self._drawing
            kind = "flexible" if self.tool == "move" else self.tool
            p.setPen(self._pen(KIND_COLOURS.get(kind, QColor(255, 255, 255)), 2.0))
            p.drawLine(pane.to_widget(*a), pane.to_widget(*b))

    def _paint_result(self, p: QPainter, pane: _Pane, res: PerspectiveResult, image: QImage | None, label: str = "") -> None:
        if image is not None:
            p.drawImage(pane.target, image)
        if label:
            p.setPen(QColor(230, 230, 230))
            p.drawText(pane.target.topLeft() + QPointF(4, -3), label)
        if res.crop is None:
            return
        c = res.crop
        tl = pane.to_widget(c.x0 - 0.5, c.y0 - 0.5)
        br = pane.to_widget(c.x1 - 0.5, c.y1 - 0.5)
        crop = QRectF(tl, br)
        shade = QPainterPath()
        shade.addRect(pane.target)
        inner = QPainterPath()
        inner.addRect(crop)
        p.fillPath(shade.subtracted(inner), QColor(0, 0, 0, 120))
        p.setPen(self._pen(QColor(255, 255, 255), 1.5, dashed=True))
        p.drawRect(crop)
        # the constraints where they went: straight and upright if the solve did its job
        t = res.transform
        if t is None:
            return
        for line in _session(self.window_.state).line_pairs:
            if not line.enabled:
                continue
            q = np.asarray(t(np.array(line.moving, dtype=float)))
            p.setPen(self._pen(KIND_COLOURS[line.kind], 1.5))
            p.drawLine(pane.to_widget(*q[0]), pane.to_widget(*q[1]))

    # --- hit tests --------------------------------------------------------------------------------
    def _handles(self) -> Iterator[Handle]:
        """(kind, id, part, (x, y)) of every draggable handle, in photo pixels."""
        s = _session(self.window_.state)
        for line in s.line_pairs:
            ends = line.reference if line.kind in ("flexible", "linear") else line.moving
            for part, xy in enumerate(ends):
                yield ("line", line.id, part, xy)
        for pt in s.point_pairs:
            yield ("point", pt.id, 0, pt.reference)

    def _hit(self, pos: QPointF, pane: _Pane) -> Hit | None:
        best, best_d = None, HANDLE_PX
        for kind, pid, part, xy in self._handles():
            q = pane.to_widget(*xy)
            d = math.hypot(q.x() - pos.x(), q.y() - pos.y())
            if d <= best_d:
                best, best_d = ("handle", kind, pid, part), d
        if best is not None:
            return best
        x, y = pane.to_image(pos)
        tol = HANDLE_PX / pane.scale

        def near(seg: Sequence[Sequence[float]]) -> float:
            a, b = np.asarray(seg, dtype=float)
            d = b - a
            t = np.clip(np.dot([x, y] - a, d) / max(np.dot(d, d), 1e-12), 0, 1)
            return float(np.hypot(*(a + t * d - [x, y])))

        for line in _session(self.window_.state).line_pairs:
            if near(line.moving) <= tol:
                return ("body", "line", line.id, None)
        for k, sug in enumerate(self.window_.state.suggestions):
            if near(sug.segment) <= tol:
                return ("body", "suggestion", k, None)
        return None

    # --- mouse ------------------------------------------------------------------------------------
    def mousePressEvent(self, event: QMouseEvent) -> None:
        left, _ = self.panes()
        if left is None or event.button() != Qt.MouseButton.LeftButton:
            return
        pos = event.position()
        if not left.target.adjusted(-HANDLE_PX, -HANDLE_PX, HANDLE_PX, HANDLE_PX).contains(pos):
            return
        xy = left.to_image(pos)
        if self.tool == "pin":
            self.window_.add_pin(xy)
            return
        if self.tool != "select":
            self._drawing = (xy, xy)
            self.update()
            return
        hit = self._hit(pos, left)
        if hit is None:
            self.window_.select(None)
            return
        what, kind, pid, part = hit
        self.window_.select((kind, pid))
        if what == "handle" and part is not None:  # a handle always names its end
            self._drag = (kind, pid, part, self.window_.state)

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        left, _ = self.panes()
        if left is None:
            return
        xy = left.to_image(event.position())
        if self._drawing is not None:
            self._drawing = (self._drawing[0], xy)
            self.update()
        elif self._drag is not None:
            kind, pid, part, start = self._drag
            self.window_.preview_state(_moved(start, kind, pid, part, xy))

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        left, _ = self.panes()
        if left is None or event.button() != Qt.MouseButton.LeftButton:
            return
        xy = left.to_image(event.position())
        if self._drawing is not None:
            a = self._drawing[0]
            self._drawing = None
            if math.hypot(xy[0] - a[0], xy[1] - a[1]) * left.scale >= 6:
                self.window_.add_line(self.tool, a, xy)
            self.update()
        elif self._drag is not None:
            kind, pid, part, start = self._drag
            self._drag = None
            after = _moved(start, kind, pid, part, xy)
            self.window_.commit(start, after, "Move handle")

    def keyPressEvent(self, event: QKeyEvent) -> None:
        if event.key() == Qt.Key.Key_Escape and self._drawing is not None:
            self._drawing = None
            self.update()
            return
        super().keyPressEvent(event)


def _session(state: PerspectiveState) -> Session:
    # PerspectiveState (the window's) types its session as object
    return cast(Session, state.session)


def _moved(state: PerspectiveState, kind: str, pid: object, part: int, xy: Sequence[float]) -> PerspectiveState:
    """``state`` with one handle moved to ``xy`` (photo pixels)."""
    s = _session(state)
    xy = (float(xy[0]), float(xy[1]))
    if kind == "point":
        pt = next(p for p in s.point_pairs if p.id == pid)
        return replace(state, session=edits.put_pair(s, PointPair(xy, xy, id=pid, enabled=pt.enabled)))
    line = next(p for p in s.line_pairs if p.id == pid)
    if line.kind in ("flexible", "linear"):
        ends = list(line.reference)
        ends[part] = xy
        return replace(state, session=edits.put_pair(s, replace(line, reference=tuple(ends))))
    ends = list(line.moving)
    ends[part] = xy
    if math.hypot(ends[1][0] - ends[0][0], ends[1][1] - ends[0][1]) < 1.0:
        return state  # a direction line cannot shrink to a point
    return replace(state, session=edits.put_pair(s, replace(line, moving=tuple(ends))))
