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

__all__ = ["LatticeTransform"]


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
                 start_cells: int = 32, max_cells: int = 256, singular_points=None, refine: int = 4, **kwargs):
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
            coarse_ok = cell_error[~grown.ravel()]
            error = max(float(coarse_ok.max()) if len(coarse_ok) else 0.0, fine_error)
            warp = fine_warp
        self.grid_warp = warp
        self.info = MappingProxyType({**self.info, "lattice_cells": cells, "lattice_spacing_px": grid.cell_size,
                                      "refined_cells": int(grown.sum()),
                                      "interpolation_error_px": error, "interpolation_error_max_px": error_all,
                                      "interpolation_tolerance_px": tolerance,
                                      "within_tolerance": bool(error <= tolerance)})

    def _forward(self, p):
        return self._fn(p)

    def _inverse(self, q, iterations: int = 8, tol: float = 1e-9):
        # start from the lattice's inverse, then damped Newton on fn(p) = q with a
        # finite-difference Jacobian (each step is kept only if it brings fn(p) nearer q)
        p = self.grid_warp.inverse(q)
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

    def sample_map(self, r0, r1, width, scale=1.0):  # the lattice map, as rendered
        return self.grid_warp.inverse(pixel_centres(r0, r1, width, scale)).astype(np.float32)


def _lattice_error(fn: Callable[[np.ndarray], np.ndarray], warp: Warp, singular: np.ndarray = np.zeros((0, 2)),  # noqa: B008 (read only)
                   radius: float = 0.0) -> tuple[float, float, np.ndarray]:
    """Largest distance between ``fn`` and the lattice's bilinear map at the cell centres (where
    bilinear interpolation is furthest from its nodes for a smooth map): away from the
    ``singular`` points (farther than ``radius``), and everywhere; and the distance per cell.

    MLS with segments has unbounded derivatives at segment endpoints, so no uniform lattice
    meets a tolerance right there; the bound is stated outside a radius of two lattice
    spacings around them, and where the map lands within a photo's size of the frame; the
    error everywhere is reported as well.
    """
    g = warp.grid
    cs = g.cell_size
    v = g.vertices
    p = v + [cs / 2, cs / 2]  # cell centres: bilinear's largest error for smooth maps
    p = p.reshape(g.ny + 1, g.nx + 1, 2)[:-1, :-1].reshape(-1, 2)  # one per cell, in cell order
    mapped = fn(p)
    err = np.linalg.norm(mapped - warp(p), axis=1)
    # the bound is stated where the map lands within a photo's size of the frame: far outside
    # (near a homography's vanishing line) an error of pixels is a tiny relative one, never shown
    x0, y0, x1, y1 = g.extent
    w, h = x1 - x0, y1 - y0
    far = np.all((mapped >= [x0 - w, y0 - h]) & (mapped <= [x1 + w, y1 + h]), axis=1)
    for s in singular:
        far &= np.sum((p - s) ** 2, axis=1) > radius * radius
    return (float(np.nanmax(err[far])) if far.any() else 0.0), float(np.nanmax(err)), err

