"""Writing photos: PNG, JPEG and TIFF, 8 or 16 bits, with their ICC profile and EXIF.

PNG pixels are encoded by OpenCV (16-bit RGB(A) included) and the iCCP and eXIf chunks put
right after IHDR; JPEG by Pillow (4:4:4 at quality 90 and above); TIFF by tifffile (Deflate),
with the EXIF sub-IFDs appended (:func:`asapcore.io.metadata.append_tiff_exif`).  Every write is
atomic (:func:`asapcore.io.atomic.atomic_write`).
"""
from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, BinaryIO

import cv2
import numpy as np
import tifffile
from PIL import Image

from .atomic import atomic_write, is_read_only, same_file
from .formats import WRITE_SUFFIXES
from .metadata import ORIENTATION, append_tiff_exif, output_exif
from .pixels import PhotoError, quoted, swap_rb

__all__ = ["write_image"]


def _check_pixels(pixels, fmt: str, path: Path) -> np.ndarray:
    px = np.asarray(pixels)
    if px.dtype not in (np.uint8, np.uint16):
        raise PhotoError(f"Cannot write {quoted(path)}: pixels must be 8 or 16-bit, not {px.dtype}.", path)
    if px.ndim == 3 and px.shape[2] == 1:
        px = px[..., 0]
    if not (px.ndim == 2 or (px.ndim == 3 and px.shape[2] in (3, 4))) or px.shape[0] < 1 or px.shape[1] < 1:
        raise PhotoError(
            f"Cannot write {quoted(path)}: pixels must be grey (H, W), RGB (H, W, 3) or RGBA (H, W, 4), "
            f"not {px.shape}.",
            path,
        )
    if fmt == "jpeg":
        if px.dtype == np.uint16:
            raise PhotoError(
                f"Cannot write {quoted(path)}: JPEG holds only 8 bits per channel. Save as TIFF or PNG to keep "
                "16 bits, or convert with to_uint8() first.",
                path,
            )
        if px.ndim == 3 and px.shape[2] == 4:
            raise PhotoError(
                f"Cannot write {quoted(path)}: JPEG cannot store transparency. Save as PNG or TIFF, or drop the "
                "alpha channel first.",
                path,
            )
    return np.ascontiguousarray(px)



def _png_chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _write_png(f: BinaryIO, pixels: np.ndarray, icc: bytes | None, exif: Image.Exif | None, quality: int) -> None:
    ok, encoded = cv2.imencode(".png", swap_rb(pixels))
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
    options: dict[str, Any] = dict(quality=quality, subsampling=0 if quality >= 90 else 2, optimize=True)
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
        extratags=[(ORIENTATION, "H", 1, 1, True)],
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
        append_tiff_exif(f, exif)




_ENCODERS = {"png": _write_png, "jpeg": _write_jpeg, "tiff": _write_tiff}


def _or_list(items: tuple[str, ...]) -> str:
    return ", ".join(items[:-1]) + " or " + items[-1]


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
            f"Cannot write {quoted(target)}: use a name ending in {_or_list(tuple(WRITE_SUFFIXES))}.", target
        )
    for original in protected:
        if same_file(target, Path(original)):
            raise PhotoError(
                f"Refusing to write {quoted(target)}: it is one of the original photos; choose another name.", target
            )
    if not (isinstance(quality, (int, np.integer)) and 1 <= quality <= 100):
        raise PhotoError(f"Cannot write {quoted(target)}: JPEG quality must be a whole number from 1 to 100.", target)
    px = _check_pixels(pixels, fmt, target)
    if icc_profile is not None and not isinstance(icc_profile, (bytes, bytearray)):
        raise PhotoError(f"Cannot write {quoted(target)}: the ICC profile must be bytes.", target)
    out_exif = output_exif(bytes(exif), px.shape[1], px.shape[0], target) if exif else None
    icc = bytes(icc_profile) if icc_profile else None
    folder = target.parent if str(target.parent) else Path(".")
    if not folder.is_dir():
        raise PhotoError(f"Cannot write {quoted(target)}: the folder {folder} does not exist.", target)
    if is_read_only(target):
        raise PhotoError(f"Cannot write {quoted(target)}: the file is read-only.", target)
    encoder = _ENCODERS[fmt]
    try:
        atomic_write(target, lambda f: encoder(f, px, icc, out_exif, int(quality)))
    except PermissionError:
        raise PhotoError(f"Cannot write {quoted(target)}: no permission to write in {folder}.", target) from None
    except IsADirectoryError:
        raise PhotoError(f"Cannot write {quoted(target)}: a folder has that name.", target) from None
    except OSError as exc:
        raise PhotoError(f"Cannot write {quoted(target)}: {exc.strerror or exc}.", target) from None
    except (ValueError, struct.error) as exc:
        # encoders refuse what they cannot store, e.g. an EXIF block over JPEG's 64 KB segment
        raise PhotoError(f"Cannot write {quoted(target)}: {exc}.", target) from None
