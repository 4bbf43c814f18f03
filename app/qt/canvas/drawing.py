"""What every canvas item draws with: the pairs' colours and kind marks, photos as QImages,
the photo's scene rectangle."""
from __future__ import annotations

import zlib
from typing import Protocol

import numpy as np
from PySide6.QtCore import QRectF
from PySide6.QtGui import QColor, QImage

__all__ = ["PALETTE", "KIND_MARK", "pair_colour", "array_to_qimage", "photo_rect"]

PALETTE = [
    "#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4", "#f032e6", "#bfef45",
    "#fabed4", "#469990", "#ffe119", "#9a6324", "#800000", "#aaffc3", "#808000", "#000075",
]
#: the mark drawn after a line pair's number, per kind (none for the default, flexible)
KIND_MARK = {"flexible": "", "linear": "L", "vertical": "V", "horizontal": "H", "angle": "\u2220", "on-line": "\u2194"}


class _Sized(Protocol):
    @property
    def width(self) -> int: ...

    @property
    def height(self) -> int: ...


def pair_colour(pair_id: object) -> QColor:
    """The colour of a pair, the same in both views, the pair list and every run."""
    if isinstance(pair_id, int):
        return QColor(PALETTE[(pair_id - 1) % len(PALETTE)])
    return QColor(PALETTE[zlib.crc32(str(pair_id).encode()) % len(PALETTE)])  # stable between runs


def array_to_qimage(arr: np.ndarray) -> QImage:
    """A deep-copied QImage of an (h, w) grey, (h, w, 3) RGB or (h, w, 4) RGBA uint8 array
    (the copy owns its pixels: the array may go)."""
    a = np.ascontiguousarray(arr)
    if a.ndim == 2:
        fmt = QImage.Format.Format_Grayscale8
    else:
        fmt = QImage.Format.Format_RGBA8888 if a.shape[2] == 4 else QImage.Format.Format_RGB888
    return QImage(a.data, a.shape[1], a.shape[0], a.strides[0], fmt).copy()


def photo_rect(photo: _Sized) -> QRectF:
    """The scene rectangle a photo covers (pixel centres at integers)."""
    return QRectF(-0.5, -0.5, photo.width, photo.height)
