"""Test photos with known pixels, written by hand or by Pillow/tifffile, never by photo_io.

The writers here are deliberately independent of :mod:`asapcore.io.photos`, so that a reader
bug and a writer bug cannot cancel out in a round trip.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
from PIL import Image

ORIENTATIONS = range(1, 9)

#: what a viewer does to stored pixels for each EXIF orientation, in Pillow's own terms
#: (this is the table of ``PIL.ImageOps.exif_transpose``)
PIL_TRANSPOSE = {
    2: Image.Transpose.FLIP_LEFT_RIGHT,
    3: Image.Transpose.ROTATE_180,
    4: Image.Transpose.FLIP_TOP_BOTTOM,
    5: Image.Transpose.TRANSPOSE,
    6: Image.Transpose.ROTATE_270,
    7: Image.Transpose.TRANSVERSE,
    8: Image.Transpose.ROTATE_90,
}
#: the inverse operation: what turns upright pixels into the stored ones
PIL_INVERSE = {
    **PIL_TRANSPOSE,
    6: Image.Transpose.ROTATE_90,
    8: Image.Transpose.ROTATE_270,
}


def upright(height: int = 6, width: int = 10, channels: int = 3, dtype=np.uint8, seed: int = 0) -> np.ndarray:
    """Pixels with no symmetry at all: every orientation of them is different."""
    rng = np.random.default_rng(seed)
    top = np.iinfo(dtype).max
    shape = (height, width) if channels == 1 else (height, width, channels)
    return rng.integers(0, top + 1, size=shape, dtype=np.int64).astype(dtype)


def stored_for(upright_pixels: np.ndarray, orientation: int) -> np.ndarray:
    """The pixels a camera stores so that ``orientation`` shows ``upright_pixels``.

    Done plane by plane through Pillow (mode "L" / "I;16"), so any dtype and channel count
    works and the geometry is Pillow's, not ours.
    """
    if orientation == 1:
        return upright_pixels.copy()
    op = PIL_INVERSE[orientation]
    planes = upright_pixels[..., None] if upright_pixels.ndim == 2 else upright_pixels
    out = []
    for k in range(planes.shape[2]):
        plane = np.ascontiguousarray(planes[..., k])
        if plane.dtype == np.uint8:
            im = Image.fromarray(plane)
        else:
            im = Image.frombytes("I;16", (plane.shape[1], plane.shape[0]), plane.astype("<u2").tobytes())
        t = im.transpose(op)
        arr = np.asarray(t) if plane.dtype == np.uint8 else np.frombuffer(t.tobytes(), "<u2").reshape(t.size[1], t.size[0])
        out.append(arr.astype(plane.dtype))
    result = np.stack(out, axis=2)
    return result[..., 0] if upright_pixels.ndim == 2 else result


def exif_bytes(orientation: int = 1, *, make: str = "Hasselblad", model: str = "503CW", gps: bool = True) -> bytes:
    """An EXIF block (APP1 payload, ``Exif\\0\\0`` + TIFF) with orientation, camera and date."""
    exif = Image.Exif()
    exif[0x0112] = orientation
    exif[0x010F] = make
    exif[0x0110] = model
    exif[0x0131] = "darkroom 1.0"
    exif[0x8769] = {0x9003: "1962:07:14 10:30:00", 0x829A: (1, 125), 0xA002: 999, 0xA003: 777}
    if gps:
        exif[0x8825] = {0x0001: "N", 0x0002: (48.0, 51.0, 29.0), 0x0003: "E", 0x0004: (2.0, 17.0, 40.0)}
    return exif.tobytes()


def icc_profile() -> bytes:
    """A real ICC profile (sRGB from littleCMS), or a recognisable fake if ImageCms is absent."""
    try:
        from PIL import ImageCms

        return ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    except ImportError:  # pragma: no cover - Pillow built without littleCMS
        return b"\x00\x00\x02\x4cfake-icc-profile" + bytes(range(256)) * 2


# --- PNG, written by hand (Pillow cannot write 16-bit RGB) ---------------------------------------


def png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bytes(pixels: np.ndarray, *, exif: bytes | None = None, icc: bytes | None = None, exif_after_idat=False) -> bytes:
    """A PNG of grey/RGB/RGBA, 8 or 16-bit pixels, filter 0, one IDAT."""
    h, w = pixels.shape[:2]
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    colour = {1: 0, 2: 4, 3: 2, 4: 6}[channels]
    depth = 8 if pixels.dtype == np.uint8 else 16
    rows = pixels.astype(">u2" if depth == 16 else np.uint8).reshape(h, -1).view(np.uint8).reshape(h, -1)
    raw = b"".join(b"\x00" + rows[y].tobytes() for y in range(h))
    out = b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, colour, 0, 0, 0))
    if icc is not None:
        out += png_chunk(b"iCCP", b"sRGB\x00\x00" + zlib.compress(icc))
    exif_chunk = png_chunk(b"eXIf", exif[6:] if exif.startswith(b"Exif\x00\x00") else exif) if exif else b""
    if not exif_after_idat:
        out += exif_chunk
    out += png_chunk(b"IDAT", zlib.compress(raw))
    if exif_after_idat:
        out += exif_chunk
    return out + png_chunk(b"IEND", b"")


def png_header_only(width: int, height: int) -> bytes:
    """A valid-looking PNG that declares a size but carries a tiny (wrong) image stream."""
    out = b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0))
    out += png_chunk(b"IDAT", zlib.compress(b"\x00" * 64))
    return out + png_chunk(b"IEND", b"")


def jpeg_header_only(width: int, height: int) -> bytes:
    """SOI, a baseline frame header declaring ``width`` x ``height``, then EOI: no image data."""
    sof = struct.pack(">BHHB", 8, height, width, 3) + b"\x01\x22\x00\x02\x11\x01\x03\x11\x01"
    return b"\xff\xd8" + b"\xff\xc0" + struct.pack(">H", 2 + len(sof)) + sof + b"\xff\xd9"


# --- PNM -------------------------------------------------------------------------------------------


def pnm_bytes(pixels: np.ndarray, comment: str = "made by tests") -> bytes:
    h, w = pixels.shape[:2]
    kind = b"P5" if pixels.ndim == 2 else b"P6"
    maxval = 255 if pixels.dtype == np.uint8 else 65535
    data = pixels.astype(">u2").tobytes() if maxval > 255 else pixels.tobytes()
    return kind + f"\n# {comment}\n{w} {h}\n{maxval}\n".encode() + data


# --- TIFF, classic, written by hand from ready strips ----------------------------------------------


def tiff_from_strips(
    width: int,
    height: int,
    strips: list[bytes],
    rows_per_strip: int,
    *,
    bits: int,
    samples: int,
    compression: int = 1,
    predictor: int = 1,
    photometric: int | None = None,
    orientation: int | None = None,
    extra_samples: int | None = None,
) -> bytes:
    """A little-endian single-image TIFF around already encoded strips (e.g. cv2's LZW)."""
    if photometric is None:
        photometric = 1 if samples == 1 else 2
    header_size = 8
    data = b"".join(strips)
    offsets, pos = [], header_size
    for s in strips:
        offsets.append(pos)
        pos += len(s)
    if pos % 2:
        data += b"\x00"
        pos += 1
    extra = bytearray()  # out-of-line tag values, after the data

    def place(blob: bytes) -> int:
        at = pos + len(extra)
        extra.extend(blob)
        if len(extra) % 2:
            extra.append(0)
        return at

    entries: list[tuple[int, int, int, bytes]] = []

    def tag(code: int, typ: int, values: list[int]) -> None:
        fmt = {3: "H", 4: "I"}[typ]
        blob = struct.pack("<" + fmt * len(values), *values)
        if len(blob) <= 4:
            entries.append((code, typ, len(values), blob.ljust(4, b"\x00")))
        else:
            entries.append((code, typ, len(values), b"@@@@" + blob))  # placed below

    tag(256, 4, [width])
    tag(257, 4, [height])
    tag(258, 3, [bits] * samples)
    tag(259, 3, [compression])
    tag(262, 3, [photometric])
    tag(273, 4, offsets)
    if orientation is not None:
        tag(274, 3, [orientation])
    tag(277, 3, [samples])
    tag(278, 4, [rows_per_strip])
    tag(279, 4, [len(s) for s in strips])
    tag(284, 3, [1])
    if predictor != 1:
        tag(317, 3, [predictor])
    if extra_samples is not None:
        tag(338, 3, [extra_samples])
    resolved = []
    for code, typ, count, value in sorted(entries):
        if value.startswith(b"@@@@") and len(value) > 4:
            value = struct.pack("<I", place(value[4:]))
        resolved.append((code, typ, count, value))
    ifd_at = pos + len(extra)
    ifd = struct.pack("<H", len(resolved)) + b"".join(struct.pack("<HHI", c, t, n) + v for c, t, n, v in resolved)
    ifd += struct.pack("<I", 0)
    return b"II*\x00" + struct.pack("<I", ifd_at) + data + bytes(extra) + ifd


def strips_of(path: Path) -> tuple[list[bytes], dict]:
    """The raw (still compressed) strips of a TIFF and the layout tags needed to reuse them."""
    import tifffile

    with tifffile.TiffFile(path) as tif:
        page = tif.pages.first
        fh = tif.filehandle
        strips = []
        for offset, count in zip(page.dataoffsets, page.databytecounts):
            fh.seek(offset)
            strips.append(fh.read(count))
        layout = dict(
            rows_per_strip=int(page.rowsperstrip),
            bits=int(page.bitspersample),
            samples=int(page.samplesperpixel),
            compression=int(page.compression),
            predictor=int(page.predictor),
        )
    return strips, layout
