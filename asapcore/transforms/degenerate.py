"""Telling a usable warp from a collapsed one before anything is written as a result.

Direction-only constraints (two converging ``vertical`` lines with a free border) can leave
scale and position undetermined; a solver may then send the whole grid to one point (energy
about 0, every cell folded).  A render of such a warp is fully transparent.  Writers call
:func:`check_warp` and report :class:`DegenerateWarp` instead of writing it.
"""
from __future__ import annotations

import numpy as np

from ..errors import RephotoError
from .grid_warp import cell_corners

__all__ = ["DegenerateWarp", "check_warp", "collapse_reason", "MIN_AREA_RATIO"]

#: a warp whose mesh covers less than this fraction of the undeformed grid's area has collapsed
MIN_AREA_RATIO = 1e-3

_ADVICE = ("add a line pair with both ends placed (flexible or linear), or pin the border, "
           "so that the photo's size and position are fixed")


class DegenerateWarp(RephotoError):
    """The warp (or its render) is empty or collapsed: not a result to write."""


def _area(quads: np.ndarray) -> np.ndarray:
    """Unsigned shoelace area of each quad (n, 4, 2)."""
    x, y = quads[..., 0], quads[..., 1]
    return 0.5 * np.abs(np.sum(x * np.roll(y, -1, axis=1) - np.roll(x, -1, axis=1) * y, axis=1))


def _lattice_areas(vertices: np.ndarray, nx: int, ny: int) -> np.ndarray:
    """:func:`_area` of every cell of a (ny + 1) x (nx + 1) vertex lattice, cells in grid order:
    the same products and sums in the same order (so the same bits), without gathering the
    quads (the status bar asks it of every result a drag shows)."""
    corners = cell_corners(vertices, nx, ny)
    cx, cy = [c[0] for c in corners], [c[1] for c in corners]
    total = cx[0] * cy[1] - cx[1] * cy[0]
    for k in (1, 2, 3):
        total = total + (cx[k] * cy[(k + 1) % 4] - cx[(k + 1) % 4] * cy[k])
    return (0.5 * np.abs(total)).ravel()


def collapse_reason(warp, mask: np.ndarray | None = None) -> str | None:
    """Why ``warp`` (and its render ``mask``, when given) is no result, or None when it is fine.

    ``warp`` is any transform (:mod:`asapcore.transforms.transform`): its quad grid (the
    interface's ``grid_warp``; a Warp is its own) is judged when it has one, otherwise only the render.
    """
    inner = getattr(warp, "grid_warp", None)
    if inner is None:
        if mask is not None and not np.any(mask):
            return "the warped photo covers no pixel of the reference frame; " + _ADVICE
        return None
    warp = inner
    verts = np.asarray(warp.vertices, dtype=float)
    if not np.all(np.isfinite(verts)):
        return "the warp has no finite solution"
    grid = warp.grid
    source = grid.nx * grid.ny * grid.cell_size**2  # the undeformed grid's area
    deformed = float(np.sum(_lattice_areas(verts, grid.nx, grid.ny)))
    if source > 0 and deformed < MIN_AREA_RATIO * source:
        return (f"the warp collapses the photo (its mesh covers {deformed / source:.1e} of its area); "
                + _ADVICE)
    n_cells = len(grid.cells)
    if n_cells and len(warp.folded_cells) == n_cells:
        return "every cell of the warp folds over; " + _ADVICE
    if mask is not None and not np.any(mask):
        return "the warped photo covers no pixel of the reference frame; " + _ADVICE
    return None


def check_warp(warp, mask: np.ndarray | None = None) -> None:
    """Raise :class:`DegenerateWarp` when :func:`collapse_reason` finds a reason."""
    reason = collapse_reason(warp, mask)
    if reason is not None:
        raise DegenerateWarp(reason)
