"""The engine's quad-grid presets (AAAP, ASAP, ...) behind the registry."""
from __future__ import annotations

import inspect
import time
from typing import TYPE_CHECKING

from ..mesh.energy import preset
from ..mesh.grid import Grid
from ..solve.solver import Warper
from .transform import GridTransform

if TYPE_CHECKING:
    from .mesh import GridMeshSolver

__all__ = ["GridMethod", "warper_takes_precision"]


def warper_takes_precision() -> bool:
    """True once the engine's Warper solves soft constraints itself (``precision=``)."""
    return "precision" in inspect.signature(Warper.solve).parameters or "precision" in inspect.signature(Warper).parameters


class GridMethod:
    """A prepared engine warp for one photo size: the grid and its factorisation.

    Parameters
    ----------
    image_size : (width, height) of the moving photo.
    preset_name : energy preset (``aaap``, ``asap``, ``two-triangle``, ``bilinear``, ``mean-value``).
    alpha, beta : override the preset's energy weights.
    cells : cells along the long side.
    border, samples_per_cell : as :class:`~asapcore.Warper`.
    precision : None for exact constraints (the paper), or the stated precision of the lines
        in px (soft constraints).  The engine's own soft solve is used when it has one; until
        then the same energy is solved softly by :class:`~asapcore.methods.mesh.MeshSolver`.
    """

    def __init__(self, image_size, preset_name: str = "aaap", alpha=None, beta=None, cells: int = 60,
                 border: str = "free", samples_per_cell: float = 1.0, precision=None):
        energy = preset(preset_name)
        self.name = preset_name
        self.alpha = float(energy.alpha if alpha is None else alpha)
        self.beta = float(energy.beta if beta is None else beta)
        self.precision = None if precision in (None, 0, "exact") else float(precision)
        if self.precision is not None and not self.precision > 0:
            raise ValueError(f"precision must be a positive number of px, or None for exact, got {precision!r}")
        w, h = image_size
        self.grid = Grid.for_image(int(w), int(h), cells=int(cells))
        self.params = {"alpha": self.alpha, "beta": self.beta, "cells": int(cells), "border": border,
                       "samples_per_cell": float(samples_per_cell), "precision": self.precision}
        self._soft: GridMeshSolver | None = None
        self.warper: Warper | None = None
        if self.precision is not None and not warper_takes_precision():
            from .mesh import grid_mesh_solver

            self._soft = grid_mesh_solver(self.grid, self.alpha, self.beta, border, samples_per_cell)
        else:
            self.warper = Warper(self.grid, self.alpha, self.beta, border=border,
                                 samples_per_cell=samples_per_cell, precision=self.precision)

    def solve(self, pairs, points=(), fold_rule: bool | None = None):
        """``fold_rule``: as :meth:`asapcore.Warper.solve` (False: a drag frame leaves the fold
        rule to the settled solve); the soft mesh solvers have none."""
        t0 = time.perf_counter()
        constraints = [*pairs, *points]
        if self._soft is not None:
            warp = self._soft.solve_grid(constraints, precision=self.precision)
        else:
            assert self.warper is not None  # __init__ makes one of the two
            warp = self.warper.solve(constraints, fold_rule=fold_rule)
        return GridTransform(warp, method=self.name, params=self.params,
                             solve_time_ms=(time.perf_counter() - t0) * 1e3, info=dict(warp.info))
