"""Composites for export: the names the dialog offers and one call into :mod:`asapcore.rendering.composite`."""
from __future__ import annotations

import numpy as np

from asapcore.rendering import composite as _core

__all__ = ["COMPOSITES", "composite"]

#: composite kinds, in menu order ("checker" is the checkerboard)
COMPOSITES = tuple(_core.MODES)


def composite(kind: str, reference: np.ndarray, warped: np.ndarray, mask: np.ndarray, opacity: float = 0.5,
              size: int = 64) -> np.ndarray:
    """The reference photo combined with the warped moving photo (both in the reference frame)."""
    return _core.composite(reference, warped, mask, mode=kind, opacity=opacity, size=size)
