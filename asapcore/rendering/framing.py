"""Output framing of a single-photo correction: keep the size, fit the whole photo, or crop.

A perspective correction moves the photo's border: corners pull in, edges bow out.  The output
frame is chosen here, in the corrected photo's coordinates (pixel centres at whole numbers, as
everywhere in Rephoto):

- ``keep``: the original photo's frame, ``[0, w) x [0, h)`` pixels;
- ``fit``: the smallest pixel frame holding the whole warped photo (empty corners stay);
- ``crop``: the largest axis-aligned rectangle of output pixels that are all covered by the
  warped photo, optionally with a given aspect ratio (the photo's own by default).

The crop is decided on a coverage mask of pixel centres (the same test the renderer's mask
uses), by a row-by-row maximal-rectangle sweep that is exact on that mask.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "FRAMINGS",
    "Framing",
    "PixelRect",
    "largest_rectangle",
    "border_outline",
    "coverage_mask",
    "fit_rect",
    "output_rect",
]

FRAMINGS = ("keep", "fit", "crop")


@dataclass(frozen=True)
class Framing:
    """How the corrected photo is framed.

    Parameters
    ----------
    mode : {"keep", "fit", "crop"}
    keep_aspect : bool
        ``crop`` only: the rectangle keeps the original photo's width / height ratio.
    """

    mode: str = "crop"
    keep_aspect: bool = False

    def __post_init__(self) -> None:
        if self.mode not in FRAMINGS:
            raise ValueError(f"framing must be one of {', '.join(FRAMINGS)}, got {self.mode!r}")
        if not isinstance(self.keep_aspect, bool):
            raise ValueError(f"keep_aspect must be true or false, got {self.keep_aspect!r}")


@dataclass(frozen=True)
class PixelRect:
    """Output pixels ``x0 <= column < x1``, ``y0 <= row < y1`` in the corrected photo's frame."""

    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def width(self) -> int:
        return self.x1 - self.x0

    @property
    def height(self) -> int:
        return self.y1 - self.y0

    @property
    def area(self) -> int:
        return max(0, self.width) * max(0, self.height)

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)``, as numpy and the renderer want it."""
        return self.height, self.width

    def scaled(self, factor: float) -> PixelRect:
        return PixelRect(*(int(round(v * factor)) for v in (self.x0, self.y0, self.x1, self.y1)))


def _aspect_fit(w: int, h: int, aspect: float) -> tuple[int, int]:
    """Largest ``(w', h')`` with ``w' = round(aspect * h')``, ``w' <= w``, ``h' <= h``."""
    hh = min(h, int(math.floor((w + 0.5) / aspect)) + 1)
    while hh > 0 and int(math.floor(aspect * hh + 0.5)) > w:
        hh -= 1
    if hh <= 0:
        return 0, 0
    return int(math.floor(aspect * hh + 0.5)), hh


def largest_rectangle(mask: np.ndarray, aspect: float | None = None) -> PixelRect | None:
    """Largest axis-aligned rectangle of True pixels in ``mask``.

    Parameters
    ----------
    mask : bool ndarray of shape (rows, columns).
    aspect : float or None
        If given, only rectangles whose width is ``round(aspect * height)`` count.

    Returns
    -------
    PixelRect in the mask's pixel indices (``x`` columns, ``y`` rows), or None if the mask is
    all False.

    Notes
    -----
    Each row is the bottom of the rectangles considered there; for every column the rectangle
    as tall as the run of True above it and as wide as all those rows allow is a candidate.
    Every rectangle that cannot grow (a maximal one) is such a candidate, so the best
    candidate is the best rectangle; with ``aspect`` the best aspect-kept rectangle inside
    each candidate is taken.  O(rows x columns), vectorised along the rows.
    """
    m = np.asarray(mask, dtype=bool)
    if m.ndim != 2:
        raise ValueError(f"mask must be 2-D, got shape {m.shape}")
    rows, cols = m.shape
    if aspect is not None and not (math.isfinite(aspect) and aspect > 0):
        raise ValueError(f"aspect must be a positive number, got {aspect}")
    height = np.zeros(cols, dtype=np.int64)
    left = np.zeros(cols, dtype=np.int64)
    right = np.full(cols, cols, dtype=np.int64)
    idx = np.arange(cols)
    best, best_area = None, 0
    for r in range(rows):
        row = m[r]
        height = np.where(row, height + 1, 0)
        # start of the run of True holding each column (on this row), and its end
        run_left = np.maximum.accumulate(np.where(row, 0, idx + 1))
        run_right = np.minimum.accumulate(np.where(row, cols, idx)[::-1])[::-1]
        left = np.where(row, np.maximum(left, run_left), 0)
        right = np.where(row, np.minimum(right, run_right), cols)
        width = np.where(row, right - left, 0)
        if aspect is None:
            area = width * height
            c = int(np.argmax(area))
            if area[c] > best_area:
                best_area = int(area[c])
                best = PixelRect(int(left[c]), r - int(height[c]) + 1, int(right[c]), r + 1)
            continue
        # each candidate's best aspect-kept rectangle: as tall as it can be with w = round(a h)
        hh = np.minimum(height, np.floor((width + 0.5) / aspect).astype(np.int64) + 1)
        ww = np.floor(aspect * hh + 0.5).astype(np.int64)
        over = (ww > width) & (hh > 0)
        while np.any(over):  # a step or two at most: rounding
            hh = np.where(over, hh - 1, hh)
            ww = np.floor(aspect * hh + 0.5).astype(np.int64)
            over = (ww > width) & (hh > 0)
        area = np.where(hh > 0, ww * hh, 0)
        c = int(np.argmax(area))
        if area[c] > best_area:
            best_area = int(area[c])
            x0 = int(left[c]) + (int(width[c]) - int(ww[c])) // 2  # centred in its candidate
            top = r - int(height[c]) + 1
            y0 = top + (int(height[c]) - int(hh[c])) // 2
            best = PixelRect(x0, y0, x0 + int(ww[c]), y0 + int(hh[c]))
    return best


# --- the warped photo's outline and coverage ----------------------------------------------------


def border_outline(transform, width: int, height: int, step: float) -> np.ndarray:
    """The image of the photo's border under ``transform``: a closed polygon (n, 2).

    The border ``[-0.5, w - 0.5] x [-0.5, h - 0.5]`` is sampled every ``step`` pixels or
    closer; for a grid warp pass its cell size, so that every grid line crossing is a vertex
    and the polygon is exact (a bilinear cell maps a straight border piece to a straight line).
    """
    x0, y0, x1, y1 = -0.5, -0.5, width - 0.5, height - 0.5

    def side(a, b):
        n = max(1, int(math.ceil(math.hypot(b[0] - a[0], b[1] - a[1]) / step)))
        t = np.arange(n)[:, None] / n
        return np.asarray(a)[None, :] * (1 - t) + np.asarray(b)[None, :] * t

    pts = [side((x0, y0), (x1, y0)), side((x1, y0), (x1, y1)), side((x1, y1), (x0, y1)), side((x0, y1), (x0, y0))]
    border = np.concatenate(pts)
    if hasattr(transform, "grid"):
        # add every grid line crossing of the border, so the polygon follows the cells exactly
        g = transform.grid
        gx = g.origin[0] + g.cell_size * np.arange(g.nx + 1)
        gy = g.origin[1] + g.cell_size * np.arange(g.ny + 1)
        gx = gx[(gx > x0) & (gx < x1)]
        gy = gy[(gy > y0) & (gy < y1)]
        extra = np.concatenate(
            [
                np.stack([gx, np.full_like(gx, y0)], 1),
                np.stack([np.full_like(gy, x1), gy], 1),
                np.stack([gx[::-1], np.full_like(gx, y1)], 1),
                np.stack([np.full_like(gy, x0), gy[::-1]], 1),
            ]
        )
        border = _merge_along_border(border, extra, width, height)
    return np.asarray(transform(border), dtype=float)


def _merge_along_border(a: np.ndarray, b: np.ndarray, width: int, height: int) -> np.ndarray:
    """Points of both sets, ordered clockwise along the border by their arc position."""
    pts = np.concatenate([a, b])
    w, h = width, height
    x, y = pts[:, 0] + 0.5, pts[:, 1] + 0.5
    eps = 1e-9
    s = np.where(
        np.abs(y) < eps,
        x,
        np.where(
            np.abs(x - w) < eps,
            w + y,
            np.where(np.abs(y - h) < eps, w + h + (w - x), 2 * w + h + (h - y)),
        ),
    )
    order = np.argsort(s, kind="stable")
    s, pts = s[order], pts[order]
    keep = np.r_[True, np.diff(s) > 1e-9]
    return pts[keep]


def fit_rect(outline: np.ndarray) -> PixelRect:
    """The smallest pixel frame whose pixels cover the polygon ``outline``."""
    lo = outline.min(axis=0)
    hi = outline.max(axis=0)
    x0, y0 = (int(math.floor(v + 0.5)) for v in lo)
    x1, y1 = (int(math.ceil(v - 0.5)) + 1 for v in hi)
    return PixelRect(x0, y0, max(x1, x0 + 1), max(y1, y0 + 1))


def coverage_mask(outline: np.ndarray, rect: PixelRect, scale: float = 1.0, margin: float = 0.0) -> np.ndarray:
    """Pixel centres of ``rect`` (sampled every ``1 / scale`` px) inside the polygon ``outline``.

    ``margin`` px: only centres at least that far inside count (a safety band against the
    difference between this test and the renderer's own for pixels right on the edge).
    Returns a bool array of shape ``(ceil(h * scale), ceil(w * scale))``.
    """
    import cv2

    h = max(1, int(math.ceil(rect.height * scale)))
    w = max(1, int(math.ceil(rect.width * scale)))
    # polygon in mask pixel units; mask pixel (i, j) has its centre at rect.x0 + i / scale
    poly = (outline - np.array([rect.x0, rect.y0], dtype=float)) * scale
    shift = 8
    pts = np.round(poly * (1 << shift)).astype(np.int32).reshape(-1, 1, 2)
    mask = np.zeros((h, w), dtype=np.uint8)
    cv2.fillPoly(mask, [pts], 1, lineType=cv2.LINE_8, shift=shift)
    inside = mask.astype(bool)
    # fillPoly's rule for centres on the edge is its own, and its line steps may skip a pixel
    # the edge grazes: drop the pixels the edge is drawn through and their neighbours (and more
    # for a requested margin), so that every pixel left lies inside with its whole square
    k = 3 + int(math.ceil(margin * scale)) * 2
    edge: np.ndarray = np.zeros((h, w), dtype=np.uint8)
    cv2.polylines(edge, [pts], True, 1, thickness=1, lineType=cv2.LINE_8, shift=shift)
    edge = cv2.dilate(edge, np.ones((k, k), np.uint8))
    return inside & ~edge.astype(bool)


def output_rect(
    transform,
    width: int,
    height: int,
    framing: Framing,
    step: float | None = None,
    scale: float = 1.0,
) -> PixelRect:
    """The output frame of ``framing`` for a photo of ``width`` x ``height`` under ``transform``.

    ``scale`` < 1 decides a crop on a coarser mask (for live display); the rectangle is then
    in full-resolution pixels but may be a few pixels short of the largest.
    """
    if framing.mode == "keep":
        return PixelRect(0, 0, width, height)
    outline = border_outline(transform, width, height, step or max(4.0, max(width, height) / 200))
    frame = fit_rect(outline)
    if framing.mode == "fit":
        return frame
    mask = coverage_mask(outline, frame, scale=scale)
    aspect = width / height if framing.keep_aspect else None  # mask pixels are square at any scale
    best = largest_rectangle(mask, aspect)
    if best is None:
        return PixelRect(frame.x0, frame.y0, frame.x0 + 1, frame.y0 + 1)
    if scale == 1.0:
        return PixelRect(best.x0 + frame.x0, best.y0 + frame.y0, best.x1 + frame.x0, best.y1 + frame.y0)
    # back to full pixels: those whose centres lie in the union of the chosen mask pixels' squares
    # (mask pixel i is centred on frame.x0 + i / scale and spans 1 / scale)
    f = 1.0 / scale
    x0 = frame.x0 + int(math.ceil((best.x0 - 0.5) * f))
    y0 = frame.y0 + int(math.ceil((best.y0 - 0.5) * f))
    x1 = frame.x0 + int(math.floor((best.x1 - 0.5) * f)) + 1
    y1 = frame.y0 + int(math.floor((best.y1 - 0.5) * f)) + 1
    return PixelRect(x0, y0, max(x1, x0 + 1), max(y1, y0 + 1))
