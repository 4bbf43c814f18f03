"""Triangle meshes as transforms: a piecewise affine map, and the point locator behind it."""
from __future__ import annotations

from functools import cached_property

import numpy as np

from .transform import Transform

__all__ = ["TriangleLocator", "MeshTransform"]


class TriangleLocator:
    """Which triangle of a mesh holds each point, by a uniform bucket grid over their boxes."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray):
        self.vertices = np.asarray(vertices, dtype=float)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        tri = self.vertices[self.triangles]  # (t, 3, 2)
        self._tri = tri
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        self._lo = lo.min(axis=0)
        span = np.maximum(hi.max(axis=0) - self._lo, 1e-9)
        size = max(float(np.median((hi - lo).max(axis=1))), 1e-9)
        self._nb = np.minimum(np.maximum(1, np.ceil(span / size)).astype(np.int64), 2048)
        self._size = span / self._nb
        b0 = np.clip(((lo - self._lo) / self._size).astype(np.int64), 0, self._nb - 1)
        b1 = np.clip(((hi - self._lo) / self._size).astype(np.int64), 0, self._nb - 1)
        wx, wy = b1[:, 0] - b0[:, 0] + 1, b1[:, 1] - b0[:, 1] + 1
        counts = wx * wy
        owner = np.repeat(np.arange(len(tri)), counts)
        k = np.arange(len(owner)) - np.repeat(np.cumsum(counts) - counts, counts)
        bx = b0[owner, 0] + k % wx[owner]
        by = b0[owner, 1] + k // wx[owner]
        bucket = by * self._nb[0] + bx
        order = np.lexsort((owner, bucket))
        self._owner = owner[order]
        self._indptr = np.searchsorted(bucket[order], np.arange(self._nb[0] * self._nb[1] + 1))
        # barycentric frames: lambda_{1,2} = Minv (p - v0)
        e1 = tri[:, 1] - tri[:, 0]
        e2 = tri[:, 2] - tri[:, 0]
        det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            self._minv = np.stack([np.stack([e2[:, 1], -e2[:, 0]], 1), np.stack([-e1[:, 1], e1[:, 0]], 1)], 1) / det[:, None, None]

    def locate(self, p: np.ndarray, tol: float = 1e-9):
        """Triangle index (-1 where none) and barycentric coordinates (n, 3) of points (n, 2).

        Points on a shared edge go to the lowest-index triangle holding them.
        """
        n = len(p)
        tri_of = np.full(n, -1, dtype=np.int64)
        bary = np.full((n, 3), np.nan)
        b = np.floor((p - self._lo) / self._size)
        inside = np.all(np.isfinite(b), axis=1) & np.all((b >= -1) & (b <= self._nb), axis=1)
        b = np.clip(np.nan_to_num(b), 0, self._nb - 1).astype(np.int64)
        idx = np.flatnonzero(inside)
        if not len(idx):
            return tri_of, bary
        bucket = b[idx, 1] * self._nb[0] + b[idx, 0]
        start = self._indptr[bucket]
        count = self._indptr[bucket + 1] - start
        pt = np.repeat(idx, count)
        cand = self._owner[np.repeat(start, count) + np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)]
        lam = np.einsum("nij,nj->ni", self._minv[cand], p[pt] - self._tri[cand, 0])
        l0 = 1 - lam[:, 0] - lam[:, 1]
        hit = (lam[:, 0] >= -tol) & (lam[:, 1] >= -tol) & (l0 >= -tol)
        pt, cand, lam, l0 = pt[hit], cand[hit], lam[hit], l0[hit]
        order = np.lexsort((cand, pt))
        pt, cand, lam, l0 = pt[order], cand[order], lam[order], l0[order]
        first = np.ones(len(pt), dtype=bool)
        first[1:] = pt[1:] != pt[:-1]
        pt, cand = pt[first], cand[first]
        tri_of[pt] = cand
        bary[pt] = np.stack([l0[first], lam[first, 0], lam[first, 1]], 1)
        return tri_of, bary


class MeshTransform(Transform):
    """A piecewise affine map of a triangle mesh: ``rest`` vertices go to ``vertices``.

    Points outside the rest mesh (forward) or the deformed mesh (inverse) get NaN.
    """

    def __init__(self, rest: np.ndarray, triangles: np.ndarray, vertices: np.ndarray, **kwargs):
        super().__init__(**kwargs)
        self.rest = np.array(rest, dtype=float)
        self.triangles = np.array(triangles, dtype=np.int64)
        self.vertices = np.array(vertices, dtype=float)
        for a in (self.rest, self.triangles, self.vertices):
            a.setflags(write=False)

    @cached_property
    def _rest_locator(self):
        return TriangleLocator(self.rest, self.triangles)

    @cached_property
    def _deformed_locator(self):
        return TriangleLocator(self.vertices, self.triangles)

    def _forward(self, p):
        return self._carry(self._rest_locator, p, self.vertices)

    def _inverse(self, q):
        return self._carry(self._deformed_locator, q, self.rest)

    def _carry(self, locator: TriangleLocator, p: np.ndarray, to: np.ndarray) -> np.ndarray:
        """Points ``p`` located in ``locator``'s mesh, placed at the same barycentric coordinates
        of the triangles on the vertices ``to``; NaN where no triangle holds them."""
        tri, bary = locator.locate(p)
        out = np.full_like(p, np.nan)
        ok = tri >= 0
        out[ok] = np.einsum("nk,nkd->nd", bary[ok], to[self.triangles[tri[ok]]])
        return out

    @cached_property
    def folded_triangles(self) -> np.ndarray:
        t = self.vertices[self.triangles]
        e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
        r = self.rest[self.triangles]
        f1, f2 = r[:, 1] - r[:, 0], r[:, 2] - r[:, 0]
        sign = np.sign(f1[:, 0] * f2[:, 1] - f1[:, 1] * f2[:, 0])
        return np.flatnonzero(sign * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]) <= 0)

    @property
    def folded_cells(self) -> np.ndarray:
        return self.folded_triangles

