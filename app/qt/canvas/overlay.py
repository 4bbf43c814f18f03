"""The warped moving photo over the reference, drawn per comparison mode."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import QRectF
from PySide6.QtGui import QImage, QPainter
from PySide6.QtWidgets import QStyleOptionGraphicsItem, QWidget

from ...model.solving import SolveResult
from .drawing import array_to_qimage
from .model_item import ModelItem

if TYPE_CHECKING:
    from .photo_view import PhotoView

__all__ = ["OverlayItem"]


class OverlayItem(ModelItem):
    """The latest good preview of the warped moving photo (blend, difference, flicker, swipe,
    normalised difference, edges, checker)."""

    def __init__(self, view: PhotoView):
        super().__init__(view)
        self._flicker_on = True
        #: the request id of the result last painted (the view reports it after each paint)
        self.drawn_request_id = -1
        self._derived_key: tuple[int, str] | None = None
        self._derived_image: QImage | None = None

    def _derived(self, result: SolveResult, mode: str) -> QImage | None:
        """The normalised-difference or edge picture of ``result``'s overlay (made once per result)."""
        key = (result.request_id, mode)
        if self._derived_key == key:
            return self._derived_image
        ref = self.view.model.photos.get("reference")
        ov = result.overlay
        if ref is None or ov is None:
            return None
        import cv2

        from asapcore.rendering.visual_diff import edge_overlay, luminance_difference

        h, w = ov.shape[:2]
        reference = ref.display if ref.display.shape[:2] == (h, w) else cv2.resize(ref.display, (w, h),
                                                                                 interpolation=cv2.INTER_AREA)
        mask = ov[..., 3] > 0
        warped = np.ascontiguousarray(ov[..., 2::-1])  # BGRA premultiplied: RGB where covered
        pic = luminance_difference(reference, warped, mask) if mode == "normalised" else edge_overlay(reference, warped, mask)
        self._derived_key, self._derived_image = key, array_to_qimage(pic)
        return self._derived_image

    @property
    def flicker_on(self) -> bool:
        return self._flicker_on

    @flicker_on.setter
    def flicker_on(self, value: bool) -> None:
        if value != self._flicker_on:
            self._flicker_on = value
            self.update()  # the item is cached at screen resolution: redraw it

    def paint(self, painter: QPainter, option: QStyleOptionGraphicsItem | None, widget: QWidget | None = None) -> None:
        result: SolveResult | None = self.view.model.good_result
        opts = self.view.options
        if result is None or result.image is None or not opts.show_overlay:
            return
        img: QImage = result.image
        s = result.overlay_scale
        target = QRectF(-0.5, -0.5, img.width() / s, img.height() / s)
        source = QRectF(0, 0, img.width(), img.height())
        mode = opts.mode
        painter.save()
        if mode == "blend":
            painter.setOpacity(opts.opacity)
            painter.drawImage(target, img, source)
        elif mode == "difference":
            painter.setCompositionMode(QPainter.CompositionMode.CompositionMode_Difference)
            painter.drawImage(target, img, source)
        elif mode == "flicker":
            if self.flicker_on:
                painter.drawImage(target, img, source)
        elif mode == "swipe":
            x = self.view.swipe_x()
            painter.setClipRect(QRectF(target.left(), target.top(), x - target.left(), target.height()))
            painter.drawImage(target, img, source)
        elif mode in ("normalised", "edges"):
            picture = self._derived(result, mode)
            if picture is not None:
                painter.drawImage(target, picture, source)
        elif mode == "checker":
            self._paint_checkerboard(painter, option, img, target, s)
        painter.restore()
        self.drawn_request_id = result.request_id

    def _paint_checkerboard(self, painter: QPainter, option: QStyleOptionGraphicsItem | None, img: QImage,
                            target: QRectF, s: float) -> None:
        """Every other square of the checker, only those in the exposed area."""
        side = self.view.checker_side()
        exposed = option.exposedRect if option is not None else target
        area = exposed.intersected(target)
        i0, i1 = int(math.floor((area.left() + 0.5) / side)), int(math.ceil((area.right() + 0.5) / side))
        j0, j1 = int(math.floor((area.top() + 0.5) / side)), int(math.ceil((area.bottom() + 0.5) / side))
        for j in range(j0, j1):
            for i in range(i0, i1):
                if (i + j) % 2:
                    continue
                sq = QRectF(i * side - 0.5, j * side - 0.5, side, side).intersected(target)
                if sq.isEmpty():
                    continue
                src = QRectF((sq.left() + 0.5) * s, (sq.top() + 0.5) * s, sq.width() * s, sq.height() * s)
                painter.drawImage(sq, img, src)
