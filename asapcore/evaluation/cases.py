"""Evaluation cases: a first image to detect lines in, a ground truth to carry them, held-out points.

Two families: ``planar`` (real pairs with a ground-truth homography) and ``parallax``
(synthetic scenes of :mod:`.scene`).  Both give the same thing: candidate line segments in
the first image that have a true counterpart in the second, a function carrying them there,
and held-out point correspondences that are never used as constraints.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .data import PlanarPair, apply_homography
from .lines import detect_segments, select_segments, trim
from .scene import SKY, Scene

__all__ = ["Case", "planar_case", "scene_case", "HELDOUT"]

HELDOUT = 500


@dataclass
class Case:
    """One pair of views with exact correspondences.

    Attributes
    ----------
    name, family : e.g. ``"graf 1->3"``, ``"planar"``.
    size : (width, height) of the first (moving) image.
    segments : (n, 2, 2) chosen first-image segments, in selection order (prefixes are nested).
    carried : (n, 2, 2) their true counterparts in the second image.
    heldout_src, heldout_dst : (h, 2) held-out correspondences.
    """

    name: str
    family: str
    size: tuple[int, int]
    segments: np.ndarray
    carried: np.ndarray
    heldout_src: np.ndarray
    heldout_dst: np.ndarray


def _inside(p: np.ndarray, size, margin: float) -> np.ndarray:
    w, h = size
    return (p[:, 0] >= margin) & (p[:, 0] <= w - 1 - margin) & (p[:, 1] >= margin) & (p[:, 1] <= h - 1 - margin)


def planar_case(pair: PlanarPair, max_lines: int, rng: np.random.Generator, heldout: int = HELDOUT) -> Case:
    grey, size2 = pair.load()
    size1 = (grey.shape[1], grey.shape[0])
    H = pair.H

    def ok(pts):
        q = np.c_[pts, np.ones(len(pts))] @ H.T
        w = np.where(q[:, 2:3] > 0, q[:, 2:3], 1.0)
        return (q[:, 2] > 0) & _inside(q[:, :2] / w, size2, 2.0)

    min_len = 0.06 * max(size1)

    def valid(seg):
        return trim(seg, ok, min_len)

    seg = select_segments(detect_segments(grey), max_lines, valid)
    carried = apply_homography(H, seg.reshape(-1, 2)).reshape(seg.shape)
    drawn: list[np.ndarray] = []
    while sum(len(s) for s in drawn) < heldout:
        cand = rng.uniform([0, 0], [size1[0] - 1, size1[1] - 1], size=(4 * heldout, 2))
        q = np.c_[cand, np.ones(len(cand))] @ H.T
        keep = (q[:, 2] > 0) & _inside(q[:, :2] / np.where(q[:, 2:3] > 0, q[:, 2:3], 1), size2, 0.0)
        drawn.append(cand[keep])
    src = np.concatenate(drawn)[:heldout]
    return Case(pair.name, "planar", size1, seg, carried, src, apply_homography(H, src))


def scene_case(scene: Scene, max_lines: int, rng: np.random.Generator, heldout: int = HELDOUT) -> Case:
    grey = scene.render("first")
    lab = scene.labels("first")
    cam = scene.first
    size1 = (cam.width, cam.height)

    def plane_of(seg) -> int:
        """The surface the segment lies on, or SKY.

        Inside a surface both sides show the same plane; on a silhouette the edge belongs to
        the nearer of the two sides (the sky is farthest); on a crease (facade meets ground)
        it lies on both, and either carries it correctly.
        """
        t = np.linspace(0.1, 0.9, 9)[:, None]
        pts = seg[0] * (1 - t) + seg[1] * t
        d = seg[1] - seg[0]
        n = np.array([-d[1], d[0]]) / np.linalg.norm(d)
        sides = []
        for off in (3.0, -3.0):
            q = pts + off * n
            xx = np.clip(np.round(q[:, 0]).astype(int), 0, cam.width - 1)
            yy = np.clip(np.round(q[:, 1]).astype(int), 0, cam.height - 1)
            ids = np.unique(lab[yy, xx])
            if len(ids) != 1:
                return SKY
            sides.append(int(ids[0]))
        ks = [k for k in sides if k != SKY]
        if not ks:
            return SKY
        if len(set(ks)) == 1:
            return ks[0]
        depth = []
        for k in ks:
            X, _ = scene.world_points(pts, np.full(len(pts), k))
            depth.append(np.linalg.norm(X - np.asarray(cam.centre), axis=1).mean())
        return ks[int(np.argmin(depth))]

    min_len = 0.06 * max(size1)
    planes = {}

    def valid(seg):
        k = plane_of(seg)
        if k == SKY:
            return None

        def ok(pts):
            X, _ = scene.world_points(pts, np.full(len(pts), k))
            return scene.visible_in_second(X, np.full(len(pts), k), margin=2.0)[1]

        out = trim(seg, ok, min_len)
        if out is not None:
            planes[out.tobytes()] = k
        return out

    seg = select_segments(detect_segments(grey), max_lines, valid)
    images: list[np.ndarray] = []
    for s in seg:
        k = planes[s.tobytes()]
        X, _ = scene.world_points(s, np.full(2, k))
        images.append(scene.second.project(X)[0])
    carried = np.array(images).reshape(seg.shape)
    src, dst = scene.heldout(heldout, rng)
    return Case(scene.name, "parallax", size1, seg, carried, src, dst)
