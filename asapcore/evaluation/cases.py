"""Evaluation cases: a first image to detect lines in, a ground truth to carry them, held-out points.

Two families: ``planar`` (real pairs with a ground-truth homography) and ``parallax``
(synthetic scenes of :mod:`.scene`).  Both give the same thing: candidate line segments in
the first image that have a true counterpart in the second, a function carrying them there,
and held-out point correspondences that are never used as constraints.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .data import PlanarPair, apply_homography
from .lines import detect_segments, select_segments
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

    def valid(seg):
        t = np.linspace(0, 1, 5)[:, None]
        pts = seg[0] * (1 - t) + seg[1] * t
        q = np.c_[pts, np.ones(5)] @ H.T
        return bool(np.all(q[:, 2] > 0) and np.all(_inside(q[:, :2] / q[:, 2:3], size2, 2.0)))

    seg = select_segments(detect_segments(grey), max_lines, valid)
    carried = apply_homography(H, seg.reshape(-1, 2)).reshape(seg.shape)
    src = []
    while sum(len(s) for s in src) < heldout:
        cand = rng.uniform([0, 0], [size1[0] - 1, size1[1] - 1], size=(4 * heldout, 2))
        q = np.c_[cand, np.ones(len(cand))] @ H.T
        ok = (q[:, 2] > 0) & _inside(q[:, :2] / np.where(q[:, 2:3] > 0, q[:, 2:3], 1), size2, 0.0)
        src.append(cand[ok])
    src = np.concatenate(src)[:heldout]
    return Case(pair.name, "planar", size1, seg, carried, src, apply_homography(H, src))


def scene_case(scene: Scene, max_lines: int, rng: np.random.Generator, heldout: int = HELDOUT) -> Case:
    grey = scene.render("first")
    lab = scene.labels("first")
    cam = scene.first
    size1 = (cam.width, cam.height)

    def plane_of(seg) -> int:
        """The one plane under every sample of the segment and its surroundings, or SKY."""
        t = np.linspace(0, 1, 15)[:, None]
        pts = seg[0] * (1 - t) + seg[1] * t
        k = None
        for dx in (-3, 0, 3):
            for dy in (-3, 0, 3):
                xx = np.clip(np.round(pts[:, 0] + dx).astype(int), 0, cam.width - 1)
                yy = np.clip(np.round(pts[:, 1] + dy).astype(int), 0, cam.height - 1)
                ids = np.unique(lab[yy, xx])
                if len(ids) != 1 or ids[0] == SKY or (k is not None and ids[0] != k):
                    return SKY
                k = int(ids[0])
        return k

    def carry(seg, k):
        t = np.linspace(0, 1, 15)[:, None]
        pts = seg[0] * (1 - t) + seg[1] * t
        X, _ = scene.world_points(pts, np.full(len(pts), k))
        return scene.visible_in_second(X, np.full(len(pts), k), margin=2.0)

    def valid(seg):
        k = plane_of(seg)
        if k == SKY:
            return False
        _, ok = carry(seg, k)
        return bool(ok.all())

    seg = select_segments(detect_segments(grey), max_lines, valid)
    carried = []
    for s in seg:
        k = plane_of(s)
        X, _ = scene.world_points(s, np.full(2, k))
        carried.append(scene.second.project(X)[0])
    carried = np.array(carried).reshape(seg.shape)
    src, dst = scene.heldout(heldout, rng)
    return Case(scene.name, "parallax", size1, seg, carried, src, dst)
