"""Leaning photos with a known answer: a fronto-parallel picture seen by a tilted camera.

``keystone(image, pitch, yaw, roll)`` makes the photo a camera rotated by those angles would
have taken of a flat, fronto-parallel ``image`` (a facade), and returns the homography that
undoes it.  ``facade(width, height)`` draws such a flat facade (windows, floors, a cornice)
where no shippable photo is at hand.  Tests and the evaluation use both: after correction,
lines that are vertical in the facade must be vertical, and the map must be the true one up to
what the constraints cannot know (scale and position along each axis).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .upright import _rotation, apply_homography

__all__ = ["Keystoned", "keystone", "facade", "facade_lines"]


@dataclass(frozen=True)
class Keystoned:
    """A synthetic leaning photo.

    Attributes
    ----------
    photo : the leaning photo, ``(height, width[, c])``.
    to_front : 3 x 3 homography, leaning-photo pixels -> fronto-parallel pixels (the truth).
    to_photo : its inverse.
    """

    photo: np.ndarray
    to_front: np.ndarray
    to_photo: np.ndarray


def keystone(image: np.ndarray, size: tuple[int, int], pitch: float = 12.0, yaw: float = 0.0, roll: float = 0.0,
             focal: float | None = None, zoom: float = 1.0) -> Keystoned:
    """The photo of the flat ``image`` taken by a camera rotated by (pitch, yaw, roll) degrees.

    ``size`` is the leaning photo's ``(width, height)``; it shows the middle of ``image``,
    magnified by ``zoom``, and every pixel of it comes from inside ``image`` (a ValueError says so
    otherwise: pick a larger image or a smaller angle).
    """
    import cv2

    w, h = size
    f = float(focal) if focal is not None else float(max(w, h))
    H_img, W_img = image.shape[:2]
    c = np.array([(w - 1) / 2, (h - 1) / 2])
    K = np.array([[f, 0, c[0]], [0, f, c[1]], [0, 0, 1.0]])
    R = _rotation(*(math.radians(v) for v in (pitch, yaw, roll)))
    # the facade seen straight on by the same camera: photo pixels -> front view pixels
    to_front_cam = K @ R.T @ np.linalg.inv(K)
    # front-view pixels -> image pixels: centre on the image's middle, scale by 1/zoom
    ci = np.array([(W_img - 1) / 2, (H_img - 1) / 2])
    A = np.array([[1 / zoom, 0, ci[0] - c[0] / zoom], [0, 1 / zoom, ci[1] - c[1] / zoom], [0, 0, 1.0]])
    to_front = A @ to_front_cam
    to_front /= to_front[2, 2]
    corners = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
    src = apply_homography(to_front, corners)
    if src.min() < 0 or np.any(src[:, 0] > W_img - 1) or np.any(src[:, 1] > H_img - 1) or not np.all(np.isfinite(src)):
        raise ValueError("the leaning photo would reach outside the flat image: use a larger image or a smaller angle")
    photo = cv2.warpPerspective(image, to_front, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_REPLICATE)
    return Keystoned(photo, to_front, np.linalg.inv(to_front))


def facade(width: int = 1600, height: int = 1200, seed: int = 0) -> np.ndarray:
    """A flat facade (RGB uint8): plaster with grain, a grid of windows, floor bands, a cornice."""
    import cv2

    rng = np.random.default_rng(seed)
    img = np.empty((height, width, 3), np.uint8)
    img[:] = (196, 178, 150)
    grain: np.ndarray = rng.normal(0, 6, (height // 4 + 1, width // 4 + 1))
    grain = cv2.resize(grain, (width, height), interpolation=cv2.INTER_LINEAR)[:height, :width]
    img = np.clip(img.astype(float) + grain[..., None], 0, 255).astype(np.uint8)
    for (x0, y0, x1, y1), col in _facade_rects(width, height):
        cv2.rectangle(img, (x0, y0), (x1, y1), col, thickness=-1, lineType=cv2.LINE_AA)
    return img


def _facade_rects(width: int, height: int):
    rects = []
    floors = 6
    cols = 8
    fh = height / (floors + 1)
    cw = width / cols
    rects.append(((0, int(0.35 * fh)), (width, int(0.5 * fh)), (120, 100, 80)))  # cornice
    for j in range(floors):
        yb = int((j + 1) * fh)
        rects.append(((0, yb - 6), (width, yb + 6), (160, 140, 115)))  # floor band
        for i in range(cols):
            x0 = int(i * cw + 0.28 * cw)
            x1 = int(i * cw + 0.72 * cw)
            y0 = int(yb + 0.22 * fh)
            y1 = int(yb + 0.8 * fh)
            if y1 >= height:
                continue
            rects.append(((x0 - 5, y0 - 5), (x1 + 5, y1 + 5), (235, 232, 225)))  # frame
            rects.append(((x0, y0), (x1, y1), (60, 70, 85)))  # glass
            rects.append((((x0 + x1) // 2 - 2, y0), ((x0 + x1) // 2 + 2, y1), (235, 232, 225)))  # mullion
    return [((a[0], a[1], b[0], b[1]), c) for a, b, c in rects]


def facade_lines(width: int = 1600, height: int = 1200) -> tuple[np.ndarray, np.ndarray]:
    """The facade's vertical and horizontal window-frame edges: two (n, 4) arrays ``x0 y0 x1 y1``."""
    vert, horiz = [], []
    for (x0, y0, x1, y1), col in _facade_rects(width, height):
        if col != (235, 232, 225) or x1 - x0 < 20:
            continue
        vert += [(x0, y0, x0, y1), (x1, y0, x1, y1)]
        horiz += [(x0, y0, x1, y0), (x0, y1, x1, y1)]
    return np.array(vert, float), np.array(horiz, float)
