"""Scattered-data warps: a thin-plate spline and as-projective-as-possible moving DLT."""
from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from ..errors import ConstraintError
from ..solve.constraints import DIRECTION_KINDS
from .homography import _hom, _normaliser, correspondences, fit_homography
from .transform import LatticeTransform, Transform, apply_homography, constraint_residuals, split_constraints

__all__ = ["TPSMethod", "APAPMethod", "line_samples"]


def line_samples(lines, spacing: float):
    """Moving and reference points sampled linearly along each line, about ``spacing`` px apart."""
    src, dst = [], []
    for c in lines:
        (a, b), (ra, rb) = np.asarray(c.moving, dtype=float), np.asarray(c.reference, dtype=float)
        k = max(1, math.ceil(np.linalg.norm(b - a) / spacing))
        t = np.linspace(0.0, 1.0, k + 1)[:, None]
        src.append(a * (1 - t) + b * t)
        dst.append(ra * (1 - t) + rb * t)
    z = np.zeros((0, 2))
    return (np.concatenate(src) if src else z), (np.concatenate(dst) if dst else z)


def _merge_duplicates(src, dst, tol=1e-6):
    """One data point per distinct source (snapped shared endpoints), targets averaged."""
    if not len(src):
        return src, dst
    key = np.round(src / tol).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inv = inv.ravel()
    out = np.zeros((len(first), 2))
    np.add.at(out, inv, dst)
    out /= np.bincount(inv, minlength=len(first))[:, None]
    return src[first], out


class TPSMethod:
    """Thin-plate spline through the points and samples of the lines (scipy's RBFInterpolator).

    ``smoothing`` 0 interpolates; larger values trade the data for bending energy.  The affine
    part is exact, so an affine map is reproduced.
    """

    def __init__(self, image_size, smoothing: float = 0.0, spacing: float = 20.0, tolerance: float = 0.25):
        self.image_size = tuple(image_size)
        self.smoothing = float(smoothing)
        self.spacing = float(spacing)
        self.tolerance = float(tolerance)

    def solve(self, pairs, points=()):
        from scipy.interpolate import RBFInterpolator

        t0 = time.perf_counter()
        lines, pts = split_constraints([*pairs, *points])
        used = [c for c in lines if c.kind not in DIRECTION_KINDS]
        ls, ld = line_samples(used, self.spacing)
        src = np.concatenate([np.asarray([p.moving for p in pts], dtype=float).reshape(-1, 2), ls])
        dst = np.concatenate([np.asarray([p.reference for p in pts], dtype=float).reshape(-1, 2), ld])
        src, dst = _merge_duplicates(src, dst)
        if len(src) < 3 or np.linalg.matrix_rank(_hom(src)) < 3:
            raise ConstraintError("a thin-plate spline needs three or more points not on one line")
        rbf = RBFInterpolator(src, dst - src, kernel="thin_plate_spline", smoothing=self.smoothing, degree=1)

        def fn(v):
            v = np.asarray(v, dtype=float).reshape(-1, 2)
            return v + rbf(v)

        out = LatticeTransform(fn, self.image_size, self.tolerance, method="tps",
                               params={"smoothing": self.smoothing, "spacing": self.spacing, "tolerance": self.tolerance},
                               info={"data_points": len(src), "ignored": len(lines) - len(used)})
        res = constraint_residuals(out, [*used, *pts], self.image_size)
        return out._with_report(residuals=res, solve_time_ms=(time.perf_counter() - t0) * 1e3)


class APAPMethod:
    """As-projective-as-possible warping by moving DLT (Zaragoza et al. 2013).

    At each point ``v`` a homography is fitted by DLT with every row weighted by
    ``max(exp(-|v - x_i|^2 / sigma^2), gamma)``, ``x_i`` the moving point the row belongs to:
    the point pairs, the lines' endpoints, and line-correspondence rows (moving samples on the
    reference line) every ``spacing`` px along each line.  ``gamma`` -> 1 gives the global
    homography.  The map is evaluated exactly by ``__call__`` and rendered from a lattice.
    """

    def __init__(self, image_size, sigma: float = 0.0, gamma: float = 0.01, spacing: float = 40.0,
                 tolerance: float = 0.25):
        self.image_size = tuple(image_size)
        w, h = self.image_size
        self.sigma = float(sigma) if sigma else 0.1 * math.hypot(w, h)  # default: a tenth of the diagonal
        self.gamma = float(gamma)
        self.spacing = float(spacing)
        self.tolerance = float(tolerance)

    def _rows(self, lines, pts):
        src, dst, _, _, _ = correspondences(lines, pts)
        line_src: list[np.ndarray] = []
        line_dst: list[np.ndarray] = []
        for c in lines:
            if c.kind in DIRECTION_KINDS:
                continue
            (a, b), (ra, rb) = np.asarray(c.moving, dtype=float), np.asarray(c.reference, dtype=float)
            k = max(1, math.ceil(np.linalg.norm(b - a) / self.spacing))
            t = np.linspace(0.0, 1.0, k + 1)[1:-1, None]
            if not len(t):
                continue
            d = rb - ra
            n = np.array([-d[1], d[0]]) / math.hypot(*d)
            line_src.append(a * (1 - t) + b * t)
            line_dst.append(np.tile([n[0], n[1], -float(n @ ra)], (len(t), 1)))
        lsrc = np.concatenate(line_src) if line_src else np.zeros((0, 2))
        ldst = np.concatenate(line_dst) if line_dst else np.zeros((0, 3))
        Ts = _normaliser(np.concatenate([src, lsrc]))
        Td = _normaliser(dst)
        ps, pd = _hom(src) @ Ts.T, _hom(dst) @ Td.T
        z = np.zeros((len(ps), 3))
        x, y = pd[:, 0:1], pd[:, 1:2]
        rows = [np.hstack([z, -ps, y * ps]), np.hstack([ps, z, -x * ps])]
        where = [src, src]
        if len(lsrc):
            pl = _hom(lsrc) @ Ts.T
            ll = ldst @ np.linalg.inv(Td)
            ll /= np.linalg.norm(ll[:, :2], axis=1, keepdims=True)
            rows.append(np.hstack([ll[:, 0:1] * pl, ll[:, 1:2] * pl, ll[:, 2:3] * pl]))
            where.append(lsrc)
        A = np.vstack(rows)
        A /= np.maximum(np.linalg.norm(A, axis=1, keepdims=True), 1e-300)
        return A, np.concatenate(where), Ts, Td

    def solve(self, pairs, points=()) -> Transform:
        t0 = time.perf_counter()
        lines, pts = split_constraints([*pairs, *points])
        used = [c for c in lines if c.kind not in DIRECTION_KINDS]
        A, where, Ts, Td = self._rows(used, pts)
        H_global, model = fit_homography(used, pts, refine=False)
        params = {"sigma": self.sigma, "gamma": self.gamma, "spacing": self.spacing, "tolerance": self.tolerance}
        fn: Callable[[np.ndarray], np.ndarray]
        if model != "homography":  # too few correspondences for local homographies
            def global_map(v: np.ndarray) -> np.ndarray:
                return apply_homography(H_global, np.asarray(v, dtype=float).reshape(-1, 2))

            fn = global_map
        else:
            outer = (A[:, :, None] * A[:, None, :]).reshape(len(A), 81)  # (rows, 9 x 9)
            back = np.linalg.inv(Td)
            sig2 = self.sigma**2

            def local_maps(v: np.ndarray, chunk: int = 4096) -> np.ndarray:
                v = np.asarray(v, dtype=float).reshape(-1, 2)
                out = np.empty_like(v)
                for lo in range(0, len(v), chunk):
                    vv = v[lo : lo + chunk]
                    d2 = np.sum((vv[:, None, :] - where[None]) ** 2, axis=2)
                    w = np.maximum(np.exp(-d2 / sig2), self.gamma)
                    M = ((w * w) @ outer).reshape(-1, 9, 9)  # one matrix product (BLAS), not einsum
                    _, vecs = np.linalg.eigh(M)
                    Hn = vecs[:, :, 0].reshape(-1, 3, 3)
                    H = back @ Hn @ Ts
                    q = np.einsum("nij,nj->ni", H, np.c_[vv, np.ones(len(vv))])
                    out[lo : lo + chunk] = q[:, :2] / q[:, 2:3]
                return out

            fn = local_maps


        # Zaragoza et al. fit one homography per cell of a 100 x 100 grid; a lattice of at most
        # 128 cells along the long side, without local refinement, is that resolution (each fit
        # is a 9 x 9 eigenproblem, the cost of the method)
        out = LatticeTransform(fn, self.image_size, self.tolerance, start_cells=64, max_cells=128, refine=1,
                               method="apap", params=params,
                               info={"rows": len(A), "ignored": len(lines) - len(used), "model": model})
        res = constraint_residuals(out, [*used, *pts], self.image_size)
        return out._with_report(residuals=res, solve_time_ms=(time.perf_counter() - t0) * 1e3)
