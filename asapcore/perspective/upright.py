"""The global answer: one homography that straightens the marked segments (a camera rotation).

This is what the perspective tools of darktable (rotate & perspective) and Lightroom (Upright)
do, written from their documented model: the photo was taken by a pinhole camera of focal
length ``f`` around the photo's centre, and the correction is the homography ``K R K^-1`` of a
virtual rotation ``R`` (pitch, yaw, roll) of that camera, chosen by least squares so that the
segments marked vertical / horizontal / at an angle take that direction.  Unlike the grid warp
it bends nothing and is exact for a planar facade, but it cannot follow more than one plane, and
every segment pulls on the same three numbers.

Afterwards a similarity puts the photo's centre back in place and keeps the local scale there,
so that framing works on the same terms for both methods.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

import numpy as np

from ..solve.constraints import DIRECTION_KINDS, LinePair
from ..transforms.transform import HomographyTransform as _Homography

__all__ = ["HomographyTransform", "upright_homography", "apply_homography", "target_direction"]


def apply_homography(H: np.ndarray, points) -> np.ndarray:
    p = np.asarray(points, dtype=float)
    shape = p.shape
    q = p.reshape(-1, 2)
    h = q @ H[:, :2].T + H[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = h[:, :2] / h[:, 2:3]
    return out.reshape(shape)


def target_direction(line: LinePair) -> np.ndarray:
    """Unit direction a direction-kind line must take on screen (y down)."""
    if line.kind == "vertical":
        return np.array([0.0, 1.0])
    if line.kind == "horizontal":
        return np.array([1.0, 0.0])
    if line.angle is None:  # LinePair refuses an angle line without its angle
        raise ValueError(f"line {line.id!r} of kind {line.kind!r} has no angle")
    th = math.radians(line.angle)
    return np.array([math.cos(th), -math.sin(th)])


def _rotation(pitch: float, yaw: float, roll: float) -> np.ndarray:
    cx, sx = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    cz, sz = math.cos(roll), math.sin(roll)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ rx @ ry


def _normalised(H0: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``S H0`` with ``S`` a similarity keeping the centre in place and the local scale 1."""
    c2 = apply_homography(H0, centre[None])[0]
    eps = 1.0
    jx = (apply_homography(H0, (centre + [eps, 0])[None])[0] - c2) / eps
    jy = (apply_homography(H0, (centre + [0, eps])[None])[0] - c2) / eps
    det = abs(jx[0] * jy[1] - jx[1] * jy[0])
    s = 1.0 / math.sqrt(det) if det > 0 else 1.0
    S = np.array([[s, 0, centre[0] - s * c2[0]], [0, s, centre[1] - s * c2[1]], [0, 0, 1.0]])
    H = S @ H0
    return H / H[2, 2]


class HomographyTransform(_Homography):
    """The upright homography: the one homography transform
    (:class:`asapcore.transforms.transform.HomographyTransform`) with the camera it stands for.

    Attributes
    ----------
    matrix : 3 x 3, photo pixels -> corrected pixels (``x' ~ H x``), as solved (``H`` is it
        scaled to unit norm).
    residuals : constraint id -> how far (px) its far end lies off the straight line of the
        wanted direction through its near end.
    angles : (pitch, yaw, roll) in degrees of the virtual camera rotation, and ``focal`` (px).
    """

    def __init__(self, matrix, residuals: Mapping | None = None, angles: tuple = (0.0, 0.0, 0.0),
                 focal: float = float("nan")):
        super().__init__(matrix, method="upright", residuals=residuals)
        H = np.array(matrix, dtype=float)
        H.setflags(write=False)
        self.matrix = H
        self.angles = tuple(angles)
        self.focal = float(focal)

    def as_warp(self, grid):
        """The grid warp through this homography's images of the grid vertices (for rendering)."""
        from ..transforms.grid_warp import Warp

        return Warp.from_vertices(grid, self(grid.vertices), residuals=self.residuals, info={"method": "homography"})


def _direction_residual(p: np.ndarray, q: np.ndarray, target: np.ndarray) -> np.ndarray:
    d = q - p
    n = np.hypot(d[:, 0], d[:, 1])
    n = np.where(n > 0, n, 1.0)
    return (d[:, 0] * target[1] - d[:, 1] * target[0]) / n  # sine of the angle off target


def upright_homography(
    lines: Iterable[LinePair],
    width: int,
    height: int,
    focal: float | None = None,
) -> HomographyTransform:
    """The camera-rotation homography that best turns the direction lines their way.

    Parameters
    ----------
    lines : line constraints; only the enabled ``vertical``, ``horizontal`` and ``angle`` ones
        are used (a homography from segments knows no places, only directions).
    width, height : photo size in pixels.
    focal : focal length in pixels; None takes the photo's long side (a "normal" lens, as
        darktable assumes without EXIF).

    Returns
    -------
    HomographyTransform; the identity when there are no direction lines.

    Notes
    -----
    Each segment's residual is the sine of its angle off target after the map, weighted by the
    square root of its length; a small pull to zero on the three angles decides what the lines
    leave open (yaw, with verticals alone).
    """
    from scipy.optimize import least_squares

    used = [ln for ln in lines if isinstance(ln, LinePair) and ln.enabled and ln.kind in DIRECTION_KINDS]
    centre = np.array([(width - 1) / 2.0, (height - 1) / 2.0])
    f = float(focal) if focal is not None else float(max(width, height))
    K = np.array([[f, 0, centre[0]], [0, f, centre[1]], [0, 0, 1.0]])
    Kinv = np.linalg.inv(K)
    if not used:
        return HomographyTransform(np.eye(3), {}, (0.0, 0.0, 0.0), f)
    a = np.array([ln.moving[0] for ln in used], dtype=float)
    b = np.array([ln.moving[1] for ln in used], dtype=float)
    targets = np.array([target_direction(ln) for ln in used])
    weights = np.sqrt(np.hypot(*(b - a).T) / max(width, height))

    def H_of(params):
        return K @ _rotation(*params) @ Kinv

    def residuals(params):
        H = H_of(params)
        p, q = apply_homography(H, a), apply_homography(H, b)
        d = q - p
        n = np.hypot(d[:, 0], d[:, 1])
        n = np.where(n > 0, n, 1.0)
        r = (d[:, 0] * targets[:, 1] - d[:, 1] * targets[:, 0]) / n
        return np.r_[weights * r, 1e-3 * np.asarray(params)]

    fit = least_squares(residuals, np.zeros(3), method="lm" if len(used) + 3 >= 3 else "trf", xtol=1e-12, ftol=1e-12)
    H = _normalised(H_of(fit.x), centre)
    p, q = apply_homography(H, a), apply_homography(H, b)
    miss = {}
    for k, ln in enumerate(used):
        d = q[k] - p[k]
        t = targets[k]
        miss[ln.id] = float(abs(d[0] * t[1] - d[1] * t[0]))  # perpendicular offset of the far end
    return HomographyTransform(H, miss, tuple(math.degrees(v) for v in fit.x), f)
