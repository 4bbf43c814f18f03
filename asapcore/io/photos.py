"""Reading and writing photographs, keeping what a photographer cares about.

Read: JPEG, PNG, TIFF and PNM (PPM/PGM/PBM), 8 or 16 bits per channel, grey, RGB or RGBA.
Written: PNG, JPEG and TIFF (:mod:`asapcore.io.formats` is the list).  Pixels are always
upright (EXIF orientation applied) and in RGB(A) order, never OpenCV's BGR.

This module is the public face; each step is its own module:

==================  ============================================================================
``pixels``          :class:`Photo`, :class:`PhotoError`, orientation, 16 -> 8 bit
``headers``         size, ICC and EXIF from the header, by Pillow's lazy open (tifffile for TIFF)
``prechecks``       what Pillow cannot tell before decoding: file cut short, data too small for
                    the declared pixels (header bombs), a PNG eXIf after the image data
``decode``          the pixels, by OpenCV / tifffile / Pillow (which decodes what, and why)
``metadata``        EXIF and ICC carried from file to file (Pillow)
``encode``          :func:`write_image`
``atomic``          :func:`atomic_write`
==================  ============================================================================

A photo whose header declares more than ``max_pixels`` (200 MP) is refused before anything is
decoded.  Every failure is a :class:`PhotoError` whose message is one sentence naming the file.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from . import decode as _decode
from .atomic import atomic_write, is_read_only
from .encode import write_image
from .formats import READ_FORMATS, WRITE_SUFFIXES
from .headers import DEFAULT_MAX_PIXELS, check_size, image_size, read_header
from .metadata import tiff_exif
from .pixels import Photo, PhotoError, apply_orientation, quoted, to_uint8
from .prechecks import check_data_holds_pixels

__all__ = [
    "Photo",
    "PhotoError",
    "read_image",
    "image_size",
    "write_image",
    "apply_orientation",
    "to_uint8",
    "atomic_write",
    "is_read_only",
    "READ_FORMATS",
    "WRITE_SUFFIXES",
    "DEFAULT_MAX_PIXELS",
]


def read_image(path: os.PathLike | str, max_pixels: int = DEFAULT_MAX_PIXELS) -> Photo:
    """Read a photo upright, in RGB(A) order, with its ICC profile and EXIF.

    Parameters
    ----------
    path : JPEG, PNG, TIFF or PNM file (recognised by content, not by name).
    max_pixels : photos whose header declares more pixels are refused before decoding.

    Returns
    -------
    Photo with pixels of shape (H, W), (H, W, 3) or (H, W, 4), uint8 or uint16.

    Raises
    ------
    PhotoError : missing, too large, truncated, damaged, or not a supported photo.
    """
    path = Path(path)
    header = read_header(path)
    check_size(header, path, max_pixels)
    if header.data_bytes is not None and header.raw_bytes is not None:
        check_data_holds_pixels(header.data_bytes, header.raw_bytes, header.width, header.height, path)
    pixels = _decode.decode(path, header)  # upright, checked against the header
    exif = tiff_exif(path) if header.format == "tiff" else header.exif
    if pixels.dtype not in (np.uint8, np.uint16):
        raise PhotoError(f"The photo {quoted(path)} has {pixels.dtype} samples; only 8 and 16-bit are supported.", path)
    depth = 8 if pixels.dtype == np.uint8 else 16
    return Photo(pixels, path, header.icc_profile, exif, depth, header.orientation)
