"""What a photo file says about itself, read without decoding a pixel.

Every file is recognised by its first bytes, never by its name.  Then its header is read by a
well-kept library rather than by hand: Pillow's lazy open (its format plugins, which parse
JPEG markers, PNG chunks and PNM tokens and check the PNG chunk checksums) gives the size, the
ICC profile (``info["icc_profile"]``) and the EXIF block (``info["exif"]``); ``tifffile``
gives a TIFF's size, tags and decoding plan.  The plugins are called directly rather than
through ``Image.open``, whose decompression-bomb check (89 MP warning, 179 MP error) is
stricter than Rephoto's own 200 MP limit (:func:`check_size`).

What Pillow's lazy open cannot say (the file's end, whether the data can hold the pixels, an
eXIf chunk after the image data) is :mod:`asapcore.io.prechecks`.
"""
from __future__ import annotations

import os
import struct
import warnings
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import tifffile
from PIL import Image, ImageFile, JpegImagePlugin, PngImagePlugin, PpmImagePlugin

from .formats import read_format_names
from .metadata import ICC_TAG, MAX_METADATA_BYTES, ORIENTATION, orientation_from_exif
from .pixels import PhotoError, quoted
from .prechecks import check_pnm_length, damaged, png_data, truncated

__all__ = ["Header", "TiffLayout", "sniff", "open_photo", "read_header", "image_size", "check_size",
           "TIFF_ERRORS", "first_line", "DEFAULT_MAX_PIXELS"]

DEFAULT_MAX_PIXELS = 200_000_000

# Pillow stops inflating an iCCP chunk at 1 MB (its text-chunk cap) and then refuses the whole
# file; printer and camera profiles can be larger.  Its documented knob, raised to the bound this
# module holds every metadata block to.
PngImagePlugin.MAX_TEXT_CHUNK = max(PngImagePlugin.MAX_TEXT_CHUNK, MAX_METADATA_BYTES)


@dataclass(frozen=True)
class TiffLayout:
    compression: int
    predictor: int
    photometric: int
    samples: int
    bits: int
    sample_format: int
    byteorder: str
    orientation_offset: int | None  # file offset of the orientation value, for patching
    natively_decodable: bool


@dataclass(frozen=True)
class Header:
    """What the file says about itself, read without decoding a pixel."""

    format: str
    width: int  # as stored, before orientation
    height: int
    orientation: int = 1
    icc_profile: bytes | None = None
    exif: bytes | None = None
    tiff: TiffLayout | None = field(default=None, repr=False)
    data_bytes: int | None = None  # PNG: compressed pixel data (IDAT) in the file
    raw_bytes: int | None = None  # PNG: what the declared pixels take unpacked

    @property
    def upright_size(self) -> tuple[int, int]:
        if self.orientation >= 5:
            return self.height, self.width
        return self.width, self.height


def sniff(head: bytes) -> str | None:
    """The format of a file from its first bytes (at least 16), or None."""
    if head.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return "tiff"
    if len(head) >= 3 and head[0:1] == b"P" and head[1:2] in b"123456" and head[2:3] in b" \t\r\n#":
        return "pnm"
    return None


def open_photo(path: Path) -> BinaryIO:
    """Open a photo for reading, turning the usual failures into one-line PhotoErrors."""
    try:
        # never open a FIFO or a device: open() blocks on the one, reads forever from the other
        from ..limits import check_regular_file

        check_regular_file(path)
        # A small buffer: the header walks seek over the pixel data, which need not be read.
        return open(path, "rb", buffering=1024)
    except FileNotFoundError:
        folder = path.parent if str(path.parent) not in ("", ".") else Path.cwd()
        raise PhotoError(f"Cannot find the photo {quoted(path)} in {folder}.", path) from None
    except IsADirectoryError:
        raise PhotoError(f"{quoted(path)} is a folder, not a photo.", path) from None
    except PermissionError:
        raise PhotoError(f"No permission to read the photo {quoted(path)}.", path) from None
    except OSError as exc:
        raise PhotoError(f"Cannot read the photo {quoted(path)}: {exc.strerror or exc}.", path) from None
    except ValueError:  # a name with a NUL or a lone surrogate, which no file system takes
        raise PhotoError(f"{quoted(path)} is not a valid file name.", path) from None



#: Pillow's format plugins, opened lazily (header only)
_PLUGINS: dict[str, Callable[[BinaryIO], ImageFile.ImageFile]] = {"jpeg": JpegImagePlugin.JpegImageFile, "png": PngImagePlugin.PngImageFile,
                                                                 "pnm": PpmImagePlugin.PpmImageFile}
#: what Pillow raises on a damaged header
_PILLOW_ERRORS = (SyntaxError, OSError, ValueError, EOFError, struct.error, zlib.error, IndexError, KeyError,
                  TypeError, Image.DecompressionBombError)


def _pillow_header(f: BinaryIO, path: Path, kind: str) -> Header:
    """Size, ICC profile and EXIF from Pillow's lazy open; the pre-decode checks on top."""
    f.seek(0)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Pillow's notes on odd chunks; real damage raises
            im = _PLUGINS[kind](f)
            width, height = im.size
            info = dict(im.info)
            tile = im.tile[0] if im.tile else None
    except _PILLOW_ERRORS as exc:
        text = first_line(exc)
        if isinstance(exc, EOFError) or "truncated" in text.lower() or "EOF" in text:
            raise truncated(path) from None
        if text == "not identified by this driver":
            text = "no image size before the image data"
        elif text.startswith("Decompressed data too large"):
            text = f"a compressed metadata chunk inflates to more than {MAX_METADATA_BYTES >> 20} MB"
        raise damaged(path, text[:120]) from None
    icc = info.get("icc_profile") or None
    exif = info.get("exif") if kind in ("jpeg", "png") else None
    if exif is not None and not exif.startswith(b"Exif\x00\x00"):
        exif = b"Exif\x00\x00" + exif
    data_bytes = raw_bytes = None
    if kind == "png":
        walk = png_data(f, path)
        data_bytes, raw_bytes = walk.data_bytes, walk.raw_bytes
        exif = exif or walk.late_exif
    elif kind == "pnm" and tile is not None:
        f.seek(0)
        magic = f.read(2)
        args = tile.args
        maxval = args[1] if isinstance(args, tuple) else (65535 if "16" in str(args) else 255)
        check_pnm_length(f, path, magic, width, height, int(tile.offset), maxval > 255)
    return Header(kind, width, height, orientation_from_exif(exif), icc, exif,
                  data_bytes=data_bytes, raw_bytes=raw_bytes)


def _tiff_header(path: Path) -> Header:
    """Size, orientation, ICC and decoding plan of a TIFF's first image, via tifffile."""
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages.first
            size = os.path.getsize(path)
            width, height = int(page.imagewidth), int(page.imagelength)
            tags = page.tags
            orientation_tag = tags.get(ORIENTATION)
            orientation = _first_int(orientation_tag.value, 1) if orientation_tag is not None else 1
            if orientation_tag is not None and (
                not 1 <= orientation <= 8 or orientation_tag.count != 1 or orientation_tag.dtype != 3
            ):
                orientation_tag = None  # damaged: neither trusted nor patched
                orientation = 1
            icc_tag = tags.get(ICC_TAG)
            icc = bytes(icc_tag.value) if icc_tag is not None and icc_tag.value else None
            ends = [int(o) + int(c) for o, c in zip(page.dataoffsets, page.databytecounts)]
            if ends and max(ends) > size:
                raise truncated(path)
            if ends and not any(page.databytecounts):
                raise truncated(path)
            layout = TiffLayout(
                compression=int(page.compression),
                predictor=int(page.predictor),
                photometric=int(page.photometric),
                samples=int(page.samplesperpixel),
                bits=int(page.bitspersample),
                sample_format=int(page.sampleformat),
                byteorder=tif.byteorder,
                orientation_offset=int(orientation_tag.valueoffset) if orientation_tag is not None else None,
                natively_decodable=_tifffile_decodes(page),
            )
    except PhotoError:
        raise
    except TIFF_ERRORS as exc:
        raise damaged(path, first_line(exc)) from None
    if width < 1 or height < 1:
        raise damaged(path, "zero image size")
    return Header("tiff", width, height, orientation, icc, None, layout)


#: what tifffile (and Pillow's TIFF plugin) raise on damaged files
TIFF_ERRORS = (
    tifffile.TiffFileError,
    ValueError,
    TypeError,
    KeyError,
    IndexError,
    struct.error,
    zlib.error,
    OSError,
    EOFError,
    SyntaxError,
)


def first_line(exc: BaseException) -> str:
    text = str(exc)
    return text.splitlines()[0] if text else type(exc).__name__


def _first_int(value, default: int) -> int:
    """An integer tag value, also when a damaged file makes it a tuple; else ``default``."""
    if isinstance(value, (tuple, list)):
        value = value[0] if len(value) else default
    try:
        return int(value)
    except (TypeError, ValueError):
        return default


def _tifffile_decodes(page) -> bool:
    """Whether tifffile can decode this page by itself (without the imagecodecs package)."""
    try:
        tifffile.TIFF.DECOMPRESSORS[page.compression]
        if page.predictor not in (0, 1):
            tifffile.TIFF.UNPREDICTORS[page.predictor]
    except KeyError:
        return False
    return True



def read_header(path: Path) -> Header:
    """The header of the photo at ``path``.

    Raises
    ------
    PhotoError : missing, not a regular file, empty, not a photo, truncated or damaged.
    """
    with open_photo(path) as f:
        head = f.read(16)
        kind = sniff(head)
        if kind is None:
            if not head:
                raise PhotoError(f"The photo {quoted(path)} is empty (0 bytes).", path)
            raise PhotoError(f"{quoted(path)} is not a {read_format_names().replace('PNM', 'PPM')} photo.", path)
        if kind != "tiff":
            return _pillow_header(f, path, kind)
    return _tiff_header(path)


def image_size(path: os.PathLike | str) -> tuple[int, int]:
    """``(width, height)`` of the photo as it will be shown (after EXIF orientation).

    Reads only the header: no pixel is decoded, whatever the image size.

    Raises
    ------
    PhotoError : missing, unreadable or non-image file.
    """
    return read_header(Path(path)).upright_size


def check_size(header: Header, path: Path, max_pixels: int) -> None:
    """Refuse a photo whose header declares more than ``max_pixels`` pixels."""
    count = header.width * header.height
    if count > max_pixels:
        w, h = header.upright_size
        raise PhotoError(
            f"The photo {quoted(path)} is {w} x {h} pixels ({count / 1e6:.0f} megapixels), more than the "
            f"{max_pixels / 1e6:.0f} megapixels that can be opened; reduce it first.",
            path,
        )
