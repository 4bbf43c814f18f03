"""A smooth map (MLS, TPS, moving DLT) as a transform: exact at any point, rendered from an
adaptive lattice whose bilinear interpolation error is measured and reported."""
from __future__ import annotations

import math
from collections.abc import Callable
from types import MappingProxyType

import numpy as np

from ..errors import ConstraintError
from ..mesh.grid import Grid
from ..transforms.grid_warp import Warp
from .transform import Transform, pixel_centres

__all__ = ["LatticeTransform", "EXPORT_BOUND_PX", "EXPORT_BOUND_NEAR_END_PX", "NEAR_END_SPACINGS"]


class LatticeTransform(Transform):
    """A smooth map ``fn`` (MLS, TPS, moving DLT), exact at any point, rendered from a lattice.

    ``fn`` is evaluated at the vertices of a square lattice over the moving photo and
    interpolated bilinearly in between; the lattice is halved until the interpolation error,
    measured against ``fn`` at every cell centre, is below ``tolerance`` px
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
        self._lattice: Warp = warp  # the same, typed as never None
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
        return self._newton(self._lattice.inverse(q), q, iterations, tol)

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
        p = self._lattice.inverse(q)
        ok = np.flatnonzero(np.all(np.isfinite(p), axis=1))
        self.last_exact_pixels = 0
        if len(ok) and self._exact_cells.any():
            cell, _, _ = self._lattice.grid.locate(p[ok])
            sel = ok[self._exact_cells[cell]]
            if len(sel):
                p[sel] = self._solve_exactly(p[sel], q[sel])
                self.last_exact_pixels = len(sel)
        return p.reshape(r1 - r0, width, 2).astype(np.float32)

    def _solve_exactly(self, p, q, iterations: int = 12):
        """Newton steps on ``fn(p) = q`` with the lattice's own Jacobian (cheap, no extra ``fn``
        calls): one evaluation of ``fn`` per step; a step that does not bring ``fn(p)`` nearer
        ``q`` is halved.  Points that do not converge keep their best value."""
        fn, lattice, h = self._fn, self._lattice, 0.25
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


def _lattice_error(fn: Callable[[np.ndarray], np.ndarray], warp: Warp, singular: np.ndarray = np.zeros((0, 2)),  # noqa: B008 (read only)
                   radius: float = 0.0) -> tuple[float, float, np.ndarray]:
    """Largest distance between ``fn`` and the lattice's bilinear map at the cell centres (where
    bilinear interpolation is furthest from its nodes for a smooth map): away from the
    ``singular`` points (farther than ``radius``), and everywhere; and the distance per cell.

    MLS with segments has unbounded derivatives at segment endpoints, so no uniform lattice
    meets a tolerance right there; the bound is stated outside a radius of two lattice
    spacings around them, and where the map lands within the frame widened by FRAME_MARGIN of
    its size; the error everywhere is reported as well.
    """
    g = warp.grid
    cs = g.cell_size
    v = g.vertices
    p = v + [cs / 2, cs / 2]  # cell centres: bilinear's largest error for smooth maps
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

