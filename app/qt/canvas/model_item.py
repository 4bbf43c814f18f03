"""The base of the canvas items that paint what the session model holds."""
from __future__ import annotations

from typing import TYPE_CHECKING

from PySide6.QtCore import QRectF
from PySide6.QtWidgets import QGraphicsItem

if TYPE_CHECKING:
    from .photo_view import PhotoView

__all__ = ["ModelItem"]


class ModelItem(QGraphicsItem):
    """An item that paints from its view's model; its bounds are the photo plus a margin
    (set by the view whenever pairs or the warp reach further)."""

    def __init__(self, view: PhotoView):
        super().__init__()
        self.view = view
        self._rect = QRectF(0, 0, 1, 1)

    def set_bounds(self, rect: QRectF) -> None:
        if rect != self._rect:
            self.prepareGeometryChange()
            self._rect = QRectF(rect)

    def boundingRect(self) -> QRectF:
        return self._rect
