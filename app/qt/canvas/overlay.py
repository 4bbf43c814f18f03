"""The warped moving photo over the reference, drawn per comparison mode.

The overlay is rendered for the view's own pixels (:mod:`app.model.overlay_frame`): the item
says which frame the view shows (:meth:`OverlayItem.frame`), asks the window for a render when
the view shows the photo at a scale or place the overlay on screen was not made for (a zoom, a
pan, a resize), and draws an overlay made for the current view as a plain blit.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from PySide6.QtCore import QPoint, QRectF, Qt, QTimer
from PySide6.QtGui import QImage, QPainter, QPainterPath, QTransform
from PySide6.QtWidgets import QStyleOptionGraphicsItem, QWidget

from ...model.overlay_frame import PREVIEW_PIXELS, OverlayFrame, photo_in_frame, view_frame
from ...model.solving import SolveResult
from .drawing import array_to_qimage
from .model_item import ModelItem

if TYPE_CHECKING:
    from .photo_view import PhotoView

__all__ = ["OverlayItem", "draw_image"]


def _area(result: SolveResult) -> float:
    _, _, w, h = result.overlay_rect
    return w * h


def draw_image(painter: QPainter, target: QRectF, img: QImage) -> bool:
    """Draw ``img`` over ``target`` (item coordinates); returns True when it was a plain blit.

    An image made for the device pixels it lands on (its size is the target's device size, at
    whole-pixel positions) is drawn without a transform: Qt then copies rows instead of
    resampling every pixel through the view's scale.
    """
    # the world transform, not the device one: the latter also holds where the viewport sits in
    # the window's backing store, which resetTransform() keeps (drawing there doubled it)
    t = painter.worldTransform()
    if t.type().value <= QTransform.TransformationType.TxScale.value and painter.device() is not None \
            and painter.device().devicePixelRatioF() == 1.0:
        dev = t.mapRect(target)
        x, y = round(dev.left()), round(dev.top())
        if (abs(dev.width() - img.width()) < 1e-3 and abs(dev.height() - img.height()) < 1e-3
                and abs(dev.left() - x) < 1e-3 and abs(dev.top() - y) < 1e-3):
            painter.save()
            painter.resetTransform()
            painter.drawImage(QPoint(x, y), img)
            painter.restore()
            return True
    painter.drawImage(target, img, QRectF(0, 0, img.width(), img.height()))
    return False


class OverlayItem(ModelItem):
    """The latest good preview of the warped moving photo (blend, difference, flicker, swipe,
    normalised difference, edges, checker)."""

    def __init__(self, view: PhotoView):
        super().__init__(view)
        self._flicker_on = True
        #: the request id of the result last painted (the view reports it after each paint)
        self.drawn_request_id = -1
        #: whether the last paint drew the overlay as a plain blit (made for the view's pixels)
        self.blitted = False
        self._derived_key: tuple[int, str] | None = None
        self._derived_image: QImage | None = None
        #: pixel budget of a frame (a larger visible area is rendered coarser)
        self.pixels = PREVIEW_PIXELS
        #: called from the event loop when the view wants another frame than the overlay on
        #: screen was rendered for (the window asks the worker for one)
        self.frame_changed: Callable[[], object] | None = None
        self._asked: OverlayFrame | None = None
        self._backdrop: SolveResult | None = None  # see _backdrop_for

    def frame(self) -> OverlayFrame | None:
        """The frame of the view as it is now: the visible part of the reference photo, one
        pixel per device pixel (None: no photo, or no part of it in view)."""
        ref = self.view.model.photos.get("reference")
        if ref is None:
            return None
        vp = self.view.viewport()
        t = self.view.viewportTransform()
        if t.type().value > QTransform.TransformationType.TxScale.value or not math.isclose(t.m11(), t.m22()):
            return None
        dpr = vp.devicePixelRatioF()
        return view_frame((ref.width, ref.height), t.m11() * dpr, (t.dx() * dpr, t.dy() * dpr),
                          (round(vp.width() * dpr), round(vp.height() * dpr)), self.pixels)

    def _check_frame(self, result: SolveResult) -> None:
        """Ask for a render when the view wants another frame than ``result``'s (once per frame)."""
        want = self.frame()
        if want is None or want == result.frame or want == self._asked or self.frame_changed is None:
            return
        self._asked = want
        QTimer.singleShot(0, self.view, self.frame_changed)  # not from inside a paint; dropped with the view

    def _derived(self, result: SolveResult, mode: str) -> QImage | None:
        """The normalised-difference or edge picture of ``result``'s overlay (made once per result)."""
        key = (result.request_id, mode)
        if self._derived_key == key:
            return self._derived_image
        ref = self.view.model.photos.get("reference")
        ov = result.overlay
        if ref is None or ov is None:
            return None
        from asapcore.rendering.visual_diff import edge_overlay, luminance_difference

        h, w = ov.shape[:2]
        x, y, fw, _ = result.overlay_rect
        frame = result.frame if result.frame is not None else OverlayFrame(x, y, w, h, w / fw)
        reference = photo_in_frame(ref.display, (ref.width, ref.height), frame)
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
        self._check_frame(result)
        back = self._backdrop_for(result)
        if back is not None and opts.mode not in ("normalised", "edges"):
            # a zoom out or a pan shows more of the photo than the overlay was rendered for:
            # until the new render lands, the rest comes from a larger render of the same warp
            outside = QPainterPath()
            outside.addRect(QRectF(*back.overlay_rect))
            inside = QPainterPath()
            inside.addRect(QRectF(*result.overlay_rect))
            painter.save()
            painter.setClipPath(outside.subtracted(inside))
            self._draw(painter, option, back)
            painter.restore()
        self.blitted = self._draw(painter, option, result)
        self.drawn_request_id = result.request_id

    def _backdrop_for(self, result: SolveResult) -> SolveResult | None:
        """The largest render of ``result``'s warp painted so far, when it is not ``result``."""
        back = self._backdrop
        if back is None or back.warp is not result.warp or _area(result) >= _area(back):
            self._backdrop = back = result
        return None if back is result else back

    def _draw(self, painter: QPainter, option: QStyleOptionGraphicsItem | None, result: SolveResult) -> bool:
        """Draw ``result``'s overlay in the view's comparison mode; True when it was a plain blit."""
        opts = self.view.options
        img: QImage = result.image
        target = QRectF(*result.overlay_rect)
        mode = opts.mode
        blit = False
        painter.save()
        if mode == "blend":
            painter.setOpacity(opts.opacity)
            blit = draw_image(painter, target, img)
        elif mode == "difference":
            painter.setCompositionMode(QPainter.CompositionMode.CompositionMode_Difference)
            blit = draw_image(painter, target, img)
        elif mode == "flicker":
            if self.flicker_on:
                blit = draw_image(painter, target, img)
        elif mode == "swipe":
            x = self.view.swipe_x()
            painter.setClipRect(QRectF(target.left(), target.top(), x - target.left(), target.height()),
                                Qt.ClipOperation.IntersectClip)
            blit = draw_image(painter, target, img)
        elif mode in ("normalised", "edges"):
            picture = self._derived(result, mode)
            if picture is not None:
                blit = draw_image(painter, target, picture)
        elif mode == "checker":
            self._paint_checkerboard(painter, option, img, target, img.width() / target.width())
        painter.restore()
        return blit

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
                src = QRectF((sq.left() - target.left()) * s, (sq.top() - target.top()) * s, sq.width() * s,
                             sq.height() * s)
                painter.drawImage(sq, img, src)
