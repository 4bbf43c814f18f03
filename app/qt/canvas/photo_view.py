"""One photo with its pairs: the view that binds a side of the session model to the canvas items
and turns Qt's mouse and key events into :class:`~app.model.interaction.CanvasController` calls.

Scene coordinates are image pixel coordinates (pixel centres at integers, the photo covering
``[-0.5, w - 0.5] x [-0.5, h - 0.5]``).  Handles, labels and lines are drawn at a constant size
on screen by painting them in device coordinates.
"""
from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from PySide6.QtCore import QEvent, QPointF, QRect, QRectF, Qt, QTimer, Signal
from PySide6.QtGui import (
    QColor,
    QDragEnterEvent,
    QDragMoveEvent,
    QDropEvent,
    QEnterEvent,
    QKeyEvent,
    QMouseEvent,
    QPainter,
    QPaintEvent,
    QPen,
    QPixmap,
    QSinglePointEvent,
)
from PySide6.QtWidgets import QApplication, QFrame, QGraphicsItem, QGraphicsPixmapItem, QGraphicsScene, QGraphicsView, QWidget

from asapcore.io.session import Session

from ...model import edits
from ...model.interaction import CanvasController, Pointer
from ...model.model import SessionModel, ViewOptions
from ...model.solving import SolveResult
from ..commands import Commit
from ..drops import accept_file_drag, dropped_paths
from ..subscriptions import Subscriptions
from .drawing import array_to_qimage, photo_rect
from .loupe import Loupe
from .mesh import MeshItem
from .overlay import OverlayItem
from .pairs import PairsItem
from .viewport import ZoomPanView

__all__ = ["PhotoView"]

#: ``detected_lines(side)`` -> ndarray (n, 4) of the photo's detected segments, or None
DetectedLines = Callable[[str], np.ndarray | None]


class PhotoView(ZoomPanView):
    """One photo with its pairs; the reference view adds the warped overlay and comparison modes.

    Signals
    -------
    viewChanged() : zoom or scroll changed (for linked views).
    painted(int) : the viewport finished painting; the request id of the overlay it showed.
    filesDropped(list) : local paths dropped on the view.
    refused(str) : an edit was refused (e.g. a click off the photo): a one-line message.
    """

    painted = Signal(int)
    filesDropped = Signal(list)
    refused = Signal(str)
    #: shortest time between two repaints caused by mouse moves alone
    REPAINT_MS = 16.0
    #: ... and between a repaint and the one that shows a new overlay: none (a new picture is
    #: what the person waits for; waiting up to 4 ms after the last paint, as stop 15 did,
    #: cost 1-2 ms of every frame's latency, and the paint it saved was a mouse move's, which
    #: the new overlay's paint draws as well)
    RESULT_REPAINT_MS = 0.0
    #: a paint answers every repaint asked for before it (it draws the model as it is): a
    #: pending limiter slot is dropped, not painted again (issue 9: 390 paints for 133 frames)
    coalesce_repaints = True

    def __init__(self, model: SessionModel, options: ViewOptions, side: str, commit: Commit,
                 detected_lines: DetectedLines | None = None, parent: QWidget | None = None):
        super().__init__(parent)
        self.model = model
        self.options = options
        self.side = side
        self.setObjectName(f"{side}_view")
        self.controller = CanvasController(model, options, side, commit, detected_lines)
        self.controller.refused = self.refused.emit
        self.setScene(QGraphicsScene(self))
        self.setBackgroundBrush(QColor(46, 46, 48))
        self.setFrameShape(QFrame.Shape.NoFrame)
        # repaints are asked for explicitly (request_repaint, at most ~70 Hz during a drag):
        # scene-driven updates would add a full repaint per item change on top
        self.setViewportUpdateMode(QGraphicsView.ViewportUpdateMode.NoViewportUpdate)
        self.setDragMode(QGraphicsView.DragMode.NoDrag)
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setAcceptDrops(True)
        self.viewport().setAcceptDrops(True)
        self.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, True)
        self.photo_item = QGraphicsPixmapItem()
        self.photo_item.setOffset(-0.5, -0.5)
        self.photo_item.setTransformationMode(Qt.TransformationMode.SmoothTransformation)
        self.photo_item.setShapeMode(QGraphicsPixmapItem.ShapeMode.BoundingRectShape)
        # the photo only changes on zoom: keep it scaled at screen resolution, so a repaint
        # during a drag blits it instead of smooth-scaling the whole photo again
        self.photo_item.setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)
        scene = self.scene()
        scene.addItem(self.photo_item)
        self.overlay_item = OverlayItem(self) if side == "reference" else None
        self.mesh_item = MeshItem(self)
        self.pairs_item = PairsItem(self)
        z = 1
        for item in (self.overlay_item, self.mesh_item, self.pairs_item):
            if item is not None:
                item.setZValue(z)
                scene.addItem(item)
                z += 1
        self.loupe = Loupe(self)
        self._loupe_timer = QTimer(self)
        self._loupe_timer.setSingleShot(True)
        self._loupe_timer.timeout.connect(lambda: self.loupe.hide() if self.controller.drag is None else None)
        self.last_paint_ms = 0.0
        self._last_paint_at = 0.0
        self._repaint_timer = QTimer(self)
        self._repaint_timer.setSingleShot(True)
        self._repaint_timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._repaint_timer.timeout.connect(self.viewport().update)
        self._drawn_state: tuple | None = None
        self._drawn_error = False
        self._swipe_drag = False
        self._flicker = QTimer(self)
        self._flicker.timeout.connect(self._toggle_flicker)
        self._subscriptions = Subscriptions(
            (model.events.session, self._on_session),
            (model.events.selection, self._on_any),
            (model.events.result, self._on_result),
            (model.events.photos, self._on_photos),
            (model.events.agreement, self._on_any),
            (options.events.changed, self._on_option),
        )

    def disconnect_model(self) -> None:
        self._subscriptions.disconnect()
        self._flicker.stop()
        self._repaint_timer.stop()

    # --- model events ----------------------------------------------------------------------
    def _side_state(self, session: Session | None) -> tuple | None:
        """What this view draws of a session: changes of anything else need no repaint."""
        if session is None:
            return None
        return (tuple((p.id, p.enabled, getattr(p, "kind", None), p.moving if self.side == "moving" else p.reference)
                      for p in edits.all_pairs(session)), session.method if self.side == "moving" else None)

    def _on_session(self, session: Session | None, phase: str) -> None:
        state = self._side_state(session)
        ghosts = self.side == "reference" and any(
            p.reference is None for p in (session.line_pairs if session is not None else ()))
        if state == self._drawn_state and not ghosts and phase == "changing":
            return  # e.g. a drag in the other view: nothing here moved
        self._drawn_state = state
        if phase == "changed" or self._bounds_stale(session):
            self._update_bounds()
        self.request_repaint(urgent=phase == "changed")

    def _bounds_stale(self, session: Session | None) -> bool:
        if session is None:
            return False
        r = self.sceneRect()
        for pair in edits.all_pairs(session):
            for p in edits.pair_points(pair, self.side) or ():
                if not r.contains(QPointF(p[0], p[1])):
                    return True
        return False

    def request_repaint(self, urgent: bool = True, gap_ms: float | None = None) -> None:
        """Repaint now, or (not urgent: a mouse move) at most about 60 times a second (``gap_ms``
        after the last paint, :attr:`REPAINT_MS` by default)."""
        wait = (self.REPAINT_MS if gap_ms is None else gap_ms) - (time.perf_counter() - self._last_paint_at) * 1e3
        if urgent or wait <= 0:
            self._repaint_timer.stop()
            self.viewport().update()
        elif not self._repaint_timer.isActive() or self._repaint_timer.remainingTime() > wait:
            self._repaint_timer.start(max(1, int(wait)))

    def _on_any(self, *args: object) -> None:
        self.viewport().update()

    def _invalidate_overlay(self) -> None:
        if self.overlay_item is not None:
            self.overlay_item.update()

    def _on_result(self, result: SolveResult | None) -> None:
        self._invalidate_overlay()
        if self.side == "reference" or self.options.show_mesh or not (result is None or result.ok) \
                or self._drawn_error:
            self._drawn_error = result is not None and not result.ok
            # RESULT_REPAINT_MS after the last paint (0: at once); a result comes at most once
            # per solve, and its paint also draws the mouse moves' pending state
            self.request_repaint(urgent=False, gap_ms=self.RESULT_REPAINT_MS)

    def _on_photos(self, side: str) -> None:
        self._invalidate_overlay()
        photo = self.model.photos.get(self.side)
        if side != self.side:
            return
        if photo is None:
            self.photo_item.setPixmap(QPixmap())
            return
        self.photo_item.setPixmap(QPixmap.fromImage(array_to_qimage(photo.display)))
        self._update_bounds()
        self.fit()

    def _on_option(self, name: str, value: object) -> None:
        self._invalidate_overlay()
        if name in ("mode", "flicker_hz"):
            self._sync_flicker()
        self.viewport().update()

    def _sync_flicker(self) -> None:
        if self.overlay_item is None:
            return
        if self.options.mode == "flicker":
            self._flicker.start(max(20, int(500 / max(0.1, self.options.flicker_hz))))
        else:
            self._flicker.stop()
            self.overlay_item.flicker_on = True

    def _toggle_flicker(self) -> None:
        if self.overlay_item is None:
            return
        self.overlay_item.flicker_on = not self.overlay_item.flicker_on
        self._invalidate_overlay()
        self.viewport().update()

    def _update_bounds(self) -> None:
        photo = self.model.photos.get(self.side)
        if photo is None:
            return
        rect = photo_rect(photo)
        session = self.model.session
        if session is not None:
            pts = [p for pair in edits.all_pairs(session) for p in (edits.pair_points(pair, self.side) or [])]
            if pts:
                a = np.asarray(pts)
                rect = rect.united(QRectF(QPointF(*a.min(axis=0)), QPointF(*a.max(axis=0))))
        if self.side == "reference" and self.model.warp is not None:
            x0, y0, x1, y1 = self.model.warp.bounds()
            rect = rect.united(QRectF(x0, y0, x1 - x0, y1 - y0))
        margin = 0.6 * max(rect.width(), rect.height())
        big = rect.adjusted(-margin, -margin, margin, margin)
        for item in (self.overlay_item, self.mesh_item, self.pairs_item):
            if item is not None:
                item.set_bounds(big)
        self.setSceneRect(big)

    # --- geometry helpers ------------------------------------------------------------------
    def photo_rect(self) -> QRectF | None:
        photo = self.model.photos.get(self.side)
        return None if photo is None else photo_rect(photo)

    def swipe_x(self) -> float:
        """Scene x of the swipe divider."""
        ref = self.model.photos["reference"]
        w = ref.width if ref is not None else 1
        return -0.5 + self.options.swipe * w

    def checker_side(self) -> float:
        """Scene px of a checker square (a tenth of the reference's long side by default)."""
        if self.options.checker_px > 0:
            return float(self.options.checker_px)
        ref = self.model.photos["reference"]
        return max(8.0, max(ref.width, ref.height) / 10.0) if ref is not None else 64.0

    def pointer(self, event: QSinglePointEvent, button: str | None = None) -> Pointer:
        """The controller's view of a mouse event: scene position, modifiers, hit tolerance."""
        p = self.to_scene(event.position())
        mods = event.modifiers()
        return Pointer(
            p.x(), p.y(), button,
            shift=bool(mods & Qt.KeyboardModifier.ShiftModifier),
            ctrl=bool(mods & Qt.KeyboardModifier.ControlModifier),
            alt=bool(mods & Qt.KeyboardModifier.AltModifier),
            tolerance=7.0 / max(self.zoom(), 1e-9),
        )

    # --- painting --------------------------------------------------------------------------
    def paintEvent(self, event: QPaintEvent) -> None:
        t0 = self._last_paint_at = time.perf_counter()
        if self.coalesce_repaints:
            self._repaint_timer.stop()
        super().paintEvent(event)
        self.last_paint_ms = (time.perf_counter() - t0) * 1e3
        self.painted.emit(self.overlay_item.drawn_request_id if self.overlay_item is not None else -1)

    def drawForeground(self, painter: QPainter, rect: QRectF | QRect) -> None:
        """The swipe divider: a line across the photo with a grip in the middle."""
        photo = self.photo_rect()
        if self.side != "reference" or self.options.mode != "swipe" or not self.model.ready or photo is None:
            return
        x = self.swipe_x()
        T = painter.transform()
        top, bottom = T.map(QPointF(x, photo.top())), T.map(QPointF(x, photo.bottom()))
        painter.save()
        painter.resetTransform()
        painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        painter.setPen(QPen(QColor(0, 0, 0, 160), 4))
        painter.drawLine(top, bottom)
        painter.setPen(QPen(QColor("white"), 2))
        painter.drawLine(top, bottom)
        mid = (top + bottom) / 2
        painter.setBrush(QColor(255, 255, 255, 230))
        painter.setPen(QPen(QColor(0, 0, 0, 180), 1.5))
        painter.drawEllipse(mid, 9, 9)
        painter.setPen(QPen(QColor(40, 40, 40), 1.5))
        for sgn in (-1, 1):
            painter.drawLine(mid + QPointF(sgn * 2, -4), mid + QPointF(sgn * 6, 0))
            painter.drawLine(mid + QPointF(sgn * 6, 0), mid + QPointF(sgn * 2, 4))
        painter.restore()

    # --- the mouse -------------------------------------------------------------------------
    def _near_divider(self, ev: Pointer) -> bool:
        return (self.side == "reference" and self.options.mode == "swipe" and self.model.ready
                and abs(ev.x - self.swipe_x()) <= ev.tolerance * 1.2)

    def mousePressEvent(self, event: QMouseEvent) -> None:
        if self.pan_press(event):
            return
        if event.button() == Qt.MouseButton.LeftButton:
            ev = self.pointer(event, "left")
            if self.controller.hit_test(ev.xy, ev.tolerance) is None and self._near_divider(ev):
                self._swipe_drag = True
                event.accept()
                return
            self.setFocus(Qt.FocusReason.MouseFocusReason)
            if self.controller.press(ev):
                self._show_loupe(event)
                event.accept()
                return
        super().mousePressEvent(event)

    def mouseMoveEvent(self, event: QMouseEvent) -> None:
        if self.pan_move(event):
            return
        ev = self.pointer(event, "left")
        if self._swipe_drag:
            ref = self.model.photos["reference"]
            self.options.swipe = min(1.0, max(0.0, (ev.x + 0.5) / ref.width))
            event.accept()
            return
        if self.controller.move(ev):
            self._show_loupe(event)
            event.accept()
            return
        self._take_focus_from_twin()
        self._hover_cursor(ev)
        super().mouseMoveEvent(event)

    def mouseReleaseEvent(self, event: QMouseEvent) -> None:
        if self.pan_release(event):
            return
        if self._swipe_drag and event.button() == Qt.MouseButton.LeftButton:
            self._swipe_drag = False
            event.accept()
            return
        if event.button() == Qt.MouseButton.LeftButton and self.controller.release(self.pointer(event, "left")):
            self.loupe.hide()
            self.viewport().update()
            event.accept()
            return
        super().mouseReleaseEvent(event)

    def _selected_point(self) -> QPointF | None:
        """Scene position of the selected endpoint on this side, if one is selected."""
        sel = self.model.selection
        if sel is None or sel.part is None or self.model.session is None:
            return None
        pair = edits.find_pair(self.model.session, sel.pair_id)
        pts = edits.pair_points(pair, self.side) if pair is not None else None
        if not pts:
            return None
        p = pts[sel.part]
        return QPointF(p[0], p[1])

    def _show_loupe(self, event: QMouseEvent) -> None:
        d = self.controller.drag
        if not self.options.loupe or d is None or d["kind"] not in ("endpoint", "draw"):
            return
        if d["kind"] == "draw" and d["pair_id"] is None:
            return
        at = self._selected_point()
        if at is not None:
            self.loupe.show_at(at, event.position())

    def _show_loupe_for_nudge(self) -> None:
        """Arrow keys move an endpoint by a pixel or less: show where it went, briefly."""
        at = self._selected_point() if self.options.loupe else None
        if at is None:
            return
        self.loupe.show_at(at)
        self._loupe_timer.start(1200)

    def _hover_cursor(self, ev: Pointer) -> None:
        if self._space:
            return
        if not self.model.ready:
            self.viewport().setCursor(Qt.CursorShape.ArrowCursor)
            return
        hit = self.controller.hit_test(ev.xy, ev.tolerance)
        if hit is not None:
            shape = Qt.CursorShape.PointingHandCursor if hit.part is not None else Qt.CursorShape.SizeAllCursor
        elif self._near_divider(ev):
            shape = Qt.CursorShape.SplitHCursor
        else:
            shape = Qt.CursorShape.CrossCursor
        self.viewport().setCursor(shape)

    # --- keys and focus --------------------------------------------------------------------
    #: arrow key -> unit step of a nudge
    NUDGE_STEPS: dict[int, tuple[int, int]] = {Qt.Key.Key_Left: (-1, 0), Qt.Key.Key_Right: (1, 0), Qt.Key.Key_Up: (0, -1), Qt.Key.Key_Down: (0, 1)}

    def keyPressEvent(self, event: QKeyEvent) -> None:
        key = event.key()
        if key == Qt.Key.Key_Escape and self.controller.cancel():
            self.loupe.hide()
            event.accept()
            return
        step = self.NUDGE_STEPS.get(key)
        if step is not None:
            mods = event.modifiers()
            amount = 10.0 if mods & Qt.KeyboardModifier.ShiftModifier else (
                0.1 if mods & Qt.KeyboardModifier.AltModifier else 1.0)
            if self.controller.nudge(step[0] * amount, step[1] * amount):
                self._show_loupe_for_nudge()
                event.accept()
                return
        super().keyPressEvent(event)  # space: pan (ZoomPanView)

    def _take_focus_from_twin(self) -> None:
        """Keys (space to pan, zoom, arrows) act on the photo under the cursor: take the focus from
        the other photo view (never from a text field or a dialog)."""
        focused = QApplication.focusWidget()
        if isinstance(focused, PhotoView) and focused is not self and focused.window() is self.window():
            if focused._pan is None and focused.controller.drag is None:
                focused._space = False
                self.setFocus(Qt.FocusReason.MouseFocusReason)

    def enterEvent(self, event: QEnterEvent) -> None:
        self._take_focus_from_twin()
        super().enterEvent(event)

    def event(self, event: QEvent) -> bool:
        # arrows and Tab would otherwise move focus or scroll before keyPressEvent sees them
        if event.type() == QEvent.Type.ShortcutOverride and isinstance(event, QKeyEvent) and event.key() in (
            Qt.Key.Key_Left, Qt.Key.Key_Right, Qt.Key.Key_Up, Qt.Key.Key_Down, Qt.Key.Key_Space
        ):
            event.accept()
            return True
        return super().event(event)

    # --- dropping photos -------------------------------------------------------------------
    def dragEnterEvent(self, event: QDragEnterEvent) -> None:
        if not accept_file_drag(event):
            super().dragEnterEvent(event)

    def dragMoveEvent(self, event: QDragMoveEvent) -> None:
        if not accept_file_drag(event):
            super().dragMoveEvent(event)

    def dropEvent(self, event: QDropEvent) -> None:
        paths = dropped_paths(event)
        if paths:
            self.filesDropped.emit(paths)
            event.acceptProposedAction()
        else:
            super().dropEvent(event)
