"""Reading photos for the screen and finding straight line segments in them (no Qt).

Decoding goes through :func:`asapcore.io.photos.read_image`; this module only derives the
8-bit RGB copy shown on screen and the detected segments used for Ctrl-snapping.
"""
from __future__ import annotations

import numpy as np

from . import core
from .model import LoadedPhoto

__all__ = ["load_photo", "display_copy", "detect_segments"]

#: line detection runs on a copy of at most this many pixels
DETECT_PIXELS = 1_500_000
#: the live overlay reads a copy of the moving photo of at most this many pixels
PREVIEW_SOURCE_PIXELS = 2_000_000


def display_copy(pixels: np.ndarray) -> np.ndarray:
    """An (h, w, 3) uint8 RGB, read-only, of an RGB(A)/grey uint8/uint16 image."""
    a = np.asarray(pixels)
    if a.dtype == np.uint16:
        a = core.photo_io.to_uint8(a)
    elif a.dtype != np.uint8:
        hi = float(np.nanmax(a)) if a.size else 1.0
        a = np.clip(np.asarray(a, dtype=float) * (255.0 / (hi or 1.0)), 0, 255).astype(np.uint8)
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)
    elif a.shape[2] == 1:
        a = np.repeat(a, 3, axis=2)
    elif a.shape[2] == 4:
        a = a[:, :, :3]
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def load_photo(path: str, with_bgra: bool = True) -> LoadedPhoto:
    """Read ``path`` (raises the core's PhotoError with a plain-words message)."""
    import cv2

    photo = core.read_image(path)
    display = display_copy(photo.pixels)
    bgra, factor = None, 1.0
    if with_bgra:
        h, w = display.shape[:2]
        small = display
        if w * h > PREVIEW_SOURCE_PIXELS:
            sw = max(1, round(w * np.sqrt(PREVIEW_SOURCE_PIXELS / (w * h))))
            factor = sw / w
            small = cv2.resize(display, (sw, max(1, round(h * factor))), interpolation=cv2.INTER_AREA)
        bgra = cv2.cvtColor(small, cv2.COLOR_RGB2BGRA)
        bgra.setflags(write=False)
    return LoadedPhoto(str(path), photo, display, bgra, factor)


def detect_segments(display: np.ndarray, min_length: float = 20.0, cancelled=None) -> np.ndarray:
    """Straight segments in an RGB image: ndarray of shape (n, 4), rows ``x0, y0, x1, y1`` in pixels.

    Uses OpenCV's Fast Line Detector (ximgproc) when present, else the LSD detector, on a copy of
    at most :data:`DETECT_PIXELS` pixels; the result is in full-resolution coordinates.
    """
    import cv2

    grey = cv2.cvtColor(np.ascontiguousarray(display), cv2.COLOR_RGB2GRAY)
    h, w = grey.shape
    scale = min(1.0, float(np.sqrt(DETECT_PIXELS / (w * h))))
    if scale < 1.0:
        grey = cv2.resize(grey, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    if cancelled is not None and cancelled():
        return np.zeros((0, 4))
    lines = None
    if hasattr(cv2, "ximgproc") and hasattr(cv2.ximgproc, "createFastLineDetector"):
        fld = cv2.ximgproc.createFastLineDetector(length_threshold=max(6, int(min_length * scale)))
        lines = fld.detect(grey)
    else:
        lsd = cv2.createLineSegmentDetector()
        lines = lsd.detect(grey)[0]
    if lines is None:
        return np.zeros((0, 4))
    seg = np.asarray(lines, dtype=float).reshape(-1, 4)  # (N, 4) in OpenCV 5, (N, 1, 4) in 4.x
    # pixel centres sit at integers in both copies: small i <-> full (i + 0.5) / scale - 0.5
    seg = (seg + 0.5) / scale - 0.5
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return seg[length >= min_length]
