"""The transform interface every method returns, and its common implementations.

A transform maps moving-photo points to the reference frame (``__call__``) and back
(``inverse``), in scikit-image's spirit.  It also carries what a solve reports: ``residuals``
(constraint id -> largest miss in px), ``conflicts`` (constraint id -> miss in px of the hard
constraints that could not all hold; empty when consistent), ``solve_time_ms`` and ``info``.

Rendering needs a sampling map for a pixel grid: :meth:`Transform.sample_map` gives one from
``inverse`` for any transform; a transform backed by a quad grid exposes it as ``grid_warp``,
and :mod:`asapcore.rendering.render` then takes its exact, banded grid path.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from functools import cached_property
from types import MappingProxyType

import numpy as np

from ..errors import ConstraintError
from ..mesh.grid import Grid
from ..solve.constraints import LinePair, PointPair, check_ids, compile_constraint
from ..transforms.grid_warp import Warp

__all__ = [
    "EXPORT_BOUND_PX",
    "Transform",
    "ScaledTransform",
    "GridTransform",
    "HomographyTransform",
    "LatticeTransform",
    "MeshTransform",
    "constraint_residuals",
    "pixel_centres",
]


def pixel_centres(r0: int, r1: int, width: int, scale: float = 1.0) -> np.ndarray:
    """Reference-frame points shown by output rows ``r0:r1`` (shape (r1 - r0, width, 2)).

    Output pixel ``(x_o, y_o)`` shows ``((x_o + 0.5) / scale - 0.5, (y_o + 0.5) / scale - 0.5)``,
    as in :mod:`asapcore.rendering.render`.
    """
    xs = (np.arange(width) + 0.5) / scale - 0.5
    ys = (np.arange(r0, r1) + 0.5) / scale - 0.5
    out = np.empty((r1 - r0, width, 2))
    out[..., 0] = xs[None, :]
    out[..., 1] = ys[:, None]
    return out


class Transform:
    """Base class: a map from the moving photo to the reference frame.

    Subclasses implement :meth:`_forward` and :meth:`_inverse` on (n, 2) arrays.

    Attributes
    ----------
    method : registry name of the method that made it.
    params : the method's parameters (a read-only mapping).
    residuals : constraint id -> largest distance (px) between where the constraint wants its
        samples and where the transform puts them.
    conflicts : constraint id -> miss (px) of exact constraints that could not all hold.
    solve_time_ms : wall time of the solve.
    info : anything else the method reports (e.g. ``interpolation_error_px``).
    """

    #: the quad-grid warp behind this transform, when there is one (the render's fast path)
    grid_warp: Warp | None = None

    def __init__(self, method: str = "", params: Mapping | None = None, residuals: Mapping | None = None,
                 conflicts: Mapping | None = None, solve_time_ms: float = math.nan, info: Mapping | None = None):
        self.method = method
        self.params = MappingProxyType(dict(params or {}))
        self.residuals = MappingProxyType(dict(residuals or {}))
        self.conflicts = MappingProxyType(dict(conflicts or {}))
        self.solve_time_ms = float(solve_time_ms)
        self.info = MappingProxyType(dict(info or {}))

    def _with_report(self, **changes) -> Transform:
        for key, value in changes.items():
            if key in ("params", "residuals", "conflicts", "info"):
                value = MappingProxyType(dict(value))
            setattr(self, key, value)
        return self

    # --- mapping ---------------------------------------------------------------------------
    def __call__(self, points) -> np.ndarray:
        """Map moving-photo points (..., 2) into the reference frame."""
        p = np.asarray(points, dtype=float)
        return self._forward(p.reshape(-1, 2)).reshape(p.shape)

    def inverse(self, points) -> np.ndarray:
        """Map reference-frame points (..., 2) back into the moving photo; NaN where none."""
        p = np.asarray(points, dtype=float)
        return self._inverse(p.reshape(-1, 2)).reshape(p.shape)

    def _forward(self, p: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _inverse(self, p: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def max_residual(self) -> float:
        return max(self.residuals.values(), default=0.0)

    @property
    def folded_cells(self) -> np.ndarray:
        return self.grid_warp.folded_cells if self.grid_warp is not None else np.zeros(0, dtype=np.int64)

    # --- rendering -------------------------------------------------------------------------
    def sample_map(self, r0: int, r1: int, width: int, scale: float = 1.0) -> np.ndarray:
        """Moving-photo positions sampled by output rows ``r0:r1``: float32 (rows, width, 2).

        NaN where no moving point maps there.  The default inverts every pixel centre.
        """
        q = pixel_centres(r0, r1, width, scale)
        return self.inverse(q).astype(np.float32)

    #: (width, height) of the moving photo the transform was solved for (set by the registry)
    image_size: tuple | None = None

    @property
    def energy(self) -> float:
        if self.grid_warp is not None and "energy" not in self.info:
            return float(self.grid_warp.energy)
        return float(self.info.get("energy", math.nan))

    def bounds(self, image_size=None) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the image of the moving photo's area."""
        image_size = image_size or self.image_size
        if image_size is None:
            if self.grid_warp is None:
                raise ValueError("bounds() needs the image size")
            return self.grid_warp.bounds()
        w, h = image_size
        t = np.linspace(0.0, 1.0, 33)
        x0, y0, x1, y1 = -0.5, -0.5, w - 0.5, h - 0.5
        edge = np.concatenate([
            np.stack([x0 + (x1 - x0) * t, np.full_like(t, y0)], 1),
            np.stack([x0 + (x1 - x0) * t, np.full_like(t, y1)], 1),
            np.stack([np.full_like(t, x0), y0 + (y1 - y0) * t], 1),
            np.stack([np.full_like(t, x1), y0 + (y1 - y0) * t], 1),
        ])
        q = self(edge)
        q = q[np.all(np.isfinite(q), axis=1)]
        lo, hi = q.min(axis=0), q.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


class GridTransform(Transform):
    """A quad-grid :class:`~asapcore.transforms.grid_warp.Warp` (the engine's presets, AAAP-h's deviation)."""

    def __init__(self, warp: Warp, **kwargs):
        kwargs.setdefault("residuals", warp.residuals)
        kwargs.setdefault("solve_time_ms", warp.solve_time_ms)
        kwargs.setdefault("conflicts", getattr(warp, "conflicts", {}))
        super().__init__(**kwargs)
        self.grid_warp = warp

    @property
    def vertices(self) -> np.ndarray:
        return self.grid_warp.vertices

    def _forward(self, p):
        return self.grid_warp(p)

    def _inverse(self, p):
        return self.grid_warp.inverse(p)


# --- homographies ---------------------------------------------------------------------------
def apply_homography(H: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``H`` (3 x 3) applied to points (n, 2); NaN where a point maps to infinity."""
    q = p @ H[:, :2].T + H[:, 2]
    w = q[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = q[:, :2] / w
    out[np.abs(w[:, 0]) < 1e-14] = np.nan
    return out


class HomographyTransform(Transform):
    """One global homography ``H`` (moving -> reference, acting on ``(x, y, 1)``)."""

    def __init__(self, H, **kwargs):
        super().__init__(**kwargs)
        H = np.array(H, dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)):
            raise ValueError("a homography is a finite 3 x 3 matrix")
        self.H = H / (np.linalg.norm(H) or 1.0)
        self.H.setflags(write=False)
        self.H_inv = np.linalg.inv(self.H)

    def _forward(self, p):
        return apply_homography(self.H, p)

    def _inverse(self, p):
        return apply_homography(self.H_inv, p)


# --- maps evaluated on a lattice ------------------------------------------------------------
class LatticeTransform(Transform):
    """A smooth map ``fn`` (MLS, TPS, moving DLT), exact at any point, rendered from a lattice.

    ``fn`` is evaluated at the vertices of a square lattice over the moving photo and
    interpolated bilinearly in between; the lattice is halved until the interpolation error,
    measured against ``fn`` at every cell centre and edge midpoint, is below ``tolerance`` px
    (or the lattice reaches ``max_cells`` along the long side, or halving stops reducing the
    error; ``info["within_tolerance"]`` says whether the bound holds).
    ``__call__`` evaluates ``fn`` itself; ``inverse`` starts from the lattice's inverse and
    corrects it with ``fn`` (a fixed-point step per iteration), so it agrees with ``__call__``.
    """

    def __init__(self, fn: Callable[[np.ndarray], np.ndarray], image_size, tolerance: float = 0.1,
                 start_cells: int = 32, max_cells: int = 256, singular_points=None, refine: int = 4,
                 creases=None, **kwargs):
        super().__init__(**kwargs)
        self._fn = fn
        w, h = image_size
        cells = max(2, int(start_cells))
        previous = math.inf
        sing = np.zeros((0, 2)) if singular_points is None else np.asarray(singular_points, dtype=float).reshape(-1, 2)
        while True:
            grid = Grid.for_image(w, h, cells=cells)
            vertices = fn(grid.vertices)
            bad = ~np.all(np.isfinite(vertices), axis=1)
            if bad.any():
                raise ConstraintError(f"the map is undefined at {int(bad.sum())} lattice points "
                                      "(too few or degenerate constraints)")
            warp = Warp(grid, vertices)
            error, error_all, cell_error = _lattice_error(fn, warp, sing, 2 * grid.cell_size)
            # stop when within tolerance, at the cap, or when halving no longer helps (a kink of
            # the map itself, e.g. MLS across a constraint segment: reported, not hidden)
            if error <= tolerance or cells * 2 > max_cells or error > 0.8 * previous:
                break
            previous = error
            cells *= 2
        # where the lattice misses fn by more than the tolerance (kinks of the map: MLS across its
        # segments), the cells and their neighbours get a finer lattice, 4x denser, of fn's
        # exact values; elsewhere the finer lattice just repeats the coarse one
        rough = (cell_error > tolerance).reshape(grid.ny, grid.nx)
        grown = rough.copy()
        grown[1:] |= rough[:-1]
        grown[:-1] |= rough[1:]
        grown[:, 1:] |= grown[:, :-1].copy()
        grown[:, :-1] |= grown[:, 1:].copy()
        fine_error = 0.0
        if grown.any() and refine > 1:
            factor = max(2, min(int(refine), 1024 // cells))
            fine = Grid.for_image(w, h, cells=cells * factor)
            fv = fine.vertices
            cell, _, _ = grid.locate(fv)
            exact = grown.ravel()[cell]
            vertices = warp(fv)
            vertices[exact] = fn(fv[exact])
            fine_warp = Warp(fine, vertices)
            centres = fv.reshape(fine.ny + 1, fine.nx + 1, 2)[:-1, :-1].reshape(-1, 2) + fine.cell_size / 2
            inside = grown.ravel()[grid.locate(centres)[0]]
            if inside.any():
                err = np.linalg.norm(fn(centres[inside]) - fine_warp(centres[inside]), axis=1)
                far = np.ones(len(err), dtype=bool)
                for sp in sing:
                    far &= np.sum((centres[inside] - sp) ** 2, axis=1) > (2 * grid.cell_size) ** 2
                fine_error = float(err[far].max()) if far.any() else 0.0
                # the fine cells an exact render re-solves: those the lattice misses by more than
                # a quarter of the tolerance, their neighbours, and every fine cell near a kink
                rough_fine = np.zeros(fine.n_cells, dtype=bool)
                rough_fine[np.flatnonzero(inside)[err > tolerance / 4]] = True
                rough_fine[np.flatnonzero(inside)[~far]] = True
                rough_fine = _grow(rough_fine.reshape(fine.ny, fine.nx)).ravel()
            else:
                rough_fine = np.zeros(fine.n_cells, dtype=bool)
            coarse_ok = cell_error[~grown.ravel()]
            error = max(float(coarse_ok.max()) if len(coarse_ok) else 0.0, fine_error)
            # coarse cells left as they were whose centre is near the tolerance: their fine cells too
            near = (cell_error > tolerance / 2) & ~grown.ravel()
            rough_fine |= near[grid.locate(fine.vertices.reshape(fine.ny + 1, fine.nx + 1, 2)[:-1, :-1]
                                           .reshape(-1, 2) + fine.cell_size / 2)[0]]
            warp = fine_warp
        else:
            rough_fine = _grow((cell_error > tolerance / 2).reshape(grid.ny, grid.nx)).ravel()
        # the map's creases (MLS along its segments: bilinear cells cannot follow a kink) and a
        # radius around its singular points are always solved exactly by an exact render
        g = warp.grid
        marks = np.zeros(g.n_cells, dtype=bool)
        for a, b in ([] if creases is None else np.asarray(creases, dtype=float).reshape(-1, 4).reshape(-1, 2, 2)):
            n = max(2, int(math.ceil(4 * np.linalg.norm(b - a) / g.cell_size)) + 1)
            t = np.linspace(0.0, 1.0, n)[:, None]
            marks[g.locate(a * (1 - t) + b * t)[0]] = True
        if len(sing):
            cc = g.vertices.reshape(g.ny + 1, g.nx + 1, 2)[:-1, :-1].reshape(-1, 2) + g.cell_size / 2
            for sp in sing:
                marks |= np.sum((cc - sp) ** 2, axis=1) <= (NEAR_END_SPACINGS * grid.cell_size) ** 2
        self._exact_cells = rough_fine | _grow(_grow(marks.reshape(g.ny, g.nx))).ravel()
        self.grid_warp = warp
        self.info = MappingProxyType({**self.info, "lattice_cells": cells, "lattice_spacing_px": grid.cell_size,
                                      "refined_cells": int(grown.sum()),
                                      "interpolation_error_px": error, "interpolation_error_max_px": error_all,
                                      "interpolation_tolerance_px": tolerance,
                                      "exact_render_cells": int(self._exact_cells.sum()),
                                      "within_tolerance": bool(error <= tolerance)})

    def _forward(self, p):
        return self._fn(p)

    def _inverse(self, q, iterations: int = 8, tol: float = 1e-9):
        # start from the lattice's inverse, then damped Newton on fn(p) = q with a
        # finite-difference Jacobian (each step is kept only if it brings fn(p) nearer q)
        return self._newton(self.grid_warp.inverse(q), q, iterations, tol)

    def _newton(self, p, q, iterations: int = 8, tol: float = 1e-9):
        p = np.array(p, dtype=float)
        fn, h = self._fn, 1e-3
        active = np.all(np.isfinite(p), axis=1)
        for _ in range(iterations):
            idx = np.flatnonzero(active)
            if not len(idx):
                break
            pp, qq = p[idx], q[idx]
            r = fn(pp) - qq
            err = np.linalg.norm(r, axis=1)
            jx = (fn(pp + [h, 0.0]) - fn(pp - [h, 0.0])) / (2 * h)
            jy = (fn(pp + [0.0, h]) - fn(pp - [0.0, h])) / (2 * h)
            det = jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0]
            with np.errstate(divide="ignore", invalid="ignore"):
                sx = -(jy[:, 1] * r[:, 0] - jy[:, 0] * r[:, 1]) / det
                sy = -(-jx[:, 1] * r[:, 0] + jx[:, 0] * r[:, 1]) / det
            step = np.stack([sx, sy], axis=1)
            step[~np.all(np.isfinite(step), axis=1)] = 0.0
            for _ in range(4):
                trial = pp + step
                better = np.linalg.norm(fn(trial) - qq, axis=1) < err
                pp = np.where(better[:, None], trial, pp)
                step = np.where(better[:, None], 0.0, step / 2)
            p[idx] = pp
            active[idx] = err > tol
        return p

    #: :mod:`asapcore.rendering.render` renders an "exact" quality through :meth:`sample_map`
    #: (the lattice, with the pixels in rough cells re-solved against ``fn``), not the lattice alone
    @property
    def exact_render(self) -> bool:
        return bool(self._exact_cells.any())

    def sample_map(self, r0, r1, width, scale=1.0):
        """The exact sampling map of output rows ``r0:r1``: the lattice's inverse, and where the
        lattice is rough (its cells that miss ``fn`` by more than a quarter of the tolerance, their
        neighbours, the cells near a kink of the map) each pixel solved against ``fn`` itself to
        ``EXACT_PX``; ``info["exact_pixels"]``-style counts are in :attr:`last_exact_pixels`."""
        q = pixel_centres(r0, r1, width, scale).reshape(-1, 2)
        p = self.grid_warp.inverse(q)
        ok = np.flatnonzero(np.all(np.isfinite(p), axis=1))
        self.last_exact_pixels = 0
        if len(ok) and self._exact_cells.any():
            cell, _, _ = self.grid_warp.grid.locate(p[ok])
            sel = ok[self._exact_cells[cell]]
            if len(sel):
                p[sel] = self._solve_exactly(p[sel], q[sel])
                self.last_exact_pixels = len(sel)
        return p.reshape(r1 - r0, width, 2).astype(np.float32)

    def _solve_exactly(self, p, q, iterations: int = 12):
        """Newton steps on ``fn(p) = q`` with the lattice's own Jacobian (cheap, no extra ``fn``
        calls): one evaluation of ``fn`` per step; a step that does not bring ``fn(p)`` nearer
        ``q`` is halved.  Points that do not converge keep their best value."""
        fn, lattice, h = self._fn, self.grid_warp, 0.25
        p = p.copy()
        r = fn(p) - q
        err = np.linalg.norm(r, axis=1)
        active = np.flatnonzero(err > EXACT_PX)
        damp = np.ones(len(p))
        for _ in range(iterations):
            if not len(active):
                break
            pp = p[active]
            jx = (lattice(pp + [h, 0.0]) - lattice(pp - [h, 0.0])) / (2 * h)
            jy = (lattice(pp + [0.0, h]) - lattice(pp - [0.0, h])) / (2 * h)
            det = jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0]
            ra = r[active]
            with np.errstate(divide="ignore", invalid="ignore"):
                sx = -(jy[:, 1] * ra[:, 0] - jy[:, 0] * ra[:, 1]) / det
                sy = -(-jx[:, 1] * ra[:, 0] + jx[:, 0] * ra[:, 1]) / det
            step = np.stack([sx, sy], axis=1) * damp[active, None]
            step[~np.all(np.isfinite(step), axis=1)] = 0.0
            trial = pp + step
            rt = fn(trial) - q[active]
            et = np.linalg.norm(rt, axis=1)
            better = et < err[active]
            idx = active[better]
            p[idx], r[idx], err[idx] = trial[better], rt[better], et[better]
            damp[active[~better]] *= 0.5
            damp[idx] = np.minimum(1.0, 2 * damp[idx])
            active = active[(err[active] > EXACT_PX) & (damp[active] > 1e-3)]
        left = np.flatnonzero(err > EXACT_PX)
        if len(left):  # a few, at a crease or a fold: Newton with fn's own Jacobian from there
            fix = self._newton(p[left], q[left])
            good = np.linalg.norm(fn(fix) - q[left], axis=1) < err[left]
            p[left[good]] = fix[good]
        return p


#: an exact render solves each pixel of a rough lattice cell against the map to this (px)
EXACT_PX = 0.01
#: the stated bound of an exact render of a lattice method against its own map (px): measured on
#: the demo (tests/test_lattice_render.py) farther than NEAR_END_SPACINGS lattice spacings from a
#: segment's end, and everywhere (MLS's derivatives are unbounded at a segment's end, and the
#: lattice's error there decays slowly)
EXPORT_BOUND_PX = 0.3
EXPORT_BOUND_NEAR_END_PX = 0.5
NEAR_END_SPACINGS = 4
#: the lattice bound is stated where the map lands within the photo's frame widened by this
#: fraction of its size on each side: a render into a frame of the photo's size never shows more
FRAME_MARGIN = 0.25


def _grow(mask: np.ndarray) -> np.ndarray:
    """``mask`` (rows, cols) and its 8 neighbours."""
    out = mask.copy()
    out[1:] |= mask[:-1]
    out[:-1] |= mask[1:]
    out[:, 1:] |= out[:, :-1].copy()
    out[:, :-1] |= out[:, 1:].copy()
    return out


def _lattice_error(fn, warp: Warp, singular=np.zeros((0, 2)), radius: float = 0.0) -> tuple[float, float]:  # noqa: B008 (read only)
    """Largest distance between ``fn`` and the lattice's bilinear map at cell centres and edge
    midpoints (where bilinear interpolation is furthest from its nodes): away from the
    ``singular`` points (farther than ``radius``), and everywhere.

    MLS with segments has unbounded derivatives at segment endpoints, so no uniform lattice
    meets a tolerance right there; the bound is stated outside a radius of two lattice
    spacings around them, and where the map lands within a photo's size of the frame; the
    error everywhere is reported as well.
    """
    g = warp.grid
    cs = g.cell_size
    v = g.vertices
    probes = [v + [cs / 2, cs / 2]]  # cell centres: bilinear's largest error for smooth maps
    x0, y0, x1, y1 = g.extent
    p = np.concatenate(probes)[: g.n_vertices]
    p = p.reshape(g.ny + 1, g.nx + 1, 2)[:-1, :-1].reshape(-1, 2)  # one per cell, in cell order
    mapped = fn(p)
    err = np.linalg.norm(mapped - warp(p), axis=1)
    # the bound is stated where the map lands within the frame and a margin: far outside (near
    # a homography's vanishing line, which APAP approaches) the pixels are never drawn
    x0, y0, x1, y1 = g.extent
    mw, mh = FRAME_MARGIN * (x1 - x0), FRAME_MARGIN * (y1 - y0)
    far = np.all((mapped >= [x0 - mw, y0 - mh]) & (mapped <= [x1 + mw, y1 + mh]), axis=1)
    for s in singular:
        far &= np.sum((p - s) ** 2, axis=1) > radius * radius
    return (float(np.nanmax(err[far])) if far.any() else 0.0), float(np.nanmax(err)), err


# --- triangle meshes ------------------------------------------------------------------------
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
        tri, bary = self._rest_locator.locate(p)
        out = np.full_like(p, np.nan)
        ok = tri >= 0
        out[ok] = np.einsum("nk,nkd->nd", bary[ok], self.vertices[self.triangles[tri[ok]]])
        return out

    def _inverse(self, q):
        tri, bary = self._deformed_locator.locate(q)
        out = np.full_like(q, np.nan)
        ok = tri >= 0
        out[ok] = np.einsum("nk,nkd->nd", bary[ok], self.rest[self.triangles[tri[ok]]])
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


# --- residuals of any map -------------------------------------------------------------------
def constraint_residuals(fn: Callable[[np.ndarray], np.ndarray], constraints, image_size,
                         spacing: float | None = None) -> dict:
    """Largest miss (px) of each enabled constraint under the map ``fn``.

    The constraint is sampled as the engine samples it (about one sample per ``spacing`` px,
    default 1/60 of the long side) and its rows ``T p = d`` are evaluated at the mapped
    samples; the rows are in px (unit normals), so the miss is a distance.
    """
    w, h = image_size
    box = (-0.5, -0.5, w - 0.5, h - 0.5)
    spacing = spacing or max(w, h) / 60.0
    out = {}
    for c in check_ids(constraints):
        try:
            cc = compile_constraint(c, box, spacing)
        except ConstraintError:
            continue
        p = fn(cc.samples)
        if not np.all(np.isfinite(p)):
            out[c.id] = math.inf
            continue
        miss = cc.T @ p.ravel() - cc.d
        out[c.id] = float(np.abs(miss).max()) if len(miss) else 0.0
    return out


def check_segments(items) -> None:
    """Refuse zero-length segments (moving, and reference for the two-sided kinds) with the
    engine's message, for every method alike."""
    from ..solve.constraints import DIRECTION_KINDS

    for c in items:
        if not isinstance(c, LinePair) or not c.enabled:
            continue
        sides = [("moving", c.moving)] + ([("reference", c.reference)] if c.kind not in DIRECTION_KINDS else [])
        for side, (a, b) in sides:
            if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-6:
                raise ConstraintError(f"constraint {c.id}: the {side} segment has zero length", (c.id,))


def split_constraints(items) -> tuple[list, list]:
    """The enabled line pairs and point pairs of ``items`` (ids filled in), in two lists."""
    items = check_ids(items)
    return [c for c in items if isinstance(c, LinePair)], [c for c in items if isinstance(c, PointPair)]


class ScaledTransform(Transform):
    """``t`` for the moving photo resized by ``factor`` (pixel centres kept): the preview's copy.

    Moving-side coordinates are ``(p + 0.5) * factor - 0.5``; the reference side is unchanged.
    """

    def __init__(self, t: Transform, factor: float, grid_warp: Warp | None = None):
        super().__init__(method=t.method, params=t.params, residuals=t.residuals, conflicts=t.conflicts,
                         solve_time_ms=t.solve_time_ms, info=t.info)
        self.t = t
        self.factor = float(factor)
        self.grid_warp = grid_warp
        if t.image_size is not None:
            self.image_size = tuple(int(round(v * factor)) for v in t.image_size)

    def _to_source(self, p):
        return (p + 0.5) / self.factor - 0.5

    def _from_source(self, p):
        return (p + 0.5) * self.factor - 0.5

    def _forward(self, p):
        return self.t(self._to_source(p))

    def _inverse(self, q):
        return self._from_source(self.t.inverse(q))

    def sample_map(self, r0, r1, width, scale=1.0):
        return self._from_source(np.asarray(self.t.sample_map(r0, r1, width, scale), dtype=float)).astype(np.float32)

    @property
    def folded_cells(self):
        return self.t.folded_cells
