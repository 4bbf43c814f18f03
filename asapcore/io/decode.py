"""Decoding pixels: which library decodes what, and why.

========  ===================================================================================
JPEG      ``cv2.imdecode(IMREAD_UNCHANGED)``: it reports truncation (returns None) and needs
          three bytes a pixel; Pillow's decoder needs four and refuses images above 179 MP,
          below our limit.  IMREAD_UNCHANGED ignores the EXIF orientation; we apply it.
PNG, PNM  ``cv2.imdecode(IMREAD_UNCHANGED)``: it keeps 16-bit RGB(A), which Pillow silently
          reduces to 8 bits.
TIFF      ``tifffile`` when it can decode the compression without ``imagecodecs`` (none,
          Deflate, ...): exact for every layout and orientation.  Otherwise (LZW, JPEG,
          PackBits, ...) OpenCV, on a copy of the bytes whose orientation tag reads 1 (``cv2``
          fails on orientations 5-8 and applies others itself), except 8-bit TIFFs with
          alpha, which ``cv2`` premultiplies: those go to Pillow, which is exact for them.
========  ===================================================================================

Every decoder is handed a file whose header has been read and checked
(:mod:`asapcore.io.headers`, :mod:`asapcore.io.prechecks`); its pixels are checked against that
header and turned upright.
"""
from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import tifffile
from PIL import Image, TiffImagePlugin

from .headers import TIFF_ERRORS, Header, TiffLayout, first_line
from .metadata import ORIENTATION
from .pixels import PhotoError, apply_orientation, normalise_channels, quoted, swap_rb, to_uint8
from .prechecks import damaged

__all__ = ["decode", "capture_library_messages"]

_STDERR_LOCK = threading.Lock()

#: Whether decoding points file descriptor 2 at a scratch file to catch libpng/libjpeg's own
#: lines.  fd 2 belongs to the whole process, so a program whose other threads print (the
#: GUI: Qt, its workers, its messages) turns this off; there a library line may reach the
#: terminal, and the PhotoError still says the file is damaged.
capture_library_messages = True


@contextlib.contextmanager
def _c_stderr_captured() -> Iterator[list[str]]:
    """Capture what C libraries (libpng, libjpeg) print on file descriptor 2 meanwhile.

    They report damage there ("libpng error: Not enough image data") besides failing; the
    message belongs in the PhotoError, not on the user's terminal.  Yields a list that
    receives the captured text.
    """
    out: list[str] = []
    if not capture_library_messages:
        yield out
        return
    with _STDERR_LOCK, tempfile.TemporaryFile() as sink:
        try:
            sys.stderr.flush()
            saved = os.dup(2)
        except (OSError, ValueError):
            yield out
            return
        os.dup2(sink.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            out.append(sink.read(4096).decode("utf-8", "replace"))


def _cv2_decode(buffer: np.ndarray, path: Path) -> np.ndarray:
    with _c_stderr_captured() as said:
        try:
            pixels = cv2.imdecode(buffer, cv2.IMREAD_UNCHANGED)
        except cv2.error:
            pixels = None
    if pixels is None:
        lines = [ln.strip() for ln in "".join(said).splitlines() if ln.strip()]
        raise damaged(path, lines[0][:120] if lines else "")
    return normalise_channels(swap_rb(pixels), path)


def _read_buffer(path: Path) -> np.ndarray:
    try:
        return np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise PhotoError(f"Cannot read the photo {quoted(path)}: {exc.strerror or exc}.", path) from None


def _decode_with_cv2(path: Path, header: Header) -> np.ndarray:
    pixels = _cv2_decode(_read_buffer(path), path)
    return _orient(pixels, header, path)


def _orient(stored: np.ndarray, header: Header, path: Path) -> np.ndarray:
    """Check decoded pixels against the header, then turn them upright."""
    if stored.shape[:2] != (header.height, header.width):
        raise damaged(path, f"decoded {stored.shape[1]} x {stored.shape[0]}, header says {header.width} x {header.height}")
    return apply_orientation(stored, header.orientation)


def _decode_tiff(path: Path, header: Header) -> np.ndarray:
    """Upright pixels of a TIFF's first image, from the most exact reader available for it."""
    layout = header.tiff
    assert layout is not None
    if layout.sample_format != 1 or layout.bits not in (1, 8, 16):
        kind = {2: "signed ", 3: "floating-point "}.get(layout.sample_format, "")
        raise PhotoError(
            f"The TIFF {quoted(path)} uses {layout.bits}-bit {kind}samples; only 8 and 16-bit photos are supported.",
            path,
        )
    simple = layout.photometric in (0, 1, 2, 3)  # white/black-is-zero grey, RGB, palette
    if layout.natively_decodable and simple:
        return _orient(_decode_tiff_tifffile(path, layout), header, path)
    has_alpha = layout.samples in (2, 4)
    if layout.bits <= 8 and has_alpha:
        return _decode_tiff_pillow(path, header)  # cv2 would premultiply the colour by alpha
    if layout.bits == 16 and layout.photometric not in (1, 2):
        raise PhotoError(
            f"The TIFF {quoted(path)} stores 16-bit samples in a colour space other than grey or RGB, "
            "which is not supported.",
            path,
        )
    return _orient(_decode_tiff_cv2(path, layout), header, path)


def _decode_tiff_tifffile(path: Path, layout: TiffLayout) -> np.ndarray:
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages.first
            data = page.asarray()
            axes = page.axes
            colormap = page.colormap
    except TIFF_ERRORS as exc:
        raise damaged(path, first_line(exc)) from None
    if axes.startswith("S") and data.ndim == 3:
        data = np.moveaxis(data, 0, -1)  # planar configuration "separate"
    elif axes not in ("YX", "YXS"):
        raise PhotoError(f"The TIFF {quoted(path)} holds a {axes} image stack, not a single photo.", path)
    if data.dtype == bool:
        data = data.astype(np.uint8) * 255
    if layout.photometric == 0:  # white is zero
        data = np.iinfo(data.dtype).max - data
    elif layout.photometric == 3:
        if colormap is None:
            raise damaged(path, "palette image without colour map")
        rgb16 = np.asarray(colormap, dtype=np.uint16).T[data]
        data = to_uint8(rgb16) if layout.bits <= 8 else rgb16
    return normalise_channels(data, path)



def _decode_tiff_cv2(path: Path, layout: TiffLayout) -> np.ndarray:
    buffer = _read_buffer(path)
    if layout.orientation_offset is not None:
        # cv2 cannot read orientations 5-8 of a TIFF (and applies some others itself): hand it
        # an upright-declared copy and apply the orientation ourselves, as for every format.
        k = layout.orientation_offset
        one = (1).to_bytes(2, "little") if layout.byteorder == "<" else (1).to_bytes(2, "big")
        buffer[k : k + 2] = np.frombuffer(one, dtype=np.uint8)
    return _cv2_decode(buffer, path)


def _decode_tiff_pillow(path: Path, header: Header) -> np.ndarray:
    """8-bit TIFFs with alpha in codecs tifffile lacks.  Returns upright pixels."""
    try:
        with open(path, "rb") as f, warnings.catch_warnings():
            # Our own size limit has been applied; Pillow's stricter bomb check (a warning
            # above 89 MP, an error above 179 MP) would refuse photos we accept.  Its other
            # warnings are about odd tags it skips: real damage still raises an error.
            # (catch_warnings is process-wide before Python 3.14; this path is rare.)
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            warnings.simplefilter("ignore", UserWarning)
            im = TiffImagePlugin.TiffImageFile(f)
            had_orientation = ORIENTATION in im.tag_v2
            im.load()
            # Pillow applies the orientation while loading a TIFF, and then drops the tag.
            oriented = had_orientation and ORIENTATION not in im.tag_v2
            if im.mode in ("L", "RGB", "RGBA"):
                data = np.asarray(im)
            elif im.mode in ("LA", "La", "PA", "RGBa") or (im.mode == "P" and "transparency" in im.info):
                data = np.asarray(im.convert("RGBA"))
            else:
                data = np.asarray(im.convert("RGB"))
    except Image.DecompressionBombError:
        raise PhotoError(
            f"The TIFF {quoted(path)} is too large for the reader of its compression with transparency; "
            "save it uncompressed or with ZIP compression.",
            path,
        ) from None
    except TIFF_ERRORS as exc:
        raise damaged(path, first_line(exc)) from None
    data = normalise_channels(np.array(data), path)
    if oriented or header.orientation == 1:
        if data.shape[:2] != header.upright_size[::-1]:
            raise damaged(path, "unexpected decoded size")
        return data
    return _orient(data, header, path)



def decode(path: Path, header: Header) -> np.ndarray:
    """Upright RGB(A) pixels of the photo whose checked header is ``header``."""
    if header.format == "tiff":
        return _decode_tiff(path, header)
    return _decode_with_cv2(path, header)  # JPEG, PNG, PNM
