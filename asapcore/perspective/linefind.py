"""Segments worth straightening, found in the photo: the quick actions' proposals.

Straight edges are detected (OpenCV's Fast Line Detector, or LSD without the contrib module),
then kept when they are long, nearly vertical or nearly horizontal, and agree on a vanishing
point: architectural verticals of one photo meet in one point (often far away), and so do the
horizontals of one facade.  A segment that is merely near-vertical but points elsewhere (a
lamp post leaning, a diagonal roof) is left out.  The chosen ones are spread over the photo:
long segments close to an already chosen one add little and crowd the view.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Suggestion", "detect_segments", "propose", "vanishing_point"]

#: most pixels the detector looks at (the photo is shrunk to this first)
DETECT_PIXELS = 1_500_000


@dataclass(frozen=True)
class Suggestion:
    """A proposed constraint: ``segment`` ((x0, y0), (x1, y1)) should become ``kind``."""

    segment: tuple
    kind: str  # "vertical" or "horizontal"
    length: float
    tilt: float  # degrees off its target direction in the photo as it is


def detect_segments(image: np.ndarray, min_length: float = 20.0) -> np.ndarray:
    """Straight segments in an image (grey or RGB, any dtype): (n, 4) rows ``x0 y0 x1 y1``."""
    import cv2

    img = np.asarray(image)
    if img.dtype != np.uint8:
        top = float(img.max()) if img.size else 1.0
        img = np.clip(img.astype(np.float64) * (255.0 / max(top, 1e-12)), 0, 255).astype(np.uint8)
    if img.ndim == 3:
        img = img[:, :, :3].mean(axis=2).astype(np.uint8) if img.shape[2] >= 3 else img[:, :, 0]
    grey = np.ascontiguousarray(img)
    h, w = grey.shape
    scale = min(1.0, math.sqrt(DETECT_PIXELS / (w * h)))
    if scale < 1.0:
        grey = cv2.resize(grey, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    if hasattr(cv2, "ximgproc") and hasattr(cv2.ximgproc, "createFastLineDetector"):
        lines = cv2.ximgproc.createFastLineDetector(length_threshold=max(6, int(min_length * scale))).detect(grey)
    else:
        lines = cv2.createLineSegmentDetector().detect(grey)[0]
    if lines is None:
        return np.zeros((0, 4))
    seg = np.asarray(lines, dtype=float).reshape(-1, 4)  # (N, 4) in OpenCV 5, (N, 1, 4) in 4.x
    seg = (seg + 0.5) / scale - 0.5  # pixel centres at whole numbers in both copies
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return seg[length >= min_length]


def _tilt(seg: np.ndarray, kind: str) -> np.ndarray:
    dx, dy = seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1]
    if kind == "vertical":
        a = np.degrees(np.arctan2(dx, dy))
    else:
        a = np.degrees(np.arctan2(-dy, dx))
    return (a + 90) % 180 - 90  # in [-90, 90): a segment has no arrow


def _homogeneous_lines(seg: np.ndarray, centre: np.ndarray, scale: float) -> np.ndarray:
    a = np.c_[(seg[:, :2] - centre) / scale, np.ones(len(seg))]
    b = np.c_[(seg[:, 2:] - centre) / scale, np.ones(len(seg))]
    ln = np.cross(a, b)
    return ln / np.linalg.norm(ln[:, :2], axis=1, keepdims=True)


def _angle_to_point(seg: np.ndarray, vp: np.ndarray, centre: np.ndarray, scale: float) -> np.ndarray:
    """Angle (degrees) between each segment and the direction from its midpoint to ``vp``."""
    mid = ((seg[:, :2] + seg[:, 2:]) / 2 - centre) / scale
    d = seg[:, 2:] - seg[:, :2]
    if abs(vp[2]) > 1e-12:
        to = vp[:2] / vp[2] - mid
    else:
        to = np.broadcast_to(vp[:2], mid.shape)
    cross = d[:, 0] * to[:, 1] - d[:, 1] * to[:, 0]
    dot = d[:, 0] * to[:, 0] + d[:, 1] * to[:, 1]
    return np.degrees(np.abs(np.arctan2(np.abs(cross), np.abs(dot))))


def vanishing_point(seg: np.ndarray, centre, scale: float, tol_deg: float = 1.0, iterations: int = 300, seed: int = 0):
    """RANSAC vanishing point of segments (homogeneous, in ``(p - centre) / scale`` units).

    Returns ``(vp, inliers)``: the point as a unit 3-vector (``vp[2] == 0`` at infinity) fitted
    to all inliers by least squares, and the bool mask of segments within ``tol_deg`` of it.
    """
    n = len(seg)
    centre = np.asarray(centre, dtype=float)
    if n == 0:
        return np.array([0.0, 1.0, 0.0]), np.zeros(0, bool)
    lines = _homogeneous_lines(seg, centre, scale)
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    rng = np.random.default_rng(seed)
    best, best_score = None, -1.0
    p = length / length.sum()
    for _ in range(iterations if n > 2 else 1):
        if n >= 2:
            i, j = rng.choice(n, 2, replace=False, p=p)
            vp = np.cross(lines[i], lines[j])
        else:
            vp = np.r_[seg[0, 2:] - seg[0, :2], 0.0]
        if not np.any(vp):
            continue
        vp = vp / np.linalg.norm(vp)
        inl = _angle_to_point(seg, vp, centre, scale) < tol_deg
        score = float(length[inl].sum())
        if score > best_score:
            best, best_score = vp, score
    if best is None:
        return np.array([0.0, 1.0, 0.0]), np.zeros(n, bool)
    inl = _angle_to_point(seg, best, centre, scale) < tol_deg
    if inl.sum() >= 2:
        # least-squares point of the inliers' lines, weighted by length
        A = lines[inl] * length[inl, None]
        _, _, vt = np.linalg.svd(A)
        vp = vt[-1] / np.linalg.norm(vt[-1])
        inl2 = _angle_to_point(seg, vp, centre, scale) < tol_deg
        if inl2.sum() >= inl.sum():
            best, inl = vp, inl2
    return best, inl


def _spread(seg: np.ndarray, length: np.ndarray, count: int, reach: float) -> list[int]:
    """Greedy choice of long segments spread over the photo.

    Each step takes the segment with the best ``length * min(1, distance / reach)``, where
    ``distance`` is from its midpoint to the nearest chosen segment's: a long segment next to a
    chosen one is worth little, a shorter one in an empty region is worth its length.
    """
    mids = (seg[:, :2] + seg[:, 2:]) / 2
    chosen: list[int] = []
    near = np.full(len(seg), np.inf)
    top = float(length.max()) if len(length) else 1.0
    for _ in range(min(count, len(seg))):
        score = length / top * np.minimum(1.0, near / reach)
        score[chosen] = -1
        i = int(np.argmax(score))
        if score[i] < 0.05:  # what is left is short or sits on a chosen one
            break
        chosen.append(i)
        near = np.minimum(near, np.linalg.norm(mids - mids[i], axis=1))
    return chosen


def propose(
    image: np.ndarray | None = None,
    kinds: tuple = ("vertical", "horizontal"),
    segments: np.ndarray | None = None,
    size: tuple[int, int] | None = None,
    max_tilt: float = 20.0,
    min_length: float | None = None,
    count: int = 24,
    vp_tolerance: float = 1.0,
) -> list[Suggestion]:
    """Proposed vertical / horizontal constraints, best first within each kind.

    Parameters
    ----------
    image : the photo (or pass ``segments`` and ``size`` already detected).
    kinds : which kinds to propose.
    max_tilt : degrees a segment may lean off its kind's direction.
    min_length : shortest segment considered (default 6 % of the photo's long side).
    count : most suggestions per kind.
    vp_tolerance : degrees a segment may miss the vanishing point of its kind.
    """
    if segments is None:
        if image is None:
            raise ValueError("propose needs an image or segments")
        size = (image.shape[1], image.shape[0])
        segments = detect_segments(image)
    if size is None:
        raise ValueError("propose needs the photo size with segments")
    w, h = size
    seg = np.asarray(segments, dtype=float).reshape(-1, 4)
    long_side = max(w, h)
    if min_length is None:
        min_length = 0.06 * long_side
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    out: list[Suggestion] = []
    for kind in kinds:
        tilt = _tilt(seg, kind)
        keep = (np.abs(tilt) <= max_tilt) & (length >= min_length)
        cand = seg[keep]
        if len(cand) == 0:
            continue
        cl, ct = length[keep], tilt[keep]
        _, inl = vanishing_point(cand, centre, long_side, tol_deg=vp_tolerance)
        if inl.sum() >= 2:
            cand, cl, ct = cand[inl], cl[inl], ct[inl]
        chosen = _spread(cand, cl, count, reach=0.25 * long_side)
        for i in chosen:
            s = cand[i]
            # vertical segments run top to bottom, horizontal ones left to right: stable for people
            if (kind == "vertical" and s[1] > s[3]) or (kind == "horizontal" and s[0] > s[2]):
                s = np.r_[s[2:], s[:2]]
            r = [round(float(v), 2) for v in s]  # hundredths of a pixel: more is noise, and files stay readable
            out.append(Suggestion(((r[0], r[1]), (r[2], r[3])), kind, float(cl[i]), float(ct[i])))
    return out
