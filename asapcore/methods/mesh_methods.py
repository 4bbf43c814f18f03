"""Triangle-mesh ASAP and AAAP as the deviation from the best-fit homography (AAAP-h)."""
from __future__ import annotations

import time

import numpy as np

from ..mesh.grid import Grid
from .homography import fit_homography
from .mesh import grid_mesh_solver, triangle_mesh_solver
from .transform import MeshTransform, Transform, apply_homography, split_constraints

__all__ = ["TriangleASAP", "DeviationTransform", "HomographyAAAP"]


def _precision(value):
    return None if value in (None, 0, "exact") else float(value)


class TriangleASAP:
    """ASAP on a triangle mesh, rendered piecewise affine (the paper's triangle comparison)."""

    def __init__(self, image_size, mesh: str = "grid", cells: int = 60, samples_per_cell: float = 1.0,
                 precision=None):
        self.solver = triangle_mesh_solver(image_size, mesh, cells, samples_per_cell)
        self.precision = _precision(precision)
        self.params = {"mesh": mesh, "cells": cells, "samples_per_cell": samples_per_cell, "precision": self.precision}

    def solve(self, pairs, points=()):
        t0 = time.perf_counter()
        delta, rep = self.solver.solve([*pairs, *points], precision=self.precision)
        s = self.solver
        return MeshTransform(s.rest, s.triangles, s.rest + delta, method="tri-asap", params=self.params,
                             residuals=rep["residuals"], conflicts=rep["conflicts"],
                             solve_time_ms=(time.perf_counter() - t0) * 1e3,
                             info={"energy": rep["energy"], "rows": rep["rows"], "prepare_ms": s.prepare_ms})


class DeviationTransform(Transform):
    """``x(p) = H(p) + delta(p)``: a homography plus a bilinearly interpolated grid displacement."""

    def __init__(self, H: np.ndarray, grid: Grid, delta: np.ndarray, **kwargs):
        super().__init__(**kwargs)
        self.H = np.array(H, dtype=float)
        self.H_inv = np.linalg.inv(self.H)
        self.grid = grid
        self.delta = np.array(delta, dtype=float)
        self.delta.setflags(write=False)

    @property
    def vertices(self) -> np.ndarray:
        """The deformed grid vertices ``H(g) + delta``."""
        return apply_homography(self.H, self.grid.vertices) + self.delta

    def _displacement(self, p):
        index, weight = self.grid.interpolation(p)
        return np.einsum("nk,nkd->nd", weight, self.delta[index])

    def _forward(self, p):
        return apply_homography(self.H, p) + self._displacement(p)

    def _inverse(self, q, iterations: int = 30, tol: float = 1e-7):
        # fixed point p = H^-1(q - delta(p)): it contracts where delta varies slowly next to H,
        # which is most of the photo and costs one displacement per step
        q = np.asarray(q, dtype=float)
        p = apply_homography(self.H_inv, q)
        active = np.all(np.isfinite(p), axis=1)
        for _ in range(iterations):
            if not active.any():
                break
            idx = np.flatnonzero(active)
            nxt = apply_homography(self.H_inv, q[idx] - self._displacement(p[idx]))
            step = np.linalg.norm(nxt - p[idx], axis=1)
            p[idx] = nxt
            active[idx] = np.isfinite(step) & (step > tol)
        # where delta bends fast (hand-placed lines the homography misses by tens of px, around a
        # pillar) the iteration oscillates or runs away: Newton from the homography's guess finds
        # those preimages (they left 13 % of a real pair's warped photo blank)
        left = np.flatnonzero(active)
        if left.size:
            p[left] = self._newton(q[left], apply_homography(self.H_inv, q[left]))
            active[left] = ~np.all(np.isfinite(p[left]), axis=1)
        # points that did not settle, or whose source lies outside the grid, have no preimage
        bad = active | ~self.grid.contains(p, tol=1e-6)
        p[bad] = np.nan
        return p

    def _newton(self, q, p, iterations: int = 40, tol_px: float = 1e-7, accept_px: float = 1e-4):
        """Damped Newton on ``forward(p) = q`` (central-difference Jacobian, the step halved until
        the miss shrinks); NaN where it does not get within ``accept_px``."""
        h = 1e-4 * self.grid.cell_size
        ex, ey = np.array([h, 0.0]), np.array([0.0, h])
        p = np.array(p, dtype=float)
        r = self._forward(p) - q
        err = np.linalg.norm(r, axis=1)
        active = np.isfinite(err) & (err > tol_px)
        for _ in range(iterations):
            idx = np.flatnonzero(active)
            if not idx.size:
                break
            pi, ri, qi = p[idx], r[idx], q[idx]
            jx = (self._forward(pi + ex) - self._forward(pi - ex)) / (2 * h)
            jy = (self._forward(pi + ey) - self._forward(pi - ey)) / (2 * h)
            det = jx[:, 0] * jy[:, 1] - jy[:, 0] * jx[:, 1]
            with np.errstate(divide="ignore", invalid="ignore"):
                step = np.stack([(-ri[:, 0] * jy[:, 1] + jy[:, 0] * ri[:, 1]) / det,
                                 (-jx[:, 0] * ri[:, 1] + ri[:, 0] * jx[:, 1]) / det], axis=1)
            t = np.ones(len(idx))
            for _halve in range(10):
                cand = pi + t[:, None] * step
                rc = self._forward(cand) - qi
                ec = np.linalg.norm(rc, axis=1)
                worse = ~(ec < err[idx])  # NaN counts as worse
                if not worse.any():
                    break
                t[worse] *= 0.5
            better = ec < err[idx]
            took = idx[better]
            p[took], r[took], err[took] = cand[better], rc[better], ec[better]
            active[idx] = better & (ec > tol_px)  # no progress even at 1/1024 of the step: stop
        p[~(err <= accept_px)] = np.nan
        return p


class HomographyAAAP:
    """AAAP solved as the deviation from the best-fit global homography.

    ``x = h + delta`` with ``C delta = d - C h``: the homography ``h`` of the constraints
    (:func:`~asapcore.methods.homography.fit_homography`) is taken as the base and AAAP's energy
    is minimised over the displacement only, with the same factorisation for every solve.  On a
    planar scene the constraints agree with ``h`` and ``delta`` is 0; elsewhere ``delta`` bends
    the homography as little as AAAP can.
    """

    def __init__(self, image_size, alpha: float = 1.0, beta: float = 1e-3, cells: int = 60, border: str = "free",
                 samples_per_cell: float = 1.0, precision=None):
        w, h = image_size
        self.grid = Grid.for_image(w, h, cells=cells)
        self.solver = grid_mesh_solver(self.grid, alpha, beta, border, samples_per_cell)
        self.precision = _precision(precision)
        self.params = {"alpha": alpha, "beta": beta, "cells": cells, "border": border,
                       "samples_per_cell": samples_per_cell, "precision": self.precision}

    def solve(self, pairs, points=()):
        t0 = time.perf_counter()
        lines, pts = split_constraints([*pairs, *points])
        H, model = fit_homography(lines, pts)
        delta, rep = self.solver.solve([*lines, *pts], base=lambda s: apply_homography(H, s),
                                       precision=self.precision)
        return DeviationTransform(H, self.grid, delta, method="aaap-h", params=self.params,
                                  residuals=rep["residuals"], conflicts=rep["conflicts"],
                                  solve_time_ms=(time.perf_counter() - t0) * 1e3,
                                  info={"energy": rep["energy"], "rows": rep["rows"], "base_model": model,
                                        "max_deviation_px": float(np.abs(delta).max()) if len(delta) else 0.0})
