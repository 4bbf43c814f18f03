"""Comparison pictures that stay readable between a black-and-white vintage photo and a colour
modern one: a luminance-normalised difference and an edge overlay.

A plain difference of a sepia print and a colour photo is mostly the colour and exposure gap,
not misalignment.  Here each photo's luminance is standardised over the area both cover (zero
mean, unit spread), so what remains is structure; the edge overlay draws each photo's edges in
its own colour over a dimmed reference, white where they coincide.
"""
from __future__ import annotations

import cv2
import numpy as np

from .agreement import to_grey

__all__ = ["luminance_difference", "edge_overlay"]


def _standardise(luma: np.ndarray, mask: np.ndarray) -> np.ndarray:
    vals = luma[mask]
    if vals.size < 2:
        return np.zeros_like(luma)
    spread = float(vals.std()) or 1.0
    return (luma - float(vals.mean())) / spread


def luminance_difference(reference: np.ndarray, warped: np.ndarray, mask: np.ndarray, gain: float = 80.0) -> np.ndarray:
    """(h, w) uint8: |standardised reference luma - standardised warped luma| * gain; 0 outside ``mask``.

    Parameters
    ----------
    reference, warped : (h, w) or (h, w, 3/4) images of the same size, any integer depth or float 0..1.
    mask : (h, w) bool, where the warped photo covers the frame.
    gain : grey levels per standard deviation of difference.
    """
    mask = np.asarray(mask, bool)
    a = _standardise(to_grey(reference), mask)
    b = _standardise(to_grey(warped), mask)
    out = np.clip(np.abs(a - b) * gain, 0, 255).astype(np.uint8)
    out[~mask] = 0
    return out


def _edges(luma: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Canny edges with thresholds from the image's own gradient spread (photos differ in contrast)."""
    u8 = np.clip(luma * 255, 0, 255).astype(np.uint8)
    u8 = cv2.GaussianBlur(u8, (0, 0), 1.0)
    gx = cv2.Sobel(u8, cv2.CV_32F, 1, 0)
    gy = cv2.Sobel(u8, cv2.CV_32F, 0, 1)
    mag = np.hypot(gx, gy)[mask]
    high = float(np.percentile(mag, 90)) if mag.size else 100.0
    high = max(high, 8.0)
    return cv2.Canny(u8, high * 0.4, high, L2gradient=True) > 0


def edge_overlay(reference: np.ndarray, warped: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(h, w, 3) uint8 RGB: the dimmed reference, its edges magenta, the warped photo's edges green,
    white where both have an edge (within a pixel)."""
    mask = np.asarray(mask, bool)
    ref_l, mov_l = to_grey(reference), to_grey(warped)
    everywhere = np.ones_like(mask)
    e_ref = _edges(ref_l, everywhere)
    e_mov = _edges(mov_l, mask) & cv2.erode(mask.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    near_ref = cv2.dilate(e_ref.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    near_mov = cv2.dilate(e_mov.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    grey = (np.clip(ref_l, 0, 1) * 110).astype(np.uint8)
    out = np.repeat(grey[..., None], 3, axis=2)
    out[e_ref] = (230, 60, 230)
    out[e_mov] = (60, 230, 90)
    out[(e_ref & near_mov) | (e_mov & near_ref)] = (255, 255, 255)
    return out
