"""The grid drawn over a photo: undeformed over the moving photo, deformed over the reference."""
from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QColor, QPainter, QPainterPath, QPen, QPolygonF
from PySide6.QtWidgets import QStyleOptionGraphicsItem, QWidget

from .model_item import ModelItem

if TYPE_CHECKING:
    from .photo_view import PhotoView

__all__ = ["MeshItem"]


class MeshItem(ModelItem):
    """The warp's quad grid (when it has one), with folded cells filled red on the reference."""

    def __init__(self, view: PhotoView):
        super().__init__(view)
        self._cache_key: tuple[int, str] | None = None
        self._path = QPainterPath()
        self._folds = QPainterPath()

    def _build(self) -> bool:
        """Make the paths for the latest good warp; False when there is no grid to draw."""
        model = self.view.model
        result = model.good_result
        if result is None:
            return False
        warp = result.warp
        key = (id(warp), self.view.side)
        if key == self._cache_key:
            return True
        if not hasattr(warp, "grid"):  # a method's transform: draw its quad grid when it has one
            warp = getattr(warp, "grid_warp", None)
            if warp is None:
                return False
        g = warp.grid
        verts = warp.vertices if self.view.side == "reference" else g.vertices
        rows = verts.reshape(g.ny + 1, g.nx + 1, 2)
        path = QPainterPath()
        for line in list(rows) + list(rows.transpose(1, 0, 2)):
            path.addPolygon(QPolygonF([QPointF(float(x), float(y)) for x, y in line]))
        folds = QPainterPath()
        if self.view.side == "reference":
            for c in warp.folded_cells:
                q = warp.quads[c]
                folds.addPolygon(QPolygonF([QPointF(float(x), float(y)) for x, y in q]))
                folds.closeSubpath()
        self._path, self._folds, self._cache_key = path, folds, key
        return True

    def paint(self, painter: QPainter, option: QStyleOptionGraphicsItem | None, widget: QWidget | None = None) -> None:
        if not self.view.options.show_mesh or not self._build():
            return
        pen = QPen(QColor(255, 255, 255, 150), 1)
        pen.setCosmetic(True)
        painter.setPen(pen)
        painter.setBrush(Qt.BrushStyle.NoBrush)
        painter.drawPath(self._path)
        if not self._folds.isEmpty():
            painter.setPen(Qt.PenStyle.NoPen)
            painter.setBrush(QColor(255, 0, 0, 110))
            painter.drawPath(self._folds)
