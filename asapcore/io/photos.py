"""Reading and writing photographs, keeping what a photographer cares about.

Read: JPEG, PNG, TIFF and PNM (PPM/PGM/PBM), 8 or 16 bits per channel, grey, RGB or RGBA.
Written: PNG, JPEG and TIFF.  Pixels are always upright (EXIF orientation applied) and in
RGB(A) order, never OpenCV's BGR.

Which library decodes what, and why
-----------------------------------
Every file is recognised by its first bytes, never by its name, and its header is parsed here
(PNG chunks, JPEG markers, PNM tokens) or by ``tifffile`` (TIFF) *before* any pixel is decoded,
so that an oversized image is refused before it costs memory and a truncated PNG is spotted at
once.  Then:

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

Metadata
--------
``Photo.icc_profile`` is the embedded ICC profile (JPEG APP2, PNG iCCP, TIFF tag 34675).
``Photo.exif`` is the EXIF block in the form of a JPEG APP1 payload (``b"Exif\\0\\0"`` then a
TIFF structure), whatever the source format; for a TIFF it is rebuilt from the descriptive
first-IFD tags and the Exif and GPS sub-IFDs.  On writing, the orientation is set to 1 (the
pixels are already upright), the EXIF pixel dimensions are updated, and the EXIF thumbnail
(IFD1) is dropped because it would show the original, not the output.  XMP is not carried.

Every failure is a :class:`PhotoError` whose message is one sentence naming the file.
"""
from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
import struct
import sys
import tempfile
import threading
import warnings
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import BinaryIO

import cv2
import numpy as np
import tifffile
from PIL import Image, TiffImagePlugin

from ..errors import RephotoError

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
]

#: formats :func:`read_image` understands, recognised by content
READ_FORMATS = ("jpeg", "png", "tiff", "pnm")
#: file name endings :func:`write_image` understands, and the format each selects
WRITE_SUFFIXES = {".png": "png", ".jpg": "jpeg", ".jpeg": "jpeg", ".tif": "tiff", ".tiff": "tiff"}

DEFAULT_MAX_PIXELS = 200_000_000

_ORIENTATION = 0x0112
_EXIF_IFD = 0x8769
_GPS_IFD = 0x8825
_PIXEL_X_DIMENSION = 0xA002
_PIXEL_Y_DIMENSION = 0xA003
#: first-IFD EXIF tags that describe the photo rather than the layout of its pixel data
_DESCRIPTIVE_TAGS = (
    0x010E,  # ImageDescription
    0x010F,  # Make
    0x0110,  # Model
    0x0131,  # Software
    0x0132,  # DateTime
    0x013B,  # Artist
    0x8298,  # Copyright
)
_RESOLUTION_TAGS = (0x011A, 0x011B, 0x0128)  # XResolution, YResolution, ResolutionUnit
_ICC_TAG = 34675
#: metadata blocks bigger than this are damage, not metadata (guards zlib and reads)
_MAX_METADATA_BYTES = 64 * 1024 * 1024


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


def _name(path: Path) -> str:
    return f"'{path.name or path}'"


def _orientation_from_exif(exif: bytes | None) -> int:
    """The orientation tag (1-8) of an EXIF block; 1 when absent, invalid or unreadable."""
    if not exif:
        return 1
    try:
        value = Image.Exif()
        value.load(exif)
        orientation = int(value.get(_ORIENTATION, 1))
    except Exception:  # noqa: BLE001 - Pillow raises many types on damaged EXIF; it is only metadata
        return 1
    return orientation if 1 <= orientation <= 8 else 1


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


def _swap_rb(pixels: np.ndarray) -> np.ndarray:
    """RGB(A) <-> BGR(A); grey unchanged.  Always returns a new contiguous array."""
    if pixels.ndim == 3 and pixels.shape[2] in (3, 4):
        order = [2, 1, 0, 3][: pixels.shape[2]]
        return np.ascontiguousarray(pixels[..., order])
    return np.ascontiguousarray(pixels)


# --- headers ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class _TiffLayout:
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
class _Header:
    """What the file says about itself, read without decoding a pixel."""

    format: str
    width: int  # as stored, before orientation
    height: int
    orientation: int = 1
    icc_profile: bytes | None = None
    exif: bytes | None = None
    channels: int | None = None
    tiff: _TiffLayout | None = field(default=None, repr=False)
    data_bytes: int | None = None  # PNG: compressed pixel data (IDAT) in the file
    raw_bytes: int | None = None  # PNG: what the declared pixels take unpacked

    @property
    def upright_size(self) -> tuple[int, int]:
        if self.orientation >= 5:
            return self.height, self.width
        return self.width, self.height


def _sniff(head: bytes) -> str | None:
    if head.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if head[:4] in (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"):
        return "tiff"
    if len(head) >= 3 and head[0:1] == b"P" and head[1:2] in b"123456" and head[2:3] in b" \t\r\n#":
        return "pnm"
    return None


def _open(path: Path) -> BinaryIO:
    """Open a photo for reading, turning the usual failures into one-line PhotoErrors."""
    try:
        # never open a FIFO or a device: open() blocks on the one, reads forever from the other
        from ..limits import check_regular_file

        check_regular_file(path)
        # A small buffer: the header walks seek over the pixel data, which need not be read.
        return open(path, "rb", buffering=1024)
    except FileNotFoundError:
        folder = path.parent if str(path.parent) not in ("", ".") else Path.cwd()
        raise PhotoError(f"Cannot find the photo {_name(path)} in {folder}.", path) from None
    except IsADirectoryError:
        raise PhotoError(f"{_name(path)} is a folder, not a photo.", path) from None
    except PermissionError:
        raise PhotoError(f"No permission to read the photo {_name(path)}.", path) from None
    except OSError as exc:
        raise PhotoError(f"Cannot read the photo {_name(path)}: {exc.strerror or exc}.", path) from None
    except ValueError:  # a name with a NUL or a lone surrogate, which no file system takes
        raise PhotoError(f"{_name(path)} is not a valid file name.", path) from None


def _truncated(path: Path) -> PhotoError:
    return PhotoError(f"The photo {_name(path)} is truncated or damaged (the file ends too early).", path)


def _damaged(path: Path, detail: str = "") -> PhotoError:
    extra = f" ({detail})" if detail else ""
    return PhotoError(f"The photo {_name(path)} is damaged and cannot be read{extra}.", path)


def _read_exact(f: BinaryIO, n: int, path: Path) -> bytes:
    data = f.read(n)
    if len(data) != n:
        raise _truncated(path)
    return data


def _png_header(f: BinaryIO, path: Path) -> _Header:
    """Walk the PNG chunks (seeking over pixel data) for size, ICC profile and EXIF.

    The walk goes on to IEND, so a file cut short is found here, before decoding, and an
    eXIf chunk placed after the image data is still seen.
    """
    f.seek(8)
    width = height = None
    channels = None
    icc = exif = None
    first = True
    idat = 0
    bits = 0
    while True:
        head = f.read(8)
        if len(head) < 8:
            raise _truncated(path)
        length, kind = struct.unpack(">I4s", head)
        if length > 0x7FFFFFFF:
            raise _damaged(path, "impossible chunk length")
        if first and kind != b"IHDR":
            raise _damaged(path, "no IHDR header")
        first = False
        if kind in (b"IHDR", b"iCCP", b"eXIf"):
            if length > _MAX_METADATA_BYTES:
                raise _damaged(path, f"{kind.decode()} chunk of {length} bytes")
            data = _read_exact(f, length, path)
            crc = struct.unpack(">I", _read_exact(f, 4, path))[0]
            if zlib.crc32(kind + data) != crc:
                raise _damaged(path, f"bad checksum in the {kind.decode()} chunk")
            if kind == b"IHDR":
                if length != 13:
                    raise _damaged(path, "bad IHDR header")
                width, height, depth, colour = struct.unpack(">IIBB", data[:10])
                channels = {0: 1, 2: 3, 3: 3, 4: 4, 6: 4}.get(colour)
                bits = depth * {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}.get(colour, 1)
            elif kind == b"iCCP" and icc is None:
                icc = _png_icc(data)
            elif kind == b"eXIf" and exif is None:
                exif = b"Exif\x00\x00" + data
        else:
            f.seek(length + 4, os.SEEK_CUR)  # data and CRC; a seek past the end shows as a short read
            if kind == b"IDAT":
                idat += length
        if kind == b"IEND":
            break
    if not width or not height:
        raise _damaged(path, "zero image size")
    return _Header("png", width, height, _orientation_from_exif(exif), icc, exif, channels,
                   data_bytes=idat, raw_bytes=height * (1 + (width * bits + 7) // 8))


def _png_icc(data: bytes) -> bytes | None:
    """The profile of an iCCP chunk (name, NUL, method 0, zlib stream); None when unreadable."""
    sep = data.find(b"\x00")
    if sep < 0 or sep + 2 > len(data) or data[sep + 1] != 0:
        return None
    try:
        inflater = zlib.decompressobj()
        profile = inflater.decompress(data[sep + 2 :], _MAX_METADATA_BYTES)
    except zlib.error:
        return None
    return profile or None


_SOF_MARKERS = frozenset(range(0xC0, 0xD0)) - {0xC4, 0xC8, 0xCC}


def _jpeg_header(f: BinaryIO, path: Path) -> _Header:
    """Walk the JPEG markers up to the frame header for size, EXIF (APP1) and ICC (APP2)."""
    f.seek(2)
    exif = None
    icc_parts: dict[int, bytes] = {}
    while True:
        byte = _read_exact(f, 1, path)
        if byte != b"\xff":
            raise _damaged(path, "marker expected")
        marker = _read_exact(f, 1, path)[0]
        while marker == 0xFF:  # fill bytes
            marker = _read_exact(f, 1, path)[0]
        if marker == 0x01 or 0xD0 <= marker <= 0xD8:
            continue  # markers without a length
        if marker in (0xD9, 0xDA):
            raise _damaged(path, "no frame header before the image data")
        length = struct.unpack(">H", _read_exact(f, 2, path))[0]
        if length < 2:
            raise _damaged(path, "bad segment length")
        payload = _read_exact(f, length - 2, path)
        if marker == 0xE1 and payload.startswith(b"Exif\x00\x00") and exif is None:
            exif = payload
        elif marker == 0xE2 and payload.startswith(b"ICC_PROFILE\x00") and len(payload) >= 14:
            icc_parts.setdefault(payload[12], payload[14:])
        elif marker in _SOF_MARKERS:
            if len(payload) < 6:
                raise _damaged(path, "short frame header")
            height, width, components = struct.unpack(">HHB", payload[1:6])
            if height == 0 or width == 0:
                raise PhotoError(
                    f"The photo {_name(path)} declares its height after the image data, which is not supported.", path
                )
            icc = b"".join(icc_parts[k] for k in sorted(icc_parts)) or None
            channels = 1 if components == 1 else 3
            return _Header("jpeg", width, height, _orientation_from_exif(exif), icc, exif, channels)


def _pnm_header(f: BinaryIO, path: Path) -> _Header:
    """Parse the PNM text header; check that binary files hold all their samples."""
    f.seek(0)
    raw = f.read(1024)
    kind = raw[1:2]
    tokens: list[int] = []
    needed = 2 if kind in b"14" else 3
    pos = 2
    while len(tokens) < needed:
        while pos < len(raw) and raw[pos : pos + 1] in b" \t\r\n":
            pos += 1
        if pos < len(raw) and raw[pos : pos + 1] == b"#":
            end = raw.find(b"\n", pos)
            pos = len(raw) if end < 0 else end + 1
            continue
        start = pos
        while pos < len(raw) and raw[pos : pos + 1].isdigit():
            pos += 1
        if pos == start:
            raise _damaged(path, "bad PNM header")
        tokens.append(int(raw[start:pos]))
    width, height = tokens[0], tokens[1]
    maxval = tokens[2] if needed == 3 else 1
    if width < 1 or height < 1 or not 1 <= maxval <= 65535:
        raise _damaged(path, "bad PNM header")
    channels = 3 if kind in b"36" else 1
    if kind in b"456":
        data_start = pos + 1  # exactly one whitespace byte ends the header
        if kind == b"4":
            expected = (width + 7) // 8 * height
        else:
            expected = width * height * channels * (2 if maxval > 255 else 1)
        size = f.seek(0, os.SEEK_END)
        if size < data_start + expected:
            raise _truncated(path)
    return _Header("pnm", width, height, 1, None, None, channels)


def _tiff_header(path: Path) -> _Header:
    """Size, orientation, ICC and decoding plan of a TIFF's first image, via tifffile."""
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages.first
            size = os.path.getsize(path)
            width, height = int(page.imagewidth), int(page.imagelength)
            tags = page.tags
            orientation_tag = tags.get(_ORIENTATION)
            orientation = _first_int(orientation_tag.value, 1) if orientation_tag is not None else 1
            if orientation_tag is not None and (
                not 1 <= orientation <= 8 or orientation_tag.count != 1 or orientation_tag.dtype != 3
            ):
                orientation_tag = None  # damaged: neither trusted nor patched
                orientation = 1
            icc_tag = tags.get(_ICC_TAG)
            icc = bytes(icc_tag.value) if icc_tag is not None and icc_tag.value else None
            ends = [int(o) + int(c) for o, c in zip(page.dataoffsets, page.databytecounts)]
            if ends and max(ends) > size:
                raise _truncated(path)
            if ends and not any(page.databytecounts):
                raise _truncated(path)
            layout = _TiffLayout(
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
    except _TIFF_ERRORS as exc:
        raise _damaged(path, _first_line(exc)) from None
    if width < 1 or height < 1:
        raise _damaged(path, "zero image size")
    return _Header("tiff", width, height, orientation, icc, None, None, layout)


#: what tifffile (and Pillow's TIFF plugin) raise on damaged files
_TIFF_ERRORS = (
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


def _first_line(exc: BaseException) -> str:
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


def _read_header(path: Path) -> _Header:
    with _open(path) as f:
        head = f.read(16)
        kind = _sniff(head)
        if kind is None:
            if not head:
                raise PhotoError(f"The photo {_name(path)} is empty (0 bytes).", path)
            raise PhotoError(f"{_name(path)} is not a JPEG, PNG, TIFF or PPM photo.", path)
        try:
            if kind == "png":
                return _png_header(f, path)
            if kind == "jpeg":
                return _jpeg_header(f, path)
            if kind == "pnm":
                return _pnm_header(f, path)
        except struct.error:
            raise _damaged(path) from None
    return _tiff_header(path)


def image_size(path: os.PathLike | str) -> tuple[int, int]:
    """``(width, height)`` of the photo as it will be shown (after EXIF orientation).

    Reads only the header: no pixel is decoded, whatever the image size.

    Raises
    ------
    PhotoError : missing, unreadable or non-image file.
    """
    return _read_header(Path(path)).upright_size


# --- decoding --------------------------------------------------------------------------------


_STDERR_LOCK = threading.Lock()

#: Whether decoding points file descriptor 2 at a scratch file to catch libpng/libjpeg's own
#: lines.  fd 2 belongs to the whole process, so a program whose other threads print (the
#: GUI: Qt, its workers, its messages) turns this off; there a library line may reach the
#: terminal, and the PhotoError still says the file is damaged.
capture_library_messages = True


@contextlib.contextmanager
def _c_stderr_captured():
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
        raise _damaged(path, lines[0][:120] if lines else "")
    return _normalise_channels(_swap_rb(pixels), path)


def _read_buffer(path: Path) -> np.ndarray:
    try:
        return np.fromfile(path, dtype=np.uint8)
    except OSError as exc:
        raise PhotoError(f"Cannot read the photo {_name(path)}: {exc.strerror or exc}.", path) from None


def _decode_with_cv2(path: Path, header: _Header) -> np.ndarray:
    pixels = _cv2_decode(_read_buffer(path), path)
    return _orient(pixels, header, path)


def _orient(stored: np.ndarray, header: _Header, path: Path) -> np.ndarray:
    """Check decoded pixels against the header, then turn them upright."""
    if stored.shape[:2] != (header.height, header.width):
        raise _damaged(path, f"decoded {stored.shape[1]} x {stored.shape[0]}, header says {header.width} x {header.height}")
    return apply_orientation(stored, header.orientation)


def _decode_tiff(path: Path, header: _Header) -> np.ndarray:
    """Upright pixels of a TIFF's first image, from the most exact reader available for it."""
    layout = header.tiff
    assert layout is not None
    if layout.sample_format != 1 or layout.bits not in (1, 8, 16):
        kind = {2: "signed ", 3: "floating-point "}.get(layout.sample_format, "")
        raise PhotoError(
            f"The TIFF {_name(path)} uses {layout.bits}-bit {kind}samples; only 8 and 16-bit photos are supported.",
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
            f"The TIFF {_name(path)} stores 16-bit samples in a colour space other than grey or RGB, "
            "which is not supported.",
            path,
        )
    return _orient(_decode_tiff_cv2(path, layout), header, path)


def _decode_tiff_tifffile(path: Path, layout: _TiffLayout) -> np.ndarray:
    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages.first
            data = page.asarray()
            axes = page.axes
            colormap = page.colormap
    except _TIFF_ERRORS as exc:
        raise _damaged(path, _first_line(exc)) from None
    if axes.startswith("S") and data.ndim == 3:
        data = np.moveaxis(data, 0, -1)  # planar configuration "separate"
    elif axes not in ("YX", "YXS"):
        raise PhotoError(f"The TIFF {_name(path)} holds a {axes} image stack, not a single photo.", path)
    if data.dtype == bool:
        data = data.astype(np.uint8) * 255
    if layout.photometric == 0:  # white is zero
        data = np.iinfo(data.dtype).max - data
    elif layout.photometric == 3:
        if colormap is None:
            raise _damaged(path, "palette image without colour map")
        rgb16 = np.asarray(colormap, dtype=np.uint16).T[data]
        data = to_uint8(rgb16) if layout.bits <= 8 else rgb16
    return _normalise_channels(data, path)


def _normalise_channels(data: np.ndarray, path: Path) -> np.ndarray:
    """(H, W), (H, W, 3) or (H, W, 4); grey with alpha becomes RGBA."""
    if data.ndim == 3 and data.shape[2] == 1:
        data = data[..., 0]
    if data.ndim == 3 and data.shape[2] == 2:
        data = np.concatenate([data[..., :1]] * 3 + [data[..., 1:]], axis=2)
    if not (data.ndim == 2 or (data.ndim == 3 and data.shape[2] in (3, 4))):
        channels = data.shape[2] if data.ndim == 3 else data.ndim
        raise PhotoError(
            f"The photo {_name(path)} has {channels} channels; only grey, RGB and RGBA are supported.", path
        )
    return np.ascontiguousarray(data)


def _decode_tiff_cv2(path: Path, layout: _TiffLayout) -> np.ndarray:
    buffer = _read_buffer(path)
    if layout.orientation_offset is not None:
        # cv2 cannot read orientations 5-8 of a TIFF (and applies some others itself): hand it
        # an upright-declared copy and apply the orientation ourselves, as for every format.
        order = "little" if layout.byteorder == "<" else "big"
        k = layout.orientation_offset
        buffer[k : k + 2] = np.frombuffer((1).to_bytes(2, order), dtype=np.uint8)
    return _cv2_decode(buffer, path)


def _decode_tiff_pillow(path: Path, header: _Header) -> np.ndarray:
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
            had_orientation = _ORIENTATION in im.tag_v2
            im.load()
            # Pillow applies the orientation while loading a TIFF, and then drops the tag.
            oriented = had_orientation and _ORIENTATION not in im.tag_v2
            if im.mode in ("L", "RGB", "RGBA"):
                data = np.asarray(im)
            elif im.mode in ("LA", "La", "PA", "RGBa") or (im.mode == "P" and "transparency" in im.info):
                data = np.asarray(im.convert("RGBA"))
            else:
                data = np.asarray(im.convert("RGB"))
    except Image.DecompressionBombError:
        raise PhotoError(
            f"The TIFF {_name(path)} is too large for the reader of its compression with transparency; "
            "save it uncompressed or with ZIP compression.",
            path,
        ) from None
    except _TIFF_ERRORS as exc:
        raise _damaged(path, _first_line(exc)) from None
    data = _normalise_channels(np.array(data), path)
    if oriented or header.orientation == 1:
        if data.shape[:2] != header.upright_size[::-1]:
            raise _damaged(path, "unexpected decoded size")
        return data
    return _orient(data, header, path)


def _tiff_exif(path: Path) -> bytes | None:
    """The EXIF of a TIFF as an APP1 payload: descriptive first-IFD tags and the sub-IFDs."""
    try:
        with open(path, "rb") as f:
            im = TiffImagePlugin.TiffImageFile(f)
            source = im.getexif()
            out = Image.Exif()
            for tag in (*_DESCRIPTIVE_TAGS, _ORIENTATION, *_RESOLUTION_TAGS):
                if tag in source:
                    out[tag] = source[tag]
            for tag in (_EXIF_IFD, _GPS_IFD):
                sub = source.get_ifd(tag)
                if sub:
                    out[tag] = dict(sub)
            if not len(out):
                return None
            return out.tobytes()
    except Exception:  # noqa: BLE001
        # Pillow raises many types (and warnings, when those are errors) on odd TIFF metadata.
        # The pixels still load; only the EXIF is lost, as the docstring of Photo.exif allows.
        return None


_DECODERS = {"jpeg": _decode_with_cv2, "png": _decode_with_cv2, "pnm": _decode_with_cv2, "tiff": _decode_tiff}


def _check_size(header: _Header, path: Path, max_pixels: int) -> None:
    count = header.width * header.height
    if count > max_pixels:
        w, h = header.upright_size
        raise PhotoError(
            f"The photo {_name(path)} is {w} x {h} pixels ({count / 1e6:.0f} megapixels), more than the "
            f"{max_pixels / 1e6:.0f} megapixels that can be opened; reduce it first.",
            path,
        )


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
    header = _read_header(path)
    _check_size(header, path, max_pixels)
    # deflate packs at most about 1032 bytes into one: fewer compressed bytes cannot hold the
    # declared pixels (a header bomb, or data lost); refused before the decoder allocates them
    if header.data_bytes is not None and header.data_bytes * 1032 + 1024 < header.raw_bytes:
        raise _damaged(path, f"{header.data_bytes} bytes of pixel data cannot hold the "
                             f"{header.width} x {header.height} pixels it declares")
    pixels = _DECODERS[header.format](path, header)  # upright, checked against the header
    exif = _tiff_exif(path) if header.format == "tiff" else header.exif
    depth = 8 if pixels.dtype == np.uint8 else 16
    if pixels.dtype not in (np.uint8, np.uint16):
        raise PhotoError(f"The photo {_name(path)} has {pixels.dtype} samples; only 8 and 16-bit are supported.", path)
    return Photo(pixels, path, header.icc_profile, exif, depth, header.orientation)


# --- writing ---------------------------------------------------------------------------------


def atomic_write(path: os.PathLike | str, write: Callable[[BinaryIO], None]) -> None:
    """Write a file so that it is either complete or untouched.

    ``write`` fills a temporary file in the same folder (opened ``w+b``); it is flushed,
    fsync'ed and renamed over ``path`` with :func:`os.replace`, which is atomic within one file
    system.  On any failure the temporary file is removed and ``path`` keeps its old content.
    An existing file's permissions are kept; a new one gets the usual ones (umask).

    Raises
    ------
    OSError, or whatever ``write`` raises.
    """
    target = Path(os.path.realpath(path))  # write through a symlink, do not replace it
    folder = target.parent
    if is_read_only(target):
        # os.replace would happily swap a read-only file; its owner marked it "keep".
        raise PermissionError(errno.EACCES, "the file is read-only", str(target))
    tmp = folder / f".{target.name}.{secrets.token_hex(4)}.tmp"
    # O_EXCL: never reuse someone else's file; mode 0o666 lets the umask decide, as for any
    # new file (tempfile would make it private).  Reopened by name because tifffile wants one.
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        with open(tmp, "r+b") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        try:
            os.chmod(tmp, stat.S_IMODE(os.stat(target).st_mode))
        except FileNotFoundError:
            pass
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_folder(folder)
    from .tempfiles import remove_stale_temps

    remove_stale_temps(target)  # left by saves that were killed half-way


def is_read_only(path: os.PathLike | str) -> bool:
    """True when ``path`` exists and nobody may write it (no write bit; root included)."""
    try:
        return not os.stat(path).st_mode & 0o222
    except OSError:
        return False


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable (POSIX); not possible, and not needed, on Windows."""
    if os.name != "posix":
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _same_file(a: Path, b: Path) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links, case-insensitive file systems
    except OSError:
        return False


def _check_pixels(pixels, fmt: str, path: Path) -> np.ndarray:
    px = np.asarray(pixels)
    if px.dtype not in (np.uint8, np.uint16):
        raise PhotoError(f"Cannot write {_name(path)}: pixels must be 8 or 16-bit, not {px.dtype}.", path)
    if px.ndim == 3 and px.shape[2] == 1:
        px = px[..., 0]
    if not (px.ndim == 2 or (px.ndim == 3 and px.shape[2] in (3, 4))) or px.shape[0] < 1 or px.shape[1] < 1:
        raise PhotoError(
            f"Cannot write {_name(path)}: pixels must be grey (H, W), RGB (H, W, 3) or RGBA (H, W, 4), "
            f"not {px.shape}.",
            path,
        )
    if fmt == "jpeg":
        if px.dtype == np.uint16:
            raise PhotoError(
                f"Cannot write {_name(path)}: JPEG holds only 8 bits per channel. Save as TIFF or PNG to keep "
                "16 bits, or convert with to_uint8() first.",
                path,
            )
        if px.ndim == 3 and px.shape[2] == 4:
            raise PhotoError(
                f"Cannot write {_name(path)}: JPEG cannot store transparency. Save as PNG or TIFF, or drop the "
                "alpha channel first.",
                path,
            )
    return np.ascontiguousarray(px)


def _output_exif(exif: bytes, width: int, height: int, path: Path) -> Image.Exif:
    """The EXIF to write: orientation 1, pixel dimensions of the output, no thumbnail."""
    try:
        out = Image.Exif()
        out.load(exif)
        out[_ORIENTATION] = 1
        sub = out.get_ifd(_EXIF_IFD)
        if _PIXEL_X_DIMENSION in sub:
            sub[_PIXEL_X_DIMENSION] = width
        if _PIXEL_Y_DIMENSION in sub:
            sub[_PIXEL_Y_DIMENSION] = height
        out.tobytes()  # fail here, before anything is written, if it cannot be encoded
    except Exception as exc:  # noqa: BLE001 - Pillow raises many types on damaged EXIF
        raise PhotoError(f"Cannot write {_name(path)}: the EXIF data to copy is damaged ({exc}).", path) from None
    return out


def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _write_png(f: BinaryIO, pixels: np.ndarray, icc: bytes | None, exif: Image.Exif | None, quality: int) -> None:
    ok, encoded = cv2.imencode(".png", _swap_rb(pixels))
    if not ok:
        raise OSError("the PNG encoder failed")
    data = encoded.tobytes()
    ihdr_end = 8 + 25  # signature, then IHDR: length, type, 13 bytes, CRC
    extra = b""
    if icc:
        # iCCP and eXIf must come before the image data; right after IHDR is always valid.
        extra += _png_chunk(b"iCCP", b"ICC Profile\x00\x00" + zlib.compress(icc))
    if exif is not None:
        extra += _png_chunk(b"eXIf", exif.tobytes()[6:])  # PNG stores the TIFF part only
    f.write(data[:ihdr_end])
    f.write(extra)
    f.write(data[ihdr_end:])


def _write_jpeg(f: BinaryIO, pixels: np.ndarray, icc: bytes | None, exif: Image.Exif | None, quality: int) -> None:
    im = Image.fromarray(pixels)
    # Full-resolution colour (4:4:4) at high quality, as photo editors do; 4:2:0 below 90.
    options = dict(quality=quality, subsampling=0 if quality >= 90 else 2, optimize=True)
    if icc:
        options["icc_profile"] = icc
    if exif is not None:
        options["exif"] = exif.tobytes()
    im.save(f, format="JPEG", **options)


def _write_tiff(f: BinaryIO, pixels: np.ndarray, icc: bytes | None, exif: Image.Exif | None, quality: int) -> None:
    kwargs: dict = dict(
        photometric="minisblack" if pixels.ndim == 2 else "rgb",
        compression="zlib",  # lossless; tifffile, Pillow, OpenCV and every editor read it
        metadata=None,  # no tifffile JSON description
        software=False,
        iccprofile=icc or None,
        extratags=[(_ORIENTATION, "H", 1, 1, True)],
    )
    if pixels.ndim == 3 and pixels.shape[2] == 4:
        kwargs["extrasamples"] = ["unassalpha"]
    if exif is not None and 0x011A in exif and 0x011B in exif:
        try:
            kwargs["resolution"] = (float(exif[0x011A]), float(exif[0x011B]))
            kwargs["resolutionunit"] = int(exif.get(0x0128, 2))
        except (TypeError, ValueError, ZeroDivisionError):
            pass
    tifffile.imwrite(f, pixels, **kwargs)
    if exif is not None:
        _append_tiff_exif(f, exif)


def _append_tiff_exif(f: BinaryIO, exif: Image.Exif) -> None:
    """Add the EXIF tags and sub-IFDs to a classic TIFF that tifffile has just written.

    tifffile will not write the Exif and GPS sub-IFDs.  So Pillow lays out an IFD holding them
    (and the descriptive tags) for a position at the end of the file, we append it, and write
    a new first IFD there: tifffile's entries merged with Pillow's, sorted by tag.  The old
    first IFD stays in the file, unreferenced.  A BigTIFF (over 4 GB) keeps tifffile's tags only.
    """
    f.seek(0)
    head = f.read(8)
    if head[:4] not in (b"II*\x00", b"MM\x00*"):
        return
    bo = "<" if head[:2] == b"II" else ">"
    ifd0 = struct.unpack(bo + "I", head[4:8])[0]
    f.seek(ifd0)
    count = struct.unpack(bo + "H", f.read(2))[0]
    raw = f.read(12 * count)
    next_ifd = f.read(4)
    entries = {struct.unpack(bo + "H", raw[12 * k : 12 * k + 2])[0]: raw[12 * k : 12 * k + 12] for k in range(count)}

    block = TiffImagePlugin.ImageFileDirectory_v2(ifh=head)
    for tag in _DESCRIPTIVE_TAGS:
        if tag in exif and tag not in entries:
            block[tag] = exif[tag]
    for tag in (_EXIF_IFD, _GPS_IFD):
        sub = exif.get_ifd(tag)
        if sub:
            block[tag] = dict(sub)
    if not len(block):
        return
    end = f.seek(0, os.SEEK_END)
    if end % 2:
        f.write(b"\x00")
        end += 1
    data = block.tobytes(end)
    f.write(data)
    added = struct.unpack(bo + "H", data[:2])[0]
    for k in range(added):
        entry = data[2 + 12 * k : 14 + 12 * k]
        entries.setdefault(struct.unpack(bo + "H", entry[:2])[0], entry)
    pos = f.tell()
    if pos % 2:
        f.write(b"\x00")
        pos += 1
    f.write(struct.pack(bo + "H", len(entries)) + b"".join(entries[t] for t in sorted(entries)) + next_ifd)
    f.seek(4)
    f.write(struct.pack(bo + "I", pos))
    f.seek(0, os.SEEK_END)


_ENCODERS = {"png": _write_png, "jpeg": _write_jpeg, "tiff": _write_tiff}


def write_image(
    path: os.PathLike | str,
    pixels: np.ndarray,
    *,
    quality: int = 95,
    icc_profile: bytes | None = None,
    exif: bytes | None = None,
    protected: Iterable[os.PathLike | str] = (),
) -> None:
    """Write upright RGB(A) pixels as PNG, JPEG or TIFF (chosen by the file name ending).

    Parameters
    ----------
    path : destination; ``.png``, ``.jpg``/``.jpeg`` or ``.tif``/``.tiff``.
    pixels : ndarray of shape (H, W), (H, W, 3) or (H, W, 4), uint8 or uint16, RGB(A) order.
        PNG and TIFF keep 8 or 16 bits and the channels as given.  JPEG takes 8-bit grey or
        RGB only: 16-bit or RGBA pixels are refused (convert with :func:`to_uint8`), so that no
        detail is lost without the caller deciding it.
    quality : JPEG quality 1-100 (ignored by PNG and TIFF, which are lossless; TIFF uses Deflate).
    icc_profile : ICC profile bytes to embed, e.g. ``photo.icc_profile``.
    exif : EXIF block (APP1 payload, e.g. ``photo.exif``); written with orientation 1.
    protected : paths never to overwrite (the input photos); refused even through a link.

    Raises
    ------
    PhotoError : protected path, unsupported format or pixels, or the write failed.  Writing is
        atomic: on failure an existing file at ``path`` is left as it was.
    """
    target = Path(path)
    fmt = WRITE_SUFFIXES.get(target.suffix.lower())
    if fmt is None:
        raise PhotoError(
            f"Cannot write {_name(target)}: use a name ending in .png, .jpg, .jpeg, .tif or .tiff.", target
        )
    for original in protected:
        if _same_file(target, Path(original)):
            raise PhotoError(
                f"Refusing to write {_name(target)}: it is one of the original photos; choose another name.", target
            )
    if not (isinstance(quality, (int, np.integer)) and 1 <= quality <= 100):
        raise PhotoError(f"Cannot write {_name(target)}: JPEG quality must be a whole number from 1 to 100.", target)
    px = _check_pixels(pixels, fmt, target)
    if icc_profile is not None and not isinstance(icc_profile, (bytes, bytearray)):
        raise PhotoError(f"Cannot write {_name(target)}: the ICC profile must be bytes.", target)
    out_exif = _output_exif(bytes(exif), px.shape[1], px.shape[0], target) if exif else None
    icc = bytes(icc_profile) if icc_profile else None
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise PhotoError(f"Cannot write {_name(target)}: the folder {folder} does not exist.", target)
    if is_read_only(target):
        raise PhotoError(f"Cannot write {_name(target)}: the file is read-only.", target)
    encoder = _ENCODERS[fmt]
    try:
        atomic_write(target, lambda f: encoder(f, px, icc, out_exif, int(quality)))
    except PermissionError:
        raise PhotoError(f"Cannot write {_name(target)}: no permission to write in {folder}.", target) from None
    except IsADirectoryError:
        raise PhotoError(f"Cannot write {_name(target)}: a folder has that name.", target) from None
    except OSError as exc:
        raise PhotoError(f"Cannot write {_name(target)}: {exc.strerror or exc}.", target) from None
    except (ValueError, struct.error) as exc:
        # encoders refuse what they cannot store, e.g. an EXIF block over JPEG's 64 KB segment
        raise PhotoError(f"Cannot write {_name(target)}: {exc}.", target) from None
