"""Comparison pictures of the reference photo and the warped moving photo.

All functions take the reference pixels and the warped moving pixels *in the reference frame*
(as returned by :func:`asapcore.rendering.render.render`, with its mask) and return a new image; the
inputs are never modified.  Grey and RGB(A), 8 and 16 bit may be mixed: both are brought to RGB
at the deeper of the two depths first (8-bit values scaled by 257, alpha dropped).
"""
from __future__ import annotations

import numpy as np

__all__ = ["MODES", "composite", "blend", "side_by_side", "difference", "checker", "common_format"]

MODES = ("blend", "side-by-side", "difference", "checker")


def _rgb(pixels: np.ndarray, dtype) -> np.ndarray:
    p = np.asarray(pixels)
    if p.ndim == 2:
        p = np.repeat(p[:, :, None], 3, axis=2)
    elif p.shape[2] == 1:
        p = np.repeat(p, 3, axis=2)
    elif p.shape[2] == 4:
        p = p[:, :, :3]
    if p.dtype == dtype:
        return p
    if p.dtype == np.uint8 and dtype == np.uint16:
        return p.astype(np.uint16) * 257
    raise ValueError(f"unsupported pixel type {p.dtype}")


def common_format(reference: np.ndarray, warped: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Both images as RGB of one dtype (uint16 if either is 16-bit, else uint8)."""
    if reference.shape[:2] != warped.shape[:2]:
        raise ValueError(
            f"the warped photo ({warped.shape[1]} x {warped.shape[0]}) must be rendered in the reference "
            f"frame ({reference.shape[1]} x {reference.shape[0]})"
        )
    dtype = np.uint16 if np.uint16 in (reference.dtype, warped.dtype) else np.uint8
    return _rgb(reference, dtype), _rgb(warped, dtype)


def blend(reference, warped, mask, opacity: float = 0.5) -> np.ndarray:
    """``(1 - opacity) * reference + opacity * warped`` where the warp covers, reference elsewhere."""
    if not 0.0 <= opacity <= 1.0:
        raise ValueError(f"opacity must be between 0 and 1, got {opacity}")
    ref, mov = common_format(reference, warped)
    mixed = ref.astype(np.float32) * (1 - opacity) + mov.astype(np.float32) * opacity
    out = np.where(mask[..., None], np.rint(mixed), ref).astype(ref.dtype)
    return out


def side_by_side(reference, warped, mask, gap: int = 8) -> np.ndarray:
    """Reference on the left, warped moving photo on the right (black where uncovered)."""
    ref, mov = common_format(reference, warped)
    mov = np.where(mask[..., None], mov, 0).astype(mov.dtype)
    spacer = np.zeros((ref.shape[0], gap, 3), dtype=ref.dtype)
    return np.concatenate([ref, spacer, mov], axis=1)


def difference(reference, warped, mask) -> np.ndarray:
    """Per-channel ``|reference - warped|`` where the warp covers, black elsewhere."""
    ref, mov = common_format(reference, warped)
    diff = np.abs(ref.astype(np.int32) - mov.astype(np.int32)).astype(ref.dtype)
    return np.where(mask[..., None], diff, 0).astype(ref.dtype)


def checker(reference, warped, mask, size: int = 64) -> np.ndarray:
    """Alternating squares of ``size`` px from each photo (reference where uncovered)."""
    if size < 1:
        raise ValueError("checker size must be at least 1 px")
    ref, mov = common_format(reference, warped)
    yy, xx = np.indices(ref.shape[:2])
    take = (((yy // size) + (xx // size)) % 2 == 1) & mask
    return np.where(take[..., None], mov, ref).astype(ref.dtype)


def composite(reference, warped, mask, mode: str = "blend", opacity: float = 0.5, size: int = 64) -> np.ndarray:
    """Dispatch on ``mode`` (one of :data:`MODES`)."""
    if mode == "blend":
        return blend(reference, warped, mask, opacity)
    if mode == "side-by-side":
        return side_by_side(reference, warped, mask)
    if mode == "difference":
        return difference(reference, warped, mask)
    if mode == "checker":
        return checker(reference, warped, mask, size)
    raise ValueError(f"unknown composite mode {mode!r} (expected one of {', '.join(MODES)})")
