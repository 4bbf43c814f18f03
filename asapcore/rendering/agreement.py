"""How well the warped moving photo's edge agrees with the reference photo's edge along a segment.

With exact constraints a pair's residual is always 0 px: the constraint holds by construction
and says nothing about whether the user marked the same edge in both photos.  What helps a
person judge a pair is the image evidence: across the segment, sample both the reference photo
and the *warped* moving photo on lines perpendicular to it, and find the shift along the normal
that best aligns their intensity gradients.  That shift (px, in the reference frame) is how far
the warped modern edge lies from the vintage edge; the confidence says how clearly the images
decide it (no edge, a repetitive pattern or a shift beyond the search range: low).

Gradients, not intensities, are compared, with normalised cross-correlation: a black-and-white
vintage print and a colour modern photo differ in brightness and contrast, not in where their
edges are.  An edge whose polarity flipped (dark on light became light on dark) still counts.

Pure numpy/OpenCV; the app runs it on its worker thread after a solve.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["Agreement", "to_grey", "edge_offset", "pair_agreements", "sample"]

#: how far (px) along the normal an offset is searched, each way
SEARCH_PX = 8.0
#: half width (px) of the profile compared at each shift
HALF_WIDTH_PX = 5.0
#: spacing (px) of the samples across the segment
STEP_PX = 0.5
#: points across the segment mapped exactly through the warp's inverse (the rest interpolated)
ANCHORS_ACROSS = 5


@dataclass(frozen=True)
class Agreement:
    """The edge offset of one segment.

    Attributes
    ----------
    offset : px along the segment's normal (``(-dy, dx)`` of the segment direction, reference frame)
        from the reference edge to the warped moving edge; NaN when nothing could be measured.
    confidence : 0..1; about 0.9 or more for one clear, matching edge.
    correlation : the normalised correlation (cosine) of the gradients at the best shift (-1..1).
    """

    offset: float
    confidence: float
    correlation: float = float("nan")

    @property
    def measured(self) -> bool:
        return math.isfinite(self.offset)


NOTHING = Agreement(float("nan"), 0.0)


def to_grey(image: np.ndarray) -> np.ndarray:
    """(h, w) float32 luminance of an (h, w), (h, w, 3) RGB or (h, w, 4) image of any integer depth."""
    a = np.asarray(image)
    scale = 1.0 / np.iinfo(a.dtype).max if np.issubdtype(a.dtype, np.integer) else 1.0
    if a.ndim == 3:
        a = a[..., :3].astype(np.float32)
        a = 0.299 * a[..., 0] + 0.587 * a[..., 1] + 0.114 * a[..., 2]
    return np.ascontiguousarray(a, dtype=np.float32) * np.float32(scale)


def sample(grey: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bilinear samples of ``grey`` at (n, 2) points (pixel centres at integers); NaN outside."""
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 2)
    h, w = grey.shape
    inside = np.isfinite(pts).all(axis=1) & (pts[:, 0] >= 0) & (pts[:, 0] <= w - 1) & (pts[:, 1] >= 0) & (pts[:, 1] <= h - 1)
    safe = np.where(inside[:, None], pts, 0).astype(np.float32)
    out = cv2.remap(grey, safe[:, 0].reshape(1, -1), safe[:, 1].reshape(1, -1), cv2.INTER_LINEAR).ravel()
    return np.where(inside, out, np.nan)


def _grid(segment, search: float, half_width: float, step: float):
    a, b = (np.asarray(p, dtype=float) for p in segment)
    d = b - a
    length = float(np.hypot(*d))
    if not length > 1.0:
        return None
    t = d / length
    n = np.array([-t[1], t[0]])
    n_along = int(np.clip(length / 2.0, 8, 64))
    u = np.linspace(0.1, 0.9, n_along) * length  # the ends are often where two edges meet
    reach = search + half_width
    s = np.arange(-reach, reach + step / 2, step)
    pts = a[None, None, :] + u[:, None, None] * t[None, None, :] + s[None, :, None] * n[None, None, :]
    return pts, s, n


def _ncc(x: np.ndarray, y: np.ndarray) -> float:
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 16:
        return float("nan")
    # not centred: gradients carry no brightness offset, and centring a window that holds the
    # edge against one that does not would make a negative "match" out of nothing
    x, y = x[ok], y[ok]
    den = math.sqrt(float((x * x).sum()) * float((y * y).sum()))
    return float((x * y).sum() / den) if den > 1e-12 else float("nan")


def _ncc_all(window: np.ndarray, moving: np.ndarray, width: int) -> np.ndarray:
    """:func:`_ncc` of ``window`` against every ``width``-wide slice of ``moving``, at once."""
    views = np.lib.stride_tricks.sliding_window_view(moving, width, axis=1)  # (along, shifts, width)
    x = window[:, None, :]
    ok = np.isfinite(x) & np.isfinite(views)
    xs = np.where(ok, x, 0.0)
    ys = np.where(ok, views, 0.0)
    num = (xs * ys).sum(axis=(0, 2))
    den = np.sqrt((xs * xs).sum(axis=(0, 2)) * (ys * ys).sum(axis=(0, 2)))
    count = ok.sum(axis=(0, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    return np.where((count >= 16) & (den > 1e-12), out, np.nan)


def edge_offset(reference_profiles: np.ndarray, warped_profiles: np.ndarray, step: float = STEP_PX,
                search: float = SEARCH_PX, min_contrast: float = 0.003) -> Agreement:
    """The shift along the normal that best aligns two sets of perpendicular profiles.

    Parameters
    ----------
    reference_profiles, warped_profiles : (n_along, n_across) intensities (NaN = no data) on the
        same sample positions, across the segment at spacing ``step``, centred on it.
    search : largest shift tried each way (px).
    min_contrast : the reference gradients' RMS (intensity per px, 0..1 intensities) below which
        there is no edge to measure.
    """
    gr = np.gradient(reference_profiles, step, axis=1)
    gm = np.gradient(warped_profiles, step, axis=1)
    k_max = int(round(search / step))
    n = gr.shape[1]
    lo, hi = k_max, n - k_max  # the compared window, centred on the segment
    if hi - lo < 3:
        return NOTHING
    window = gr[:, lo:hi]
    if not np.isfinite(window).any() or float(np.sqrt(np.nanmean(window * window))) < min_contrast:
        return NOTHING
    shifts = np.arange(-k_max, k_max + 1)
    scores = _ncc_all(window, gm, hi - lo)
    if not np.isfinite(scores).any():
        return NOTHING
    mag = np.where(np.isfinite(scores), np.abs(scores), -1.0)
    best = int(np.argmax(mag))
    peak = float(mag[best])
    frac = 0.0
    if 0 < best < len(shifts) - 1 and mag[best - 1] >= 0 and mag[best + 1] >= 0:
        y0, y1, y2 = mag[best - 1], mag[best], mag[best + 1]
        den = y0 - 2 * y1 + y2
        frac = float(np.clip(0.5 * (y0 - y2) / den, -0.5, 0.5)) if den < 0 else 0.0
    offset = (shifts[best] + frac) * step
    # distinctness: how much the best shift beats the next best candidate (another local peak,
    # as a repetitive pattern has); the slopes of the best peak itself are no rivals
    # of the same polarity: the other side of a bar or mullion, a few px away, matches with the
    # opposite sign and is no rival
    same = np.where(np.isfinite(scores), scores * math.copysign(1.0, scores[best]), 0.0).clip(min=0.0)
    inner = np.arange(1, len(same) - 1)
    peaks = inner[(same[inner] >= same[inner - 1]) & (same[inner] >= same[inner + 1]) & (inner != best)
                  & (same[inner] > 0)]
    rival = float(same[peaks].max()) if len(peaks) else 0.0
    confidence = max(0.0, peak) * float(np.clip(1.0 - max(0.0, rival) / max(peak, 1e-9), 0.0, 1.0))
    if best in (0, len(shifts) - 1):
        confidence = 0.0  # the true shift may lie beyond the search range
    return Agreement(float(offset), float(np.clip(confidence, 0.0, 1.0)), float(scores[best]))


def _across_weights(n: int, cols: np.ndarray) -> np.ndarray:
    """(n, len(cols)) linear-interpolation weights from the anchor columns to all n columns."""
    eye = np.eye(len(cols))
    return np.stack([np.interp(np.arange(n), cols, eye[k]) for k in range(len(cols))], axis=1)


def _measure(reference_grey, moving_grey, warp, segments, search, half_width, step, cancelled=None) -> list:
    grids = [_grid(seg, search, half_width, step) for seg in segments]
    live = [g for g in grids if g is not None]
    if not live:
        return [NOTHING] * len(grids)
    n_across = len(live[0][1])
    # warp.inverse is the costly part: invert a few columns across each segment, in one call for
    # all segments, and interpolate between them (the warp is smooth over the ~26 px a profile spans)
    cols = np.unique(np.linspace(0, n_across - 1, ANCHORS_ACROSS).round().astype(int))
    weights = _across_weights(n_across, cols)
    anchors = np.concatenate([g[0][:, cols].reshape(-1, 2) for g in live])
    mapped = np.asarray(warp.inverse(anchors), dtype=float)
    out, k = [], 0
    for g in grids:
        if g is None:
            out.append(NOTHING)
            continue
        if cancelled is not None and cancelled():
            break
        pts = g[0]
        m = mapped[k: k + len(pts) * len(cols)].reshape(len(pts), len(cols), 2)
        k += len(pts) * len(cols)
        src = np.einsum("sc,acd->asd", weights, m)
        ref = sample(reference_grey, pts.reshape(-1, 2)).reshape(pts.shape[:2])
        mov = sample(moving_grey, src.reshape(-1, 2)).reshape(pts.shape[:2])
        out.append(edge_offset(ref, mov, step=step, search=search))
    return out


def segment_agreement(reference_grey: np.ndarray, moving_grey: np.ndarray, warp, segment,
                      search: float = SEARCH_PX, half_width: float = HALF_WIDTH_PX,
                      step: float = STEP_PX) -> Agreement:
    """Agreement along ``segment`` ((x0, y0), (x1, y1)) of the reference frame: the reference photo
    against the moving photo seen through ``warp`` (sampled through ``warp.inverse``)."""
    return _measure(reference_grey, moving_grey, warp, [segment], search, half_width, step)[0]


def pair_agreements(reference_grey: np.ndarray, moving_grey: np.ndarray, warp, pairs: Iterable,
                    cancelled: Callable[[], bool] | None = None) -> dict:
    """``{pair id: Agreement}`` for the enabled line pairs.

    A pair's segment in the reference frame is its reference segment, or, for a direction-only
    line (no reference segment), where the warp puts its moving segment.  Point pairs have no
    segment and are left out.  ``cancelled()`` is checked between pairs (a newer solve waits);
    pairs not reached are left out.
    """
    ids, segments = [], []
    for pair in pairs:
        if not getattr(pair, "enabled", True) or not hasattr(pair, "kind"):
            continue
        if pair.reference is not None:
            seg = np.asarray(pair.reference, dtype=float)
        else:
            seg = np.asarray(warp(np.asarray(pair.moving, dtype=float)), dtype=float)
        ids.append(pair.id)
        segments.append(seg if np.isfinite(seg).all() else None)
    valid = [k for k, seg in enumerate(segments) if seg is not None]
    measured = _measure(reference_grey, moving_grey, warp, [segments[k] for k in valid], SEARCH_PX,
                        HALF_WIDTH_PX, STEP_PX, cancelled)
    out = {ids[k]: NOTHING for k, seg in enumerate(segments) if seg is None}
    for k, a in zip(valid, measured):
        out[ids[k]] = a
    return out
