"""The one export path: a render (or a composite of it) turned into a file, the same way everywhere.

``rephoto warp``, ``rephoto composite``, the perspective mode's ``warp``, and the app's File >
Export (warped photo, composite, corrected photo) all end here, so these rules hold for each:

- **Bit depth.**  16 bits are kept where the format holds them (PNG, TIFF).  JPEG gets
  ``round(v / 257)``, i.e. ``(v + 128) // 257`` (:func:`to_8_bit`): 257 maps 0-255 onto 0-65535
  exactly, so 8-bit data that was widened comes back unchanged, and rounding (not truncation)
  keeps the mean level.
- **Alpha.**  What lies outside the warped photo is transparent (alpha 0) when ``transparent``
  and the format holds alpha (PNG, TIFF); inside, the alpha is the photo's own, or opaque.  A
  grey render gets an RGB(A) picture then.  Otherwise (JPEG, or ``transparent=False``) no alpha
  channel is written and the outside is black, as the renderer leaves it.  Composites are whole
  pictures and never carry alpha.
- **Metadata.**  The ICC profile and EXIF of the photo whose frame the output shows go along:
  the moving photo's for a warped photo (its colours), the reference photo's for a composite
  (its frame and most of its pixels).  :func:`asapcore.io.photos.write_image` resets the EXIF
  orientation to 1, updates the EXIF pixel size and drops the thumbnail.
- **Guard.**  Every write is checked by :func:`asapcore.io.outputs.check_output` right before
  it happens (callers may check earlier as well, to fail before a long render).
- **No empty results.**  A collapsed warp or a render that covers nothing is refused
  (:func:`asapcore.transforms.degenerate.check_warp`).
"""
from __future__ import annotations

import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..rendering.composite import composite
from ..transforms.degenerate import DegenerateWarp, check_warp
from .formats import holds_16_bit, holds_alpha, write_format
from .outputs import check_output
from .photos import Photo, write_image
from .photos import to_uint8 as to_8_bit

__all__ = ["Exported", "to_8_bit", "pixels_for", "write_warped", "write_composite", "REDUCED_NOTE"]

#: said (once) when a 16-bit render goes into an 8-bit format
REDUCED_NOTE = "JPEG holds 8 bits per channel; the 16-bit render was reduced (rounded)"


@dataclass(frozen=True)
class Exported:
    """What was written.

    Attributes
    ----------
    path : the file.
    width, height : its size in pixels.
    channels : 1 (grey), 3 (RGB) or 4 (RGBA).
    bit_depth : 8 or 16.
    notes : sentences for the user (e.g. that 16 bits were reduced to 8).
    """

    path: Path
    width: int
    height: int
    channels: int
    bit_depth: int
    notes: tuple[str, ...] = ()


def _format_of(path, overwrite: bool, protected) -> str:
    """The format of ``path``, after the output guard has passed it (which refuses unknown endings)."""
    out = check_output(path, overwrite=overwrite, protected=[p for p in protected if p], kinds="image")
    fmt = write_format(out)
    assert fmt is not None, "the guard's image endings are the writable formats' endings"
    return fmt


def pixels_for(fmt: str, image: np.ndarray, mask: np.ndarray | None = None, *,
               transparent: bool = False) -> tuple[np.ndarray, tuple[str, ...]]:
    """The pixels format ``fmt`` gets for ``image``, and the notes for the user.

    Parameters
    ----------
    fmt : a writable format name (``"png"``, ``"tiff"``, ``"jpeg"``).
    image : (H, W), (H, W, 3) or (H, W, 4), uint8 or uint16.
    mask : bool (H, W), where the warped photo covers the frame (None: everywhere).
    transparent : outside ``mask`` is alpha 0, where the format holds alpha.

    Returns
    -------
    (pixels, notes) : pixels ready for :func:`asapcore.io.photos.write_image`.
    """
    px = np.asarray(image)
    notes: list[str] = []
    alpha = transparent and holds_alpha(fmt)
    if alpha:
        top = np.iinfo(px.dtype).max
        if px.ndim == 2:
            px = np.repeat(px[:, :, None], 3, axis=2)
        inside = np.ones(px.shape[:2], bool) if mask is None else np.asarray(mask, bool)
        own = px[:, :, 3] if px.shape[2] == 4 else np.full(px.shape[:2], top, px.dtype)
        px = np.concatenate([px[:, :, :3], np.where(inside, own, 0).astype(px.dtype)[..., None]], axis=2)
    elif px.ndim == 3 and px.shape[2] == 4:
        px = px[:, :, :3]
    if px.dtype == np.uint16 and not holds_16_bit(fmt):
        px = to_8_bit(px)
        notes.append(REDUCED_NOTE)
    return np.ascontiguousarray(px), tuple(notes)


def _write(path, pixels: np.ndarray, source: Photo | None, *, quality: int, overwrite: bool,
           protected: Iterable[os.PathLike | str | None], notes: tuple[str, ...]) -> Exported:
    guarded = [p for p in protected if p]
    out = check_output(path, overwrite=overwrite, protected=guarded, kinds="image")  # again: just before writing
    write_image(out, pixels, quality=quality,
                icc_profile=source.icc_profile if source is not None else None,
                exif=source.exif if source is not None else None,
                protected=guarded)
    channels = 1 if pixels.ndim == 2 else int(pixels.shape[2])
    return Exported(out, int(pixels.shape[1]), int(pixels.shape[0]), channels,
                    16 if pixels.dtype == np.uint16 else 8, notes)


def write_warped(path: os.PathLike | str, image: np.ndarray, mask: np.ndarray, moving: Photo | None, *,
                 transform=None, transparent: bool = True, quality: int = 95, overwrite: bool = False,
                 protected: Iterable[os.PathLike | str | None] = ()) -> Exported:
    """Write a render of the moving photo (``image`` and its ``mask``, from
    :func:`asapcore.rendering.render.render`) with the moving photo's ICC profile and EXIF.

    Parameters
    ----------
    path : .png, .tif/.tiff or .jpg/.jpeg.
    moving : the photo that was rendered (its metadata is carried), or None for none.
    transform : the warp behind the render; a collapsed one is refused (None: only the mask is judged).
    transparent : alpha 0 outside ``mask`` (PNG, TIFF); False: no alpha channel, black outside.
    quality : JPEG quality 1-100.
    overwrite : an existing file may be replaced (the user said so).
    protected : the job's photos and session file, never written.

    Raises
    ------
    OutputError, DegenerateWarp, PhotoError : with one-line messages; nothing is written then.
    """
    protected = tuple(protected)
    fmt = _format_of(path, overwrite, protected)
    _check_result(transform, mask)
    pixels, notes = pixels_for(fmt, image, mask, transparent=transparent)
    return _write(path, pixels, moving, quality=quality, overwrite=overwrite, protected=protected, notes=notes)


def _check_result(transform, mask: np.ndarray | None) -> None:
    """A collapsed warp, or a render that covers nothing, is no result to write."""
    if transform is not None:
        check_warp(transform, mask)
    elif mask is not None and not np.any(mask):
        raise DegenerateWarp("the warped photo covers no pixel of the output; nothing to write")


def write_composite(path: os.PathLike | str, kind: str, reference: Photo, image: np.ndarray, mask: np.ndarray, *,
                    transform=None, opacity: float = 0.5, checker_size: int = 64, quality: int = 95,
                    overwrite: bool = False, protected: Iterable[os.PathLike | str | None] = ()) -> Exported:
    """Write a comparison picture (:data:`asapcore.rendering.composite.MODES`) of the reference
    photo and the render of the moving one, with the reference photo's ICC profile and EXIF.

    Parameters are those of :func:`write_warped`, plus ``kind``, ``opacity`` (blend) and
    ``checker_size`` (checker).
    """
    protected = tuple(protected)
    fmt = _format_of(path, overwrite, protected)
    _check_result(transform, mask)
    picture = composite(reference.pixels, image, mask, mode=kind, opacity=opacity, size=checker_size)
    pixels, notes = pixels_for(fmt, picture)
    return _write(path, pixels, reference, quality=quality, overwrite=overwrite, protected=protected, notes=notes)
