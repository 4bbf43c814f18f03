"""A graphics view that zooms and pans over a photo: fit, 1:1, wheel zoom about the cursor,
middle-button or space-and-drag panning, linked views told of every change."""
from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, Qt, Signal
from PySide6.QtGui import QFocusEvent, QKeyEvent, QMouseEvent, QResizeEvent, QShowEvent, QTransform, QWheelEvent
from PySide6.QtWidgets import QGraphicsView, QWidget

__all__ = ["ZoomPanView"]


class ZoomPanView(QGraphicsView):
    """The navigation half of a photo view; subclasses say what :meth:`photo_rect` is.

    Signals
    -------
    viewChanged() : zoom or scroll changed (for linked views).
    """

    viewChanged = Signal()
    #: zoom limits (screen px per photo px)
    MIN_ZOOM = 0.01
    MAX_ZOOM = 64.0

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        self.setResizeAnchor(QGraphicsView.ViewportAnchor.AnchorViewCenter)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self._pan: tuple[QPointF, int, int] | None = None  # (start viewport pos, h value, v value)
        self._space = False  # space held: a left drag pans
        self._fitted = False  # showing the whole photo: a resize fits again
        self.horizontalScrollBar().valueChanged.connect(self.viewChanged)
        self.verticalScrollBar().valueChanged.connect(self.viewChanged)

    def photo_rect(self) -> QRectF | None:
        """The scene rectangle :meth:`fit` shows (None: nothing to show)."""
        return None

    # --- geometry --------------------------------------------------------------------------
    def zoom(self) -> float:
        return abs(self.transform().m11())

    def to_scene(self, pos: QPointF) -> QPointF:
        inv, _ = self.viewportTransform().inverted()
        return inv.map(QPointF(pos))

    def centre_scene(self) -> QPointF:
        return self.to_scene(QPointF(self.viewport().width() / 2, self.viewport().height() / 2))

    # --- view commands ---------------------------------------------------------------------
    def fit(self) -> None:
        rect = self.photo_rect()
        if rect is None or self.viewport().width() < 2:
            return
        self.fitInView(rect, Qt.AspectRatioMode.KeepAspectRatio)
        self._fitted = True
        self.viewChanged.emit()

    def one_to_one(self) -> None:
        centre = self.centre_scene()
        self.setTransform(QTransform())
        self.centerOn(centre)
        self._fitted = False
        self.viewChanged.emit()

    def zoom_by(self, factor: float, anchor: QPointF | None = None) -> None:
        """Zoom by ``factor`` (within the limits), keeping the scene point under ``anchor`` there."""
        z = self.zoom()
        factor = min(max(factor, self.MIN_ZOOM / z), self.MAX_ZOOM / z)
        if anchor is not None:
            before = self.to_scene(anchor)
            self.setTransformationAnchor(QGraphicsView.ViewportAnchor.NoAnchor)
            self.scale(factor, factor)
            after = self.to_scene(anchor)
            d = after - before
            self.translate(d.x(), d.y())
            self.setTransformationAnchor(QGraphicsView.ViewportAnchor.AnchorUnderMouse)
        else:
            self.scale(factor, factor)
        self._fitted = False
        self.viewChanged.emit()

    def set_zoom_and_centre(self, zoom: float, centre: QPointF) -> None:
        """Show ``centre`` at ``zoom`` (a linked view following its twin)."""
        self.setTransform(QTransform.fromScale(zoom, zoom))
        self.centerOn(centre)
        self._fitted = False

    # --- panning (the subclass's mouse handlers ask these first) -----------------------------
    def pan_press(self, event: QMouseEvent) -> bool:
        """Start a pan on a middle press or a left press with space held."""
        btn = event.button()
        if btn == Qt.MouseButton.MiddleButton or (btn == Qt.MouseButton.LeftButton and self._space):
            self._pan = (event.position(), self.horizontalScrollBar().value(), self.verticalScrollBar().value())
            self.viewport().setCursor(Qt.CursorShape.ClosedHandCursor)
            event.accept()
            return True
        return False

    def pan_move(self, event: QMouseEvent) -> bool:
        if self._pan is None:
            return False
        start, h, v = self._pan
        d = event.position() - start
        self.horizontalScrollBar().setValue(int(h - d.x()))
        self.verticalScrollBar().setValue(int(v - d.y()))
        self._fitted = False
        event.accept()
        return True

    def pan_release(self, event: QMouseEvent) -> bool:
        if self._pan is None or event.button() not in (Qt.MouseButton.MiddleButton, Qt.MouseButton.LeftButton):
            return False
        self._pan = None
        self.viewport().setCursor(Qt.CursorShape.OpenHandCursor if self._space else Qt.CursorShape.ArrowCursor)
        event.accept()
        return True

    # --- Qt events -------------------------------------------------------------------------
    def scrollContentsBy(self, dx: int, dy: int) -> None:
        # NoViewportUpdate mode: a scroll (pan, linked view, zoom anchor) would otherwise leave
        # the old picture on screen until something else repaints
        super().scrollContentsBy(dx, dy)
        self.viewport().update()

    def resizeEvent(self, event: QResizeEvent) -> None:
        super().resizeEvent(event)
        if self._fitted:  # still showing the whole photo: keep doing so
            self.fit()

    def showEvent(self, event: QShowEvent) -> None:
        super().showEvent(event)
        self.fit()

    def wheelEvent(self, event: QWheelEvent) -> None:
        delta = event.angleDelta().y() or event.angleDelta().x()
        if delta:
            self.zoom_by(1.0015 ** delta, event.position())
        event.accept()

    def keyPressEvent(self, event: QKeyEvent) -> None:
        if event.key() == Qt.Key.Key_Space and not event.isAutoRepeat():
            self._space = True
            self.viewport().setCursor(Qt.CursorShape.OpenHandCursor)
            event.accept()
            return
        super().keyPressEvent(event)

    def keyReleaseEvent(self, event: QKeyEvent) -> None:
        if event.key() == Qt.Key.Key_Space and not event.isAutoRepeat():
            self._space = False
            self.viewport().setCursor(Qt.CursorShape.CrossCursor)
            event.accept()
            return
        super().keyReleaseEvent(event)

    def focusOutEvent(self, event: QFocusEvent) -> None:
        self._space = False
        super().focusOutEvent(event)
