"""Where the live overlay's pixels lie: the part of the reference a view shows, at its own scale.

The live overlay used to be rendered over the whole reference photo at a fixed pixel budget
(a 788 x 522 demo: 0.41 MP, shown at 0.64x, so 60% of the work was thrown away by the painter;
a 24 MP photo at 1:1: a 0.2x picture blown up 5x).  An :class:`OverlayFrame` is instead a raster
over the reference frame whose pixels are the view's device pixels: the visible part of the
photo, snapped outward to whole device pixels, at the view's zoom.  Rendering into it costs what
the screen shows, zooming in renders finer, and the painter draws it 1:1 (a blit, no scaling).

Rendering a frame whose corner is not the photo's is rendering the same warp followed by a
translation (:func:`shifted`), so the core's renderer is used as it is.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from asapcore import Warp
from asapcore.methods.transform import Transform

__all__ = ["OverlayFrame", "whole_photo", "view_frame", "shifted", "photo_in_frame", "preview_scale", "PREVIEW_PIXELS"]

#: pixel budget of the live overlay
PREVIEW_PIXELS = 1_000_000


def preview_scale(width: int, height: int, pixels: int = PREVIEW_PIXELS) -> float:
    """Scale factor (at most 1) that brings a width x height frame to about ``pixels`` pixels."""
    return min(1.0, math.sqrt(pixels / max(1, width * height)))


@dataclass(frozen=True)
class OverlayFrame:
    """A raster over the reference frame.

    Pixel ``(i, j)`` covers ``[x0 + i / scale, x0 + (i + 1) / scale] x [y0 + j / scale, ...]``
    of the reference frame (whose pixel centres are at integers: the photo spans ``-0.5 ..
    w - 0.5``), so it shows the point ``(x0 + (i + 0.5) / scale, y0 + (j + 0.5) / scale)``.

    Attributes
    ----------
    x0, y0 : reference-frame position of the raster's top-left corner.
    width, height : the raster's size in pixels.
    scale : raster pixels per reference pixel.
    """

    x0: float
    y0: float
    width: int
    height: int
    scale: float

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width), as the renderer's ``out_shape``."""
        return self.height, self.width

    @property
    def rect(self) -> tuple[float, float, float, float]:
        """(x, y, width, height) of the raster in reference-frame coordinates."""
        return self.x0, self.y0, self.width / self.scale, self.height / self.scale

    @property
    def shift(self) -> tuple[float, float]:
        """The translation that takes the renderer's frame to this one (see :func:`shifted`).

        The renderer's output pixel ``i`` shows ``(i + 0.5) / scale - 0.5``; this raster's shows
        ``x0 + (i + 0.5) / scale``: the same after moving every reference point by ``-(x0 + 0.5)``.
        """
        return self.x0 + 0.5, self.y0 + 0.5


def whole_photo(reference_size: tuple[int, int], pixels: int = PREVIEW_PIXELS) -> OverlayFrame:
    """The whole reference photo within ``pixels`` (the frame without a view)."""
    w, h = reference_size
    s = preview_scale(w, h, pixels)
    return OverlayFrame(-0.5, -0.5, max(1, round(w * s)), max(1, round(h * s)), s)


def view_frame(reference_size: tuple[int, int], zoom: float, offset: tuple[float, float],
               viewport: tuple[int, int], pixels: int = PREVIEW_PIXELS) -> OverlayFrame | None:
    """The frame of the photo's visible part in a view, one pixel per device pixel.

    Parameters
    ----------
    reference_size : (width, height) of the reference photo.
    zoom : device pixels per reference pixel.
    offset : device position of the reference point (0, 0): a reference point ``p`` is shown
        at device ``zoom * p + offset``.
    viewport : (width, height) of the view in device pixels.
    pixels : budget; a larger visible area is rendered coarser (and scaled by the painter).

    Returns
    -------
    The frame, or None when no part of the photo is in view.
    """
    w, h = reference_size
    if not (zoom > 0 and math.isfinite(zoom)):
        return None
    ox, oy = offset
    # the photo's device rectangle, clipped to the viewport, snapped outward to device pixels
    u0 = max(0, math.floor(zoom * -0.5 + ox + 1e-9))
    v0 = max(0, math.floor(zoom * -0.5 + oy + 1e-9))
    u1 = min(int(viewport[0]), math.ceil(zoom * (w - 0.5) + ox - 1e-9))
    v1 = min(int(viewport[1]), math.ceil(zoom * (h - 0.5) + oy - 1e-9))
    if u1 <= u0 or v1 <= v0:
        return None
    x0, y0 = (u0 - ox) / zoom, (v0 - oy) / zoom
    width, height = u1 - u0, v1 - v0
    scale = zoom
    if width * height > pixels:  # too many device pixels: the same area, coarser
        f = math.sqrt(pixels / (width * height))
        scale = zoom * f
        width, height = max(1, math.ceil(width * f)), max(1, math.ceil(height * f))
    return OverlayFrame(x0, y0, width, height, scale)


class _ShiftedTransform(Transform):
    """``t`` followed by the translation ``-shift`` of the reference frame."""

    def __init__(self, t: Transform, shift: np.ndarray, grid_warp: Warp | None):
        super().__init__(method=t.method, params=t.params, residuals=t.residuals, conflicts=t.conflicts,
                         solve_time_ms=t.solve_time_ms, info=t.info)
        self.t = t
        self.shift = shift
        self.grid_warp = grid_warp
        self.image_size = t.image_size

    def _forward(self, p):
        return self.t(p) - self.shift

    def _inverse(self, q):
        return self.t.inverse(q + self.shift)

    @property
    def folded_cells(self):
        return self.t.folded_cells


def shifted(warp, shift: tuple[float, float]):
    """``warp`` (a Warp or a transform of :mod:`asapcore.methods`) with the reference frame moved
    by ``-shift``: rendering it at ``scale`` into ``frame.shape`` gives the raster of ``frame``
    when ``shift = frame.shift``."""
    if shift == (0.0, 0.0):
        return warp
    d = np.asarray(shift, dtype=float)
    if isinstance(warp, Warp):
        return Warp(warp.grid, warp.vertices - d)
    inner = getattr(warp, "grid_warp", None)
    return _ShiftedTransform(warp, d, None if inner is None else shifted(inner, shift))


def photo_in_frame(display: np.ndarray, photo_size: tuple[int, int], frame: OverlayFrame) -> np.ndarray:
    """The photo whose display copy is ``display`` (a possibly shrunk copy of a
    ``photo_size`` photo), resampled onto ``frame``'s pixels: (frame.height, frame.width[, c]).

    For the comparison pictures drawn from the overlay (normalised difference, edges), which
    need the reference at the overlay's pixels.  A raster much coarser than the display copy
    is first shrunk by area, so it is not aliased.
    """
    import cv2

    f = display.shape[1] / max(1, photo_size[0])  # display pixels per photo pixel
    step = f / frame.scale  # display pixels per raster pixel
    src = display
    if step > 1.5:  # shrink by area first (bilinear sampling alone would alias)
        k = step
        src = cv2.resize(display, (max(1, round(display.shape[1] / k)), max(1, round(display.shape[0] / k))),
                         interpolation=cv2.INTER_AREA)
        f = f * src.shape[1] / display.shape[1]
        step = f / frame.scale
    # raster pixel i shows photo point x0 + (i + 0.5) / scale, at source pixel (x + 0.5) f - 0.5
    m = np.array([[step, 0.0, (frame.x0 + 0.5 / frame.scale + 0.5) * f - 0.5],
                  [0.0, step, (frame.y0 + 0.5 / frame.scale + 0.5) * f - 0.5]])
    return cv2.warpAffine(src, m, (frame.width, frame.height), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)
