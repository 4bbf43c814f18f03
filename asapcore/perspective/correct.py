"""Perspective correction of one photo (the paper's Fig. 2 and section 4.1), Qt-free.

The photo is both sides of the warp: constraints are drawn on it, and the corrected photo
lives in the same pixel coordinates.  What a person marks:

- ``vertical`` / ``horizontal`` / ``angle`` lines: the segment's image is straight in that
  direction, wherever it ends up;
- a line dragged to a new place: a ``flexible`` (or ``linear``) line whose reference side starts
  equal to its moving side (:func:`dragged_line`) and is then moved;
- pinned points: a point mapped to itself (:func:`pinned_point`).

The border is free by default: a fixed or sliding border holds the frame's corners, so
verticals near the frame stay leaning, while the crop takes care of the empty corners a free
border leaves.  Direction lines alone leave the warp's scale open (the cheapest warp would
shrink the photo to a point); the engine's no-collapse rule holds it at the photo's own.

:func:`correct` renders with one of the framings of :mod:`asapcore.rendering.framing`.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ..mesh.grid import Grid
from ..rendering.framing import Framing, PixelRect, largest_rectangle, output_rect
from ..solve.constraints import LinePair, PointPair
from ..transforms.grid_warp import Warp
from .upright import HomographyTransform, upright_homography

__all__ = [
    "QUICK_ACTIONS",
    "PERSPECTIVE_METHODS",
    "dragged_line",
    "pinned_point",
    "quick_lines",
    "solve",
    "solve_homography",
    "Corrected",
    "correct",
    "shifted",
    "new_session",
    "solve_session",
    "correct_session",
]

#: quick action -> the kinds of suggestions it turns into constraints
QUICK_ACTIONS = {
    "verticals": ("vertical",),
    "horizontals": ("horizontal",),
    "both": ("vertical", "horizontal"),
}
#: what a perspective session can be solved with: the grid warp of its method, or the homography
PERSPECTIVE_METHODS = ("grid", "homography")


def dragged_line(segment, line_id, kind: str = "flexible") -> LinePair:
    """A line to be dragged to a new place: its reference side starts where it is."""
    (a, b) = segment
    return LinePair(moving=(tuple(a), tuple(b)), reference=(tuple(a), tuple(b)), kind=kind, id=line_id)


def pinned_point(point, point_id) -> PointPair:
    """A point of the photo that stays where it is."""
    return PointPair(moving=tuple(point), reference=tuple(point), id=point_id)


def quick_lines(suggestions: Iterable, action: str, ids: Iterable) -> list[LinePair]:
    """Constraints for a quick action: the suggestions of its kinds, with ids taken from ``ids``."""
    if action not in QUICK_ACTIONS:
        raise ValueError(f"unknown quick action {action!r} (expected one of {', '.join(QUICK_ACTIONS)})")
    kinds = QUICK_ACTIONS[action]
    it = iter(ids)
    return [LinePair(moving=s.segment, kind=s.kind, id=next(it)) for s in suggestions if s.kind in kinds]


def solve(constraints: Sequence, warper, width: int, height: int) -> Warp:
    """The grid warp of one photo under ``constraints`` (the enabled ones).

    ``warper`` is an :class:`asapcore.Warper` over the photo's grid.  Direction lines alone
    leave the scale open; the engine's no-collapse rule then holds the warp's scale component
    at the identity's (docs/architecture.md), so the free border needs nothing from here.
    Contradicting constraints give a least-squares warp whose ``conflicts`` name them.
    """
    del width, height  # the grid knows the photo; kept so every method is called alike
    return warper.solve([c for c in constraints if c.enabled])


def solve_homography(constraints: Sequence, width: int, height: int) -> HomographyTransform:
    """The global answer from the same constraints (their direction lines)."""
    return upright_homography([c for c in constraints if isinstance(c, LinePair)], width, height)


def shifted(warp: Warp, dx: float, dy: float) -> Warp:
    """``warp`` followed by a translation by ``(-dx, -dy)``: an output frame starting at ``(dx, dy)``."""
    return Warp(warp.grid, warp.vertices - np.array([dx, dy]), warp.energy, warp.residuals, warp.solve_time_ms, warp.info)


@dataclass(frozen=True)
class Corrected:
    """A corrected photo: ``image`` and its ``mask`` (covered pixels), framed as ``rect``."""

    image: np.ndarray
    mask: np.ndarray
    rect: PixelRect


def _as_warp(transform, grid: Grid) -> Warp:
    return transform if isinstance(transform, Warp) else transform.as_warp(grid)


def correct(
    image: np.ndarray,
    transform,
    framing: Framing = Framing(),
    grid: Grid | None = None,
    quality: str = "exact",
    interpolation: str = "bilinear",
    progress=None,
) -> Corrected:
    """Render the corrected photo in the frame ``framing`` asks for.

    ``transform`` is a grid :class:`Warp` or a :class:`HomographyTransform` (rendered through
    its images of ``grid``'s vertices, grid default 200 cells).  For ``crop`` the whole warped
    photo is rendered first and the largest rectangle is taken in the renderer's own mask, so
    that the crop has no empty pixel at all.
    """
    from ..rendering.render import render

    h, w = image.shape[:2]
    if grid is None:
        grid = transform.grid if isinstance(transform, Warp) else Grid.for_image(w, h, cells=200)
    warp = _as_warp(transform, grid)
    rect = output_rect(warp, w, h, Framing("fit") if framing.mode == "crop" else framing, step=grid.cell_size)
    out, mask = render(image, shifted(warp, rect.x0, rect.y0), rect.shape, quality=quality,
                       interpolation=interpolation, progress=progress)
    if framing.mode != "crop":
        return Corrected(out, mask, rect)
    best = largest_rectangle(mask, w / h if framing.keep_aspect else None)
    if best is None:
        raise ValueError("the corrected photo covers no whole pixel: nothing to crop to")
    crop = PixelRect(rect.x0 + best.x0, rect.y0 + best.y0, rect.x0 + best.x1, rect.y0 + best.y1)
    sl = (slice(best.y0, best.y1), slice(best.x0, best.x1))
    return Corrected(np.ascontiguousarray(out[sl]), np.ascontiguousarray(mask[sl]), crop)


# --- sessions -----------------------------------------------------------------------------------


def new_session(photo_path: os.PathLike | str, method=None):
    """A perspective session on one photo: no constraints yet, AAAP, free border, crop framing."""
    from ..io.session import Method, Session

    # the correction solves the grid energy itself (its lines have no reference to leave out)
    return Session.new(photo_path, photo_path, method=method if method is not None else Method(name="aaap"), mode="perspective")


def solve_session(session, warper=None, method: str = "grid"):
    """Solve a perspective session: its grid warp (``method="grid"``) or the homography.

    Returns ``(transform, warper)``; pass the warper back while only constraints change.
    """
    from ..io.photos import image_size

    if method not in PERSPECTIVE_METHODS:
        raise ValueError(f"unknown method {method!r} (expected one of {', '.join(PERSPECTIVE_METHODS)})")
    width, height = image_size(session.moving_path)
    if method == "homography":
        return solve_homography(session.enabled_pairs(), width, height), warper
    warper = session.warper(reuse=warper)
    return solve(session.enabled_pairs(), warper, width, height), warper


def correct_session(session, method: str = "grid", quality: str = "exact", interpolation: str = "bilinear",
                    progress=None):
    """Solve and render a perspective session with its framing: ``(Corrected, transform, photo)``."""
    from ..io.photos import read_image

    photo = read_image(session.moving_path)
    transform, warper = solve_session(session, method=method)
    grid = warper.grid if warper is not None else None
    result = correct(photo.pixels, transform, session.framing, grid=grid, quality=quality,
                     interpolation=interpolation, progress=progress)
    return result, transform, photo
