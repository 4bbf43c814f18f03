"""EXIF and ICC, read and written with Pillow: what a photographer's file says about itself.

``Photo.exif`` is the EXIF block in the form of a JPEG APP1 payload (``b"Exif\\0\\0"`` then a
TIFF structure), whatever the source format; for a TIFF it is rebuilt from the descriptive
first-IFD tags and the Exif and GPS sub-IFDs.  On writing, the orientation is set to 1 (the
pixels are already upright), the EXIF pixel dimensions are updated, and the EXIF thumbnail
(IFD1) is dropped because it would show the original, not the output.  XMP is not carried.
"""
from __future__ import annotations

import os
import struct
from pathlib import Path
from typing import BinaryIO

from PIL import Image, TiffImagePlugin

from .pixels import PhotoError, quoted

__all__ = ["ORIENTATION", "ICC_TAG", "MAX_METADATA_BYTES", "orientation_from_exif", "tiff_exif", "output_exif",
           "append_tiff_exif"]

ORIENTATION = 0x0112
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
ICC_TAG = 34675
#: metadata blocks bigger than this are damage, not metadata (guards zlib and reads)
MAX_METADATA_BYTES = 64 * 1024 * 1024


def orientation_from_exif(exif: bytes | None) -> int:
    """The orientation tag (1-8) of an EXIF block; 1 when absent, invalid or unreadable."""
    if not exif:
        return 1
    try:
        value = Image.Exif()
        value.load(exif)
        orientation = int(value.get(ORIENTATION, 1))
    except Exception:  # noqa: BLE001 - Pillow raises many types on damaged EXIF; it is only metadata
        return 1
    return orientation if 1 <= orientation <= 8 else 1



def tiff_exif(path: Path) -> bytes | None:
    """The EXIF of a TIFF as an APP1 payload: descriptive first-IFD tags and the sub-IFDs."""
    try:
        with open(path, "rb") as f:
            im = TiffImagePlugin.TiffImageFile(f)
            source = im.getexif()
            out = Image.Exif()
            for tag in (*_DESCRIPTIVE_TAGS, ORIENTATION, *_RESOLUTION_TAGS):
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



def output_exif(exif: bytes, width: int, height: int, path: Path) -> Image.Exif:
    """The EXIF to write: orientation 1, pixel dimensions of the output, no thumbnail."""
    try:
        out = Image.Exif()
        out.load(exif)
        out[ORIENTATION] = 1
        sub = out.get_ifd(_EXIF_IFD)
        if _PIXEL_X_DIMENSION in sub:
            sub[_PIXEL_X_DIMENSION] = width
        if _PIXEL_Y_DIMENSION in sub:
            sub[_PIXEL_Y_DIMENSION] = height
        out.tobytes()  # fail here, before anything is written, if it cannot be encoded
    except Exception as exc:  # noqa: BLE001 - Pillow raises many types on damaged EXIF
        raise PhotoError(f"Cannot write {quoted(path)}: the EXIF data to copy is damaged ({exc}).", path) from None
    return out



def append_tiff_exif(f: BinaryIO, exif: Image.Exif) -> None:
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
