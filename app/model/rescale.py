"""Pairs carried over to a replaced photo of another size (Qt-free).

A photographer often replaces a photo by the same picture at another size: the full-resolution
scan after working on a small one, or a downsized copy.  Line pairs and points are in the photo's
pixels, so they must be scaled with it, or every pair lies in the wrong place (or outside the new
photo).  The window asks first; this module is the pure part."""
from __future__ import annotations

from dataclasses import replace

__all__ = ["same_picture_resized", "rescaled"]

#: two sizes are the same picture's when their aspect ratios differ by less than this (relative):
#: a resize rounds each side to whole pixels, a crop changes the ratio by more
ASPECT_RTOL = 0.01


def same_picture_resized(old_size: tuple[int, int], new_size: tuple[int, int]) -> bool:
    """True when ``new_size`` differs from ``old_size`` but keeps its aspect ratio."""
    (w0, h0), (w1, h1) = old_size, new_size
    if (w0, h0) == (w1, h1) or min(w0, h0, w1, h1) <= 0:
        return False
    return abs((w1 / h1) / (w0 / h0) - 1.0) < ASPECT_RTOL


def _scale(p, sx: float, sy: float):
    # pixel centres are at whole coordinates, the photo's edges at -0.5 and size - 0.5
    return ((p[0] + 0.5) * sx - 0.5, (p[1] + 0.5) * sy - 0.5)


def rescaled(session, side: str, old_size: tuple[int, int], new_size: tuple[int, int]):
    """``session`` with every pair's ``side`` ("reference" or "moving") positions moved from a
    photo of ``old_size`` to the same picture at ``new_size`` (width, height)."""
    sx, sy = new_size[0] / old_size[0], new_size[1] / old_size[1]

    def line(pair):
        a, b = getattr(pair, side)
        return replace(pair, **{side: (_scale(a, sx, sy), _scale(b, sx, sy))})

    def point(pair):
        return replace(pair, **{side: _scale(getattr(pair, side), sx, sy)})

    return replace(session, line_pairs=tuple(line(p) for p in session.line_pairs),
                   point_pairs=tuple(point(p) for p in session.point_pairs))
