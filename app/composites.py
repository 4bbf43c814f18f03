"""Composites of the reference photo with the warped moving photo, for export (no Qt).

TEMPORARY thin layer: when ``asapcore.composite`` exists its functions are used; until then the
few lines below stand in (same inputs, same outputs), so the swap is one import.
"""
from __future__ import annotations

import numpy as np

from . import core

__all__ = ["COMPOSITES", "composite"]

COMPOSITES = ("blend", "side-by-side", "difference")


def _common(reference: np.ndarray, warped: np.ndarray):
    """Both images as float arrays of the same channel count, and the output dtype."""
    dtype = np.uint16 if np.uint16 in (reference.dtype, warped.dtype) else np.uint8
    peak = 65535.0 if dtype == np.uint16 else 255.0

    def prep(a):
        a = np.asarray(a)
        f = a.astype(np.float32) * (peak / (65535.0 if a.dtype == np.uint16 else 255.0))
        if f.ndim == 2:
            f = f[:, :, None]
        if f.shape[2] == 4:
            f = f[:, :, :3]
        return f

    r, w = prep(reference), prep(warped)
    if r.shape[2] != w.shape[2]:
        r = np.repeat(r, 3, axis=2) if r.shape[2] == 1 else r
        w = np.repeat(w, 3, axis=2) if w.shape[2] == 1 else w
    return r, w, dtype, peak


def composite(kind: str, reference: np.ndarray, warped: np.ndarray, mask: np.ndarray, opacity: float = 0.5):
    """Combine the reference photo with the warped moving photo (same height and width).

    Parameters
    ----------
    kind : "blend" (``opacity`` of the warped photo where it reaches), "side-by-side" (reference
        left, warped right) or "difference" (absolute difference; reference alone outside).
    reference : ndarray of shape (h, w[, c]).
    warped, mask : the render of the moving photo into the reference frame, and where it reaches.

    Returns
    -------
    ndarray, uint8 or uint16 (uint16 when either input is).
    """
    if kind not in COMPOSITES:
        raise ValueError(f"unknown composite {kind!r} (expected one of {', '.join(COMPOSITES)})")
    mod = core.composite_module
    if mod is not None and hasattr(mod, "composite"):
        return mod.composite(kind, reference, warped, mask, opacity=opacity)
    r, w, dtype, peak = _common(reference, warped)
    m = np.asarray(mask, dtype=bool)[:, :, None]
    if kind == "blend":
        out = np.where(m, (1.0 - opacity) * r + opacity * w, r)
    elif kind == "difference":
        out = np.where(m, np.abs(r - w), 0.0)
    else:
        out = np.concatenate([r, np.where(m, w, 0.0)], axis=1)
    out = np.clip(np.rint(out), 0, peak).astype(dtype)
    return out[:, :, 0] if out.shape[2] == 1 else out
