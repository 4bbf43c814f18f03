"""One global homography fitted to the constraints: the baseline every user knows.

Each point pair gives a point correspondence; each ``flexible`` or ``linear`` line gives its two
endpoint correspondences and, as a line correspondence, the rows ``l_ref . H p = 0`` asking its
moving endpoints to land on the reference line; direction lines (``vertical``, ``horizontal``,
``angle``) are nonlinear in ``H`` and enter the refinement only.  The normalised DLT (Hartley
and Zisserman, algorithm 4.2) gives the first estimate, a Levenberg-Marquardt refinement of the
distances in px the final one.  With fewer than four correspondences the model drops to an
affine map (three) or a similarity (two), then a translation.
"""
from __future__ import annotations

import math
import time

import numpy as np

from ..errors import ConstraintError
from ..solve.constraints import DIRECTION_KINDS
from .transform import HomographyTransform, apply_homography, constraint_residuals, split_constraints

__all__ = ["fit_homography", "correspondences", "HomographyMethod"]


def correspondences(lines, points):
    """``(src, dst, line_src, line_dst, directions)`` gathered from the constraints.

    ``line_src`` (k, 2) are moving points that must land on the reference lines ``line_dst``
    (k, 3), ``(a, b, c)`` with ``a^2 + b^2 = 1``; ``directions`` lists ``(samples, normal)`` of
    the direction kinds.
    """
    src, dst, lsrc, ldst, dirs = [], [], [], [], []
    for p in points:
        src.append(p.moving)
        dst.append(p.reference)
    for c in lines:
        if c.kind in DIRECTION_KINDS:
            if c.kind == "vertical":
                normal = (1.0, 0.0)
            elif c.kind == "horizontal":
                normal = (0.0, 1.0)
            else:
                th = math.radians(c.angle)
                normal = (math.sin(th), math.cos(th))  # the normal of (cos, -sin) on screen
            dirs.append((np.asarray(c.moving, dtype=float), np.asarray(normal)))
            continue
        (a, b), (ra, rb) = c.moving, c.reference
        src += [a, b]
        dst += [ra, rb]
        d = np.subtract(rb, ra)
        n = np.array([-d[1], d[0]]) / math.hypot(*d)
        line = (n[0], n[1], -float(n @ ra))
        lsrc += [a, b]
        ldst += [line, line]
    as2 = lambda v: np.asarray(v, dtype=float).reshape(-1, 2)  # noqa: E731
    return as2(src), as2(dst), as2(lsrc), np.asarray(ldst, dtype=float).reshape(-1, 3), dirs


def _normaliser(p: np.ndarray) -> np.ndarray:
    """Similarity taking ``p`` to centroid 0 and mean distance sqrt(2) (identity if empty)."""
    if len(p) == 0:
        return np.eye(3)
    c = p.mean(axis=0)
    d = np.linalg.norm(p - c, axis=1).mean()
    s = math.sqrt(2) / d if d > 1e-12 else 1.0
    return np.array([[s, 0, -s * c[0]], [0, s, -s * c[1]], [0, 0, 1.0]])


def _hom(p):
    return np.c_[p, np.ones(len(p))]


def _dlt(src, dst, lsrc, ldst) -> tuple[np.ndarray, int]:
    """Normalised DLT; returns ``H`` and the rank of the system (8 when determined)."""
    Ts = _normaliser(np.concatenate([src, lsrc]))
    Td = _normaliser(dst if len(dst) else lsrc)
    ps, pd = _hom(src) @ Ts.T, _hom(dst) @ Td.T
    rows = []
    z = np.zeros((len(ps), 3))
    x, y = pd[:, 0:1], pd[:, 1:2]
    rows.append(np.hstack([z, -ps, y * ps]))
    rows.append(np.hstack([ps, z, -x * ps]))
    if len(lsrc):
        pl = _hom(lsrc) @ Ts.T
        ll = ldst @ np.linalg.inv(Td)  # lines map by the inverse transpose
        ll /= np.linalg.norm(ll[:, :2], axis=1, keepdims=True)
        rows.append(np.hstack([ll[:, 0:1] * pl, ll[:, 1:2] * pl, ll[:, 2:3] * pl]))
    A = np.vstack(rows)
    if len(A) < 8:
        return np.eye(3), len(A)
    _, sv, vt = np.linalg.svd(A)
    rank = int(np.sum(sv > 1e-10 * sv[0]))
    Hn = vt[-1].reshape(3, 3)
    H = np.linalg.inv(Td) @ Hn @ Ts
    return H / (H[2, 2] if abs(H[2, 2]) > 1e-12 else np.linalg.norm(H)), rank


def _low_order(src, dst) -> np.ndarray:
    """Affine (3+ points), similarity (2) or translation (1) least-squares fit; identity (0)."""
    n = len(src)
    if n >= 3:
        X = _hom(src)
        sol, *_ = np.linalg.lstsq(X, dst, rcond=None)
        if np.linalg.matrix_rank(X) == 3:
            return np.vstack([sol.T, [0, 0, 1]])
    if n >= 2:
        zs = src[:, 0] + 1j * src[:, 1]
        zd = dst[:, 0] + 1j * dst[:, 1]
        ms, md = zs.mean(), zd.mean()
        den = np.sum(np.abs(zs - ms) ** 2)
        if den > 1e-12:
            a = np.sum(np.conj(zs - ms) * (zd - md)) / den
            b = md - a * ms
            return np.array([[a.real, -a.imag, b.real], [a.imag, a.real, b.imag], [0, 0, 1.0]])
    if n >= 1:
        t = (dst - src).mean(axis=0)
        return np.array([[1, 0, t[0]], [0, 1, t[1]], [0, 0, 1.0]])
    return np.eye(3)


def _refine(H, src, dst, lsrc, ldst, dirs):
    """Levenberg-Marquardt on the distances in px (transfer, point-to-line, direction)."""
    from scipy.optimize import least_squares

    scale = H[2, 2]

    def residual(h):
        Hh = np.append(h, scale).reshape(3, 3)
        out = [(apply_homography(Hh, src) - dst).ravel()] if len(src) else []
        if len(lsrc):
            q = apply_homography(Hh, lsrc)
            out.append(np.sum(q * ldst[:, :2], axis=1) + ldst[:, 2])
        for seg, normal in dirs:
            q = apply_homography(Hh, seg)
            out.append(np.atleast_1d((q[1] - q[0]) @ normal))
        r = np.concatenate(out) if out else np.zeros(0)
        return np.nan_to_num(r, nan=1e6, posinf=1e6, neginf=-1e6)

    h0 = H.ravel()[:8]
    if len(residual(h0)) < 8:
        return H
    try:
        sol = least_squares(residual, h0, method="lm", x_scale="jac", max_nfev=200)
    except ValueError:
        return H
    if not np.all(np.isfinite(sol.x)) or sol.cost > 0.5 * float(residual(h0) @ residual(h0)) + 1e-9:
        return H
    return np.append(sol.x, scale).reshape(3, 3)


def fit_homography(lines, points, refine: bool = True) -> tuple[np.ndarray, str]:
    """The homography (moving -> reference) of the constraints and the model used
    (``"homography"``, ``"affine"``, ``"similarity"``, ``"translation"`` or ``"identity"``)."""
    src, dst, lsrc, ldst, dirs = correspondences(lines, points)
    H, rank = _dlt(src, dst, lsrc, ldst) if len(src) >= 4 else (np.eye(3), 0)
    if rank >= 8 and np.all(np.isfinite(H)) and abs(np.linalg.det(H)) > 1e-12:
        model = "homography"
        if refine:
            H = _refine(H, src, dst, lsrc, ldst, dirs)
    else:
        H = _low_order(src, dst)
        model = {0: "identity", 1: "translation", 2: "similarity"}.get(len(src), "affine")
    return H, model


class HomographyMethod:
    """Prepared homography fitter (nothing to prepare but the photo size)."""

    def __init__(self, image_size, refine: bool = True):
        self.image_size = tuple(image_size)
        self.refine = bool(refine)

    def solve(self, pairs, points=()):
        t0 = time.perf_counter()
        lines, pts = split_constraints([*pairs, *points])
        H, model = fit_homography(lines, pts, self.refine)
        if not np.all(np.isfinite(H)) or abs(np.linalg.det(H)) < 1e-14:
            raise ConstraintError("the constraints do not determine a homography (degenerate configuration)")
        out = HomographyTransform(H, method="homography", params={"refine": self.refine}, info={"model": model})
        res = constraint_residuals(out, [*lines, *pts], self.image_size)
        return out._with_report(residuals=res, solve_time_ms=(time.perf_counter() - t0) * 1e3)
