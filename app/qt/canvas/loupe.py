"""The loupe: a magnifier of the scene around an endpoint while it is dragged or nudged."""
from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from PySide6.QtCore import QPointF, QRect, QRectF, Qt
from PySide6.QtGui import QColor, QPainter, QPaintEvent, QPen
from PySide6.QtWidgets import QWidget

from ...model import edits
from .drawing import pair_colour

if TYPE_CHECKING:
    from .photo_view import PhotoView

__all__ = ["Loupe"]


class Loupe(QWidget):
    """A magnifier of the scene around a point, shown beside it on the view's viewport."""

    SIZE = 168
    ZOOM = 4.0
    GAP = 36  # screen px between the endpoint and the loupe's nearest corner

    def __init__(self, view: PhotoView):
        super().__init__(view.viewport())
        self.view = view
        self.centre = QPointF()
        self.resize(self.SIZE, self.SIZE)
        self.setAttribute(Qt.WidgetAttribute.WA_TransparentForMouseEvents)
        self.hide()

    def show_at(self, scene_pt: QPointF, cursor_in_view: QPointF | None = None) -> None:
        """Show the loupe beside the endpoint (above-right of it, flipped where it would not fit),
        near where the eye already is, never over the endpoint itself."""
        self.centre = QPointF(scene_pt)
        vp = self.view.viewport()
        at = self.view.viewportTransform().map(QPointF(scene_pt))
        x = at.x() + self.GAP
        if x + self.SIZE > vp.width():
            x = at.x() - self.GAP - self.SIZE
        y = at.y() - self.GAP - self.SIZE
        if y < 0:
            y = at.y() + self.GAP
        x = min(max(0.0, x), max(0.0, vp.width() - self.SIZE))
        y = min(max(0.0, y), max(0.0, vp.height() - self.SIZE))
        self.move(int(x), int(y))
        if not self.isVisible():
            self.show()
        self.update()

    def paintEvent(self, event: QPaintEvent) -> None:
        """Draw the photo (and overlay) around the point straight from their images, then the pair."""
        painter = QPainter(self)
        painter.fillRect(self.rect(), QColor(20, 20, 20))
        view = self.view
        scale = max(1.0, abs(view.transform().m11()) * self.ZOOM)
        half = self.SIZE / 2 / scale
        cx, cy = self.centre.x(), self.centre.y()
        source = QRectF(cx - half, cy - half, 2 * half, 2 * half)
        painter.save()
        painter.translate(self.SIZE / 2, self.SIZE / 2)
        painter.scale(scale, scale)
        painter.translate(-cx, -cy)
        pm = view.photo_item.pixmap()
        if not pm.isNull():
            area = source.intersected(QRectF(-0.5, -0.5, pm.width(), pm.height()))
            if not area.isEmpty():
                painter.drawPixmap(area, pm, area.translated(0.5, 0.5))
        result = view.model.good_result
        opts = view.options
        if view.side == "reference" and result is not None and result.image is not None and opts.show_overlay:
            img = result.image
            rect = QRectF(*result.overlay_rect)  # the part of the reference it was rendered for
            s = img.width() / rect.width()
            area = source.intersected(rect)
            if not area.isEmpty():
                painter.setOpacity(opts.opacity if opts.mode == "blend" else 0.5)
                src = QRectF((area.left() - rect.left()) * s, (area.top() - rect.top()) * s, area.width() * s,
                             area.height() * s)
                painter.drawImage(area, img, src)
                painter.setOpacity(1.0)
        painter.restore()
        sel = view.model.selection
        pair = edits.find_pair(view.model.session, sel.pair_id) if sel is not None and view.model.session else None
        pts = edits.pair_points(pair, view.side) if pair is not None else None

        def to_loupe(p: Sequence[float]) -> QPointF:
            return QPointF((p[0] - cx) * scale + self.SIZE / 2, (p[1] - cy) * scale + self.SIZE / 2)

        if pts and pair is not None:
            painter.setRenderHint(QPainter.RenderHint.Antialiasing, True)
            painter.setPen(QPen(pair_colour(pair.id), 1.2))
            if len(pts) == 2:
                painter.drawLine(to_loupe(pts[0]), to_loupe(pts[1]))
            for p in pts:
                painter.drawEllipse(to_loupe(p), 3, 3)
        c = self.SIZE / 2
        painter.setPen(QPen(QColor(255, 255, 0, 200), 1))
        painter.drawLine(QPointF(c - 14, c), QPointF(c - 5, c))
        painter.drawLine(QPointF(c + 5, c), QPointF(c + 14, c))
        painter.drawLine(QPointF(c, c - 14), QPointF(c, c - 5))
        painter.drawLine(QPointF(c, c + 5), QPointF(c, c + 14))
        painter.setPen(QPen(QColor("white"), 2))
        painter.drawRect(QRect(1, 1, self.SIZE - 2, self.SIZE - 2))
        # on a dark band: white text alone vanished on sky and white walls
        painter.fillRect(QRect(2, self.SIZE - 22, self.SIZE - 4, 20), QColor(0, 0, 0, 190))
        painter.setPen(QColor("white"))
        painter.drawText(QRect(6, self.SIZE - 20, self.SIZE - 12, 16), Qt.AlignmentFlag.AlignLeft,
                         f"{cx:.1f}, {cy:.1f}   \u00d7{scale:.1f}")
        painter.end()
