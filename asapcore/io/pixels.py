"""A decoded photo as a value, and the pixel operations every reader and writer shares.

:class:`Photo` holds upright RGB(A) pixels of 8 or 16 bits with the metadata of its file;
:class:`PhotoError` is the one error type of photo reading and writing, its message one
sentence naming the file.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import RephotoError

__all__ = ["Photo", "PhotoError", "apply_orientation", "to_uint8", "swap_rb", "normalise_channels", "quoted"]


class PhotoError(RephotoError):
    """A photo cannot be read or written; the message names the file.

    Attributes
    ----------
    path : Path or None, the file concerned.
    """

    def __init__(self, message: str, path: os.PathLike | str | None = None):
        super().__init__(message)
        self.path = Path(path) if path is not None else None


@dataclass(frozen=True, eq=False)
class Photo:
    """A decoded photo, upright, with the metadata of its file.

    Attributes
    ----------
    pixels : ndarray of shape (H, W) or (H, W, C), C in {3, 4}; uint8 or uint16; RGB(A) order.
        Read-only (a view; copy it to edit).
    path : Path the photo was read from (or None).
    icc_profile : bytes or None, the embedded ICC colour profile.
    exif : bytes or None, the EXIF block as a JPEG APP1 payload (starts with ``b"Exif\\0\\0"``).
        It still holds the file's original orientation tag.  None when the file has none, or
        (TIFF only) when its tags cannot be parsed.
    bit_depth : 8 or 16, bits per channel of ``pixels``.
    orientation : the EXIF orientation (1-8) that was applied to make the pixels upright.
    """

    pixels: np.ndarray
    path: Path | None = None
    icc_profile: bytes | None = None
    exif: bytes | None = None
    bit_depth: int = 8
    orientation: int = 1

    def __post_init__(self) -> None:
        px = np.asarray(self.pixels)
        if px.dtype not in (np.uint8, np.uint16):
            raise ValueError(f"pixels must be uint8 or uint16, got {px.dtype}")
        if not (px.ndim == 2 or (px.ndim == 3 and px.shape[2] in (3, 4))):
            raise ValueError(f"pixels must have shape (H, W), (H, W, 3) or (H, W, 4), got {px.shape}")
        depth = 8 if px.dtype == np.uint8 else 16
        if self.bit_depth != depth:
            raise ValueError(f"bit_depth {self.bit_depth} does not match pixels of type {px.dtype}")
        view = px.view()
        view.setflags(write=False)  # a view, so the caller's own array stays writable
        object.__setattr__(self, "pixels", view)
        if self.path is not None:
            object.__setattr__(self, "path", Path(self.path))

    @property
    def width(self) -> int:
        return int(self.pixels.shape[1])

    @property
    def height(self) -> int:
        return int(self.pixels.shape[0])

    @property
    def channels(self) -> int:
        return 1 if self.pixels.ndim == 2 else int(self.pixels.shape[2])

    @property
    def has_alpha(self) -> bool:
        return self.channels == 4


# --- small helpers ---------------------------------------------------------------------------



def quoted(path: Path) -> str:
    """The file's name as messages show it: ``'name.png'``."""
    return f"'{path.name or path}'"


def apply_orientation(pixels: np.ndarray, orientation: int) -> np.ndarray:
    """Turn pixels stored with EXIF ``orientation`` (1-8) upright.

    Parameters
    ----------
    pixels : ndarray of shape (H, W) or (H, W, C).
    orientation : 1 upright, 2 mirrored, 3 upside down, 4 flipped, 5 transposed,
        6 needs a quarter turn clockwise, 7 transversed, 8 needs a quarter turn counter-clockwise.

    Returns
    -------
    ndarray, C-contiguous; shape (W, H, ...) for orientations 5-8.
    """
    ops = {
        1: lambda a: a,
        2: lambda a: a[:, ::-1],
        3: lambda a: a[::-1, ::-1],
        4: lambda a: a[::-1],
        5: lambda a: a.swapaxes(0, 1),
        6: lambda a: np.rot90(a, -1),
        7: lambda a: np.rot90(a, -1)[::-1],
        8: lambda a: np.rot90(a, 1),
    }
    if orientation not in ops:
        raise ValueError(f"EXIF orientation must be 1-8, got {orientation!r}")
    return np.ascontiguousarray(ops[orientation](pixels))


def to_uint8(pixels: np.ndarray) -> np.ndarray:
    """8-bit copy of 8- or 16-bit pixels: ``v8 = round(v16 / 257)``.

    257 maps 0-255 onto 0-65535 exactly (``v * 257``), so 8-bit data that was widened comes
    back unchanged and white stays white.
    """
    px = np.asarray(pixels)
    if px.dtype == np.uint8:
        return px.copy()
    if px.dtype != np.uint16:
        raise ValueError(f"expected uint8 or uint16 pixels, got {px.dtype}")
    return ((px.astype(np.uint32) + 128) // 257).astype(np.uint8)


def swap_rb(pixels: np.ndarray) -> np.ndarray:
    """RGB(A) <-> BGR(A); grey unchanged.  Always returns a new contiguous array."""
    if pixels.ndim == 3 and pixels.shape[2] in (3, 4):
        order = [2, 1, 0, 3][: pixels.shape[2]]
        return np.ascontiguousarray(pixels[..., order])
    return np.ascontiguousarray(pixels)


def normalise_channels(data: np.ndarray, path: Path) -> np.ndarray:
    """(H, W), (H, W, 3) or (H, W, 4); grey with alpha becomes RGBA."""
    if data.ndim == 3 and data.shape[2] == 1:
        data = data[..., 0]
    if data.ndim == 3 and data.shape[2] == 2:
        data = np.concatenate([data[..., :1]] * 3 + [data[..., 1:]], axis=2)
    if not (data.ndim == 2 or (data.ndim == 3 and data.shape[2] in (3, 4))):
        channels = data.shape[2] if data.ndim == 3 else data.ndim
        raise PhotoError(
            f"The photo {quoted(path)} has {channels} channels; only grey, RGB and RGBA are supported.", path
        )
    return np.ascontiguousarray(data)
