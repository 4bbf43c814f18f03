"""Moving Least Squares deformations (Schaefer, McPhail and Warren 2006).

At each point ``v`` the best affine, similarity or rigid map of the constraints, weighted by
``1/d^2`` (the paper's ``alpha = 1``), is applied to ``v``.  Point pairs enter as points; line
pairs (``flexible`` and ``linear`` alike: MLS maps the moving segment linearly onto the
reference one) as the segments of the MLS paper's appendix, whose weighted sums become integrals
along the segments.  With ``p(t) = (1 - t) a + t b`` and ``w(t) = 1/|p(t) - v|^2`` every sum is
a quadratic form in the endpoints with the 2 x 2 moment matrix

    W = [[int w (1-t)^2, int w (1-t) t], [int w (1-t) t, int w t^2]],

(times the segment's length: the integrals are in arc length), and the three integrals ``I_k = int_0^1 t^k / (A t^2 + B t + C) dt`` have closed forms
(:func:`segment_moments`).  Direction lines (vertical, horizontal, angle) are not MLS
constraints and are left out (``info["ignored"]`` counts them).
"""
from __future__ import annotations

import time

import numpy as np

from ..errors import ConstraintError
from ..solve.constraints import DIRECTION_KINDS
from .transform import LatticeTransform, constraint_residuals, split_constraints

__all__ = ["segment_moments", "mls_map", "MLSMethod", "MLS_KINDS"]

MLS_KINDS = ("affine", "similarity", "rigid")
_EPS = 1e-12


def segment_moments(v: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The moment matrices ``W`` of segments ``a -> b`` seen from points ``v``.

    Parameters
    ----------
    v : (N, 2) evaluation points; a, b : (K, 2) segment endpoints.

    Returns
    -------
    (N, K, 2, 2) array.  A point on a segment gets huge weights (the map interpolates there).
    """
    e = (b - a)[None, :, :]
    u = a[None, :, :] - v[:, None, :]
    A = np.sum(e * e, axis=2)
    B = 2 * np.sum(u * e, axis=2)
    C = np.maximum(np.sum(u * u, axis=2), _EPS)
    cross = e[..., 0] * u[..., 1] - e[..., 1] * u[..., 0]
    s = np.maximum(2 * np.abs(cross), 1e-9 * A)  # sqrt of the discriminant 4AC - B^2
    # atan((2A+B)/s) - atan(B/s) written as one atan2, free of cancellation when s is small
    I0 = 2.0 / s * np.arctan2(2 * A * s, s * s + B * (2 * A + B))
    vb = b[None, :, :] - v[:, None, :]
    log_ratio = np.log(np.maximum(np.sum(vb * vb, axis=2), _EPS)) - np.log(C)  # ln((A+B+C)/C)
    I1 = (log_ratio - B * I0) / (2 * A)
    I2 = (1.0 - B * I1 - C * I0) / A
    W = np.empty(I0.shape + (2, 2))
    W[..., 0, 0] = I0 - 2 * I1 + I2
    W[..., 0, 1] = W[..., 1, 0] = I1 - I2
    W[..., 1, 1] = I2
    return W


def mls_map(v, kind, p=None, q=None, a=None, b=None, c=None, d=None, chunk: int = 8192) -> np.ndarray:
    """MLS deformation of points ``v`` (N, 2).

    ``p -> q`` point pairs (Kp, 2); segment pairs ``a b -> c d`` (Kl, 2 each).
    """
    if kind not in MLS_KINDS:
        raise ValueError(f"MLS kind must be one of {MLS_KINDS}, got {kind!r}")
    v = np.asarray(v, dtype=float).reshape(-1, 2)
    z2 = np.zeros((0, 2))
    p, q, a, b, c, d = (z2 if x is None else np.asarray(x, dtype=float).reshape(-1, 2) for x in (p, q, a, b, c, d))
    out = np.empty_like(v)
    for lo in range(0, len(v), chunk):
        out[lo : lo + chunk] = _mls_chunk(v[lo : lo + chunk], kind, p, q, a, b, c, d)
    return out


def _mls_chunk(v, kind, p, q, a, b, c, d):
    wp = 1.0 / np.maximum(np.sum((p[None] - v[:, None]) ** 2, axis=2), _EPS)  # (N, Kp)
    # the integrals are along the segments in arc length, ds = |b - a| dt, so that a segment
    # weighs as a dense row of point pairs on it, per unit length
    length = np.linalg.norm(b - a, axis=1)
    if len(a):
        W = segment_moments(v, a, b) * length[None, :, None, None]
        w00, w01, w11 = W[..., 0, 0], W[..., 0, 1], W[..., 1, 1]
    else:
        w00 = w01 = w11 = np.zeros((len(v), 0))
    w_start, w_end = w00 + w01, w01 + w11  # int w (1 - t) ds, int w t ds
    total = wp.sum(1) + w_start.sum(1) + w_end.sum(1)
    if not np.all(total > 0):
        raise ConstraintError("MLS needs at least one point or line pair")
    p_star = (wp @ p + w_start @ a + w_end @ b) / total[:, None]
    q_star = (wp @ q + w_start @ c + w_end @ d) / total[:, None]
    # everything relative to the centroids, as complex numbers (N, K)
    cx = lambda pts, star: (pts[None, :, 0] - star[:, None, 0]) + 1j * (pts[None, :, 1] - star[:, None, 1])  # noqa: E731
    zp, zq = cx(p, p_star), cx(q, q_star)
    za, zb, zc, zd = cx(a, p_star), cx(b, p_star), cx(c, q_star), cx(d, q_star)
    vh = v - p_star
    if kind == "affine":
        def form(x1, y1, x2, y2):
            """sum_k of the weighted products of coordinate x1 (with points) by x2 (their targets)."""
            return ((wp * x1[0] * y1[0]).sum(1)
                    + (w00 * x2[0] * y2[0] + w01 * (x2[0] * y2[1] + x2[1] * y2[0]) + w11 * x2[1] * y2[1]).sum(1))

        P = {0: (zp.real, (za.real, zb.real)), 1: (zp.imag, (za.imag, zb.imag))}
        Q = {0: (zq.real, (zc.real, zd.real)), 1: (zq.imag, (zc.imag, zd.imag))}
        mu = np.empty((len(v), 2, 2))
        nu = np.empty((len(v), 2, 2))
        for i in range(2):
            for j in range(2):
                mu[:, i, j] = form((P[i][0],), (P[j][0],), P[i][1], P[j][1])
                nu[:, i, j] = form((P[i][0],), (Q[j][0],), P[i][1], Q[j][1])
        det = mu[:, 0, 0] * mu[:, 1, 1] - mu[:, 0, 1] * mu[:, 1, 0]
        scale = np.maximum(np.abs(mu).max(axis=(1, 2)), 1e-300)
        singular = np.abs(det) <= 1e-12 * scale * scale
        M = np.empty_like(mu)
        if np.any(~singular):
            M[~singular] = np.linalg.solve(mu[~singular], nu[~singular])
        if np.any(singular):  # one segment through v, or collinear points: least-norm fit
            M[singular] = np.linalg.pinv(mu[singular]) @ nu[singular]
        return np.einsum("ni,nij->nj", vh, M) + q_star
    mu_s = (np.sum(wp * np.abs(zp) ** 2, axis=1)
            + np.sum(w00 * np.abs(za) ** 2 + 2 * w01 * (za.conj() * zb).real + w11 * np.abs(zb) ** 2, axis=1))
    num = (np.sum(wp * zp.conj() * zq, axis=1)
           + np.sum(w00 * za.conj() * zc + w01 * (za.conj() * zd + zb.conj() * zc) + w11 * zb.conj() * zd, axis=1))
    if kind == "similarity":
        z = num / np.maximum(mu_s, 1e-300)
    else:
        z = num / np.maximum(np.abs(num), 1e-300)
    out = z * (vh[:, 0] + 1j * vh[:, 1])
    return np.stack([out.real, out.imag], axis=1) + q_star


def _crossings(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Points where two moving segments cross: there the two segments' linear maps generally
    disagree and the MLS map jumps (it interpolates both)."""
    out = []
    for i in range(len(a)):
        for j in range(i + 1, len(a)):
            e, f, g = b[i] - a[i], b[j] - a[j], a[j] - a[i]
            den = e[0] * f[1] - e[1] * f[0]
            if abs(den) < 1e-12:
                continue
            t = (g[0] * f[1] - g[1] * f[0]) / den
            u = (g[0] * e[1] - g[1] * e[0]) / den
            if 0 <= t <= 1 and 0 <= u <= 1:
                out.append(a[i] + t * e)
    return np.asarray(out, dtype=float).reshape(-1, 2)


class MLSMethod:
    """MLS of one kind for a photo size, rendered from a lattice with a bounded error."""

    def __init__(self, image_size, kind: str = "rigid", tolerance: float = 0.25):
        if kind not in MLS_KINDS:
            raise ValueError(f"MLS kind must be one of {MLS_KINDS}, got {kind!r}")
        self.image_size = tuple(image_size)
        self.kind = kind
        self.tolerance = float(tolerance)

    def solve(self, pairs, points=()):
        t0 = time.perf_counter()
        lines, pts = split_constraints([*pairs, *points])
        used = [c for c in lines if c.kind not in DIRECTION_KINDS]
        # (LinePair gives every line outside the direction kinds a reference segment)
        segments = [(c.moving, c.reference) for c in used if c.reference is not None]
        given = {
            "p": [c.moving for c in pts], "q": [c.reference for c in pts],
            "a": [m[0] for m, _ in segments], "b": [m[1] for m, _ in segments],
            "c": [r[0] for _, r in segments], "d": [r[1] for _, r in segments],
        }
        for c in used:
            if np.hypot(*np.subtract(c.moving[1], c.moving[0])) < 1e-6:
                raise ConstraintError(f"constraint {c.id}: the moving segment has zero length", (c.id,))
        if not pts and not used:
            raise ConstraintError("MLS needs at least one point or line pair")
        args = {k: np.asarray(v, dtype=float).reshape(-1, 2) for k, v in given.items()}

        def fn(v):
            return mls_map(v, self.kind, p=args["p"], q=args["q"], a=args["a"], b=args["b"], c=args["c"], d=args["d"])

        name = f"mls-{self.kind}"
        ends = np.concatenate([args["a"], args["b"], _crossings(args["a"], args["b"])])
        creases = np.concatenate([args["a"], args["b"]], axis=1)  # the map has a kink along each segment
        out = LatticeTransform(fn, self.image_size, self.tolerance, start_cells=64, singular_points=ends,
                               creases=creases, method=name,
                               params={"tolerance": self.tolerance},
                               info={"ignored": len(lines) - len(used)})
        res = constraint_residuals(out, [*used, *pts], self.image_size)
        return out._with_report(residuals=res, solve_time_ms=(time.perf_counter() - t0) * 1e3)
