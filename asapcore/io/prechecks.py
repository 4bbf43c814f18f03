"""What must be known about a photo file before its pixels are decoded, and Pillow cannot tell.

Pillow's lazy open reads a header up to the start of the pixel data and stops there; it does
not know whether the file goes on to its end, nor whether the compressed data could hold the
pixels the header declares.  A 656-byte PNG can declare 15000 x 15000 pixels and cost 1.4 GB
and seconds of decoding before the decoder finds the data missing.  So these checks, cheap
walks over chunk lengths and file sizes that never inflate anything, stay here:

- PNG: the chunks are walked (by their lengths, seeking over the data) to IEND: a file cut
  short is found before decoding, the IDAT bytes are counted against what the declared pixels
  take unpacked (deflate packs at most about 1032 bytes into one), and an eXIf chunk placed
  after the image data, which Pillow's lazy open does not reach, is picked up.
- PNM (binary P4-P6): the file must be long enough for every sample the header declares.

The 200-megapixel limit itself is :func:`asapcore.io.headers.check_size`, applied to the size
Pillow or tifffile read from the header.
"""
from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

from .metadata import MAX_METADATA_BYTES
from .pixels import PhotoError, quoted

__all__ = ["PngData", "png_data", "check_pnm_length", "check_data_holds_pixels", "truncated", "damaged"]

#: bits per pixel of each PNG colour type, per bit of sample depth
_PNG_SAMPLES = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


def truncated(path: Path) -> PhotoError:
    return PhotoError(f"The photo {quoted(path)} is truncated or damaged (the file ends too early).", path)


def damaged(path: Path, detail: str = "") -> PhotoError:
    extra = f" ({detail})" if detail else ""
    return PhotoError(f"The photo {quoted(path)} is damaged and cannot be read{extra}.", path)


@dataclass(frozen=True)
class PngData:
    """What the chunk walk found: compressed pixel bytes, what they must unpack to, a late eXIf."""

    data_bytes: int
    raw_bytes: int
    late_exif: bytes | None


def png_data(f: BinaryIO, path: Path) -> PngData:
    """Walk a PNG's chunks to IEND by their lengths (the header itself was read by Pillow).

    Raises
    ------
    PhotoError : the file ends before IEND, or a chunk length is impossible.
    """
    f.seek(8)
    idat = 0
    raw = 0
    seen_idat = False
    late_exif = None
    while True:
        head = f.read(8)
        if len(head) < 8:
            raise truncated(path)
        length, kind = struct.unpack(">I4s", head)
        if length > 0x7FFFFFFF:
            raise damaged(path, "impossible chunk length")
        if kind == b"IHDR" and length == 13:
            data = f.read(13)
            if len(data) < 13:
                raise truncated(path)
            width, height, depth, colour = struct.unpack(">IIBB", data[:10])
            bits = depth * _PNG_SAMPLES.get(colour, 1)
            raw = height * (1 + (width * bits + 7) // 8)
            f.seek(4, os.SEEK_CUR)  # CRC: Pillow checked it
        elif kind == b"eXIf" and seen_idat and late_exif is None and length <= MAX_METADATA_BYTES:
            data = f.read(length)
            crc = f.read(4)
            if len(data) < length or len(crc) < 4:
                raise truncated(path)
            if zlib.crc32(kind + data) != struct.unpack(">I", crc)[0]:
                raise damaged(path, "bad checksum in the eXIf chunk")
            late_exif = b"Exif\x00\x00" + data
        else:
            f.seek(length + 4, os.SEEK_CUR)  # data and CRC; a seek past the end shows as a short read
            if kind == b"IDAT":
                idat += length
                seen_idat = True
        if kind == b"IEND":
            return PngData(idat, raw, late_exif)


def check_data_holds_pixels(data_bytes: int, raw_bytes: int, width: int, height: int, path: Path) -> None:
    """Refuse compressed data too small for the declared pixels (a header bomb, or data lost)."""
    if data_bytes * 1032 + 1024 < raw_bytes:
        raise damaged(path, f"{data_bytes} bytes of pixel data cannot hold the {width} x {height} pixels it declares")


def check_pnm_length(f: BinaryIO, path: Path, kind: bytes, width: int, height: int, data_start: int,
                     two_bytes: bool) -> None:
    """A binary PNM (P4, P5, P6) must hold every sample its header declares."""
    if kind not in (b"P4", b"P5", b"P6"):
        return  # plain (text) PNM: its decoder reports a short file
    if kind == b"P4":
        expected = (width + 7) // 8 * height
    else:
        expected = width * height * (3 if kind == b"P6" else 1) * (2 if two_bytes else 1)
    size = f.seek(0, os.SEEK_END)
    if size < data_start + expected:
        raise truncated(path)
