"""Line pairs for the evaluation: detected in the first image, carried by the ground truth.

A person marks long, clearly visible edges spread over the photo; so do we: LSD segments of
the first image, longest first, chosen greedily to lie far from those already chosen
(farthest-point order, so the 4 lines are a subset of the 8 and the 8 of the 16).  Each is
carried to the second image by the ground truth.  Endpoint noise, "a person's hand", is drawn
once per *distinct* endpoint, so segments snapped to a common vertex stay joined.
"""
from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

from ..solve.constraints import LinePair

__all__ = ["detect_segments", "select_segments", "trim", "snap_endpoints", "make_pairs", "add_noise"]


def detect_segments(grey: np.ndarray, min_length: float | None = None) -> np.ndarray:
    """LSD segments of a grey uint8 image, shape (n, 2, 2) as ((x0, y0), (x1, y1)), longest first."""
    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    lines = lsd.detect(grey)[0]
    if lines is None:
        return np.zeros((0, 2, 2))
    seg = lines.reshape(-1, 2, 2).astype(float)
    length = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=1)
    if min_length is None:
        min_length = 0.06 * max(grey.shape)
    keep = length >= min_length
    seg, length = seg[keep], length[keep]
    return seg[np.argsort(-length)]


def trim(seg: np.ndarray, ok: Callable[[np.ndarray], np.ndarray], min_length: float, samples: int = 41):
    """The longest stretch of ``seg`` whose samples all pass ``ok`` (a mask function), or None.

    A person marks only the part of an edge seen in both photos: a segment leaving the second
    frame, or passing behind something there, is shortened to its longest usable stretch.
    """
    t = np.linspace(0, 1, samples)
    pts = seg[0][None, :] * (1 - t[:, None]) + seg[1][None, :] * t[:, None]
    good = np.asarray(ok(pts), dtype=bool)
    best, start, _run = (0, 0), None, 0
    for i, g in enumerate(np.r_[good, False]):
        if g and start is None:
            start = i
        elif not g and start is not None:
            if i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    if best[1] - best[0] < 2:
        return None
    a, b = pts[best[0]], pts[best[1] - 1]
    if np.linalg.norm(b - a) < min_length:
        return None
    return np.array([a, b])


def select_segments(segments: np.ndarray, count: int, valid: Callable[[np.ndarray], np.ndarray | None] | None = None,
                    pool: int = 8) -> np.ndarray:
    """Up to ``count`` long, well-spread segments, in the order they were chosen.

    ``valid`` returns the usable (possibly trimmed) segment or None.  From the ``pool * count``
    longest valid segments, the longest is taken first and then each
    time the one whose midpoint lies farthest from the chosen ones, weighted by its length
    (``distance * sqrt(length)``), so that both spread and length count.
    """
    kept: list[np.ndarray] = []
    for s in segments:
        s = s if valid is None else valid(s)
        if s is not None:
            kept.append(s)
        if len(kept) >= pool * count:
            break
    if not kept:
        return np.zeros((0, 2, 2))
    cand = np.array(kept)
    mids = cand.mean(axis=1)
    length = np.linalg.norm(cand[:, 1] - cand[:, 0], axis=1)
    chosen = [0]
    dist = np.linalg.norm(mids - mids[0], axis=1)
    while len(chosen) < min(count, len(cand)):
        score = dist * np.sqrt(length)
        score[chosen] = -1
        k = int(np.argmax(score))
        if score[k] <= 0:
            break
        chosen.append(k)
        dist = np.minimum(dist, np.linalg.norm(mids - mids[k], axis=1))
    return cand[chosen]


def snap_endpoints(segments: np.ndarray, tolerance: float = 3.0) -> np.ndarray:
    """Endpoints closer than ``tolerance`` px merged into their mean (shared vertices)."""
    seg = np.array(segments, dtype=float)
    pts = seg.reshape(-1, 2)
    label = -np.ones(len(pts), dtype=int)
    for i in range(len(pts)):
        if label[i] >= 0:
            continue
        near = np.flatnonzero((np.linalg.norm(pts - pts[i], axis=1) <= tolerance) & (label < 0))
        label[near] = i
    for lab in np.unique(label):
        m = label == lab
        pts[m] = pts[m].mean(axis=0)
    return pts.reshape(seg.shape)


def make_pairs(moving: np.ndarray, reference: np.ndarray, kind: str = "flexible") -> list[LinePair]:
    """LinePairs from matching segment arrays (n, 2, 2)."""
    return [
        LinePair(moving=(tuple(m[0]), tuple(m[1])), reference=(tuple(r[0]), tuple(r[1])), kind=kind, id=k)
        for k, (m, r) in enumerate(zip(moving, reference))
    ]


def add_noise(moving: np.ndarray, reference: np.ndarray, sigma: float, rng: np.random.Generator,
              both: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Gaussian endpoint noise of ``sigma`` px per coordinate, one draw per distinct endpoint.

    An endpoint is identified by its moving and reference positions together, so two
    segments that share a vertex in both images keep sharing it.  ``both`` puts noise on the
    moving side too (a person clicks in both photos); otherwise only the reference moves.
    """
    mv = np.array(moving, dtype=float)
    rf = np.array(reference, dtype=float)
    if sigma <= 0:
        return mv, rf
    keys = np.round(np.c_[mv.reshape(-1, 2), rf.reshape(-1, 2)], 6)
    uniq, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.ravel()
    n_ref = rng.normal(0.0, sigma, size=(len(uniq), 2))
    n_mov = rng.normal(0.0, sigma, size=(len(uniq), 2)) if both else np.zeros((len(uniq), 2))
    mv = (mv.reshape(-1, 2) + n_mov[inverse]).reshape(mv.shape)
    rf = (rf.reshape(-1, 2) + n_ref[inverse]).reshape(rf.shape)
    return mv, rf
