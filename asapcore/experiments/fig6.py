"""The paper's Fig. 6: can the generalized ASAP warp imitate a homography?

A square of 32 x 32 cells (20 px each) is warped onto a trapezoid by line constraints on its
four sides, linear or flexible, with beta = 1e-4 (AAAP) or beta = 3 (ASAP).  Each run is
compared with the true homography of the square onto the trapezoid and with the bilinear map
of the square onto it.
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..mesh.grid import Grid
from ..solve.constraints import LinePair
from ..solve.solver import Warper
from ..transforms.grid_warp import Warp

__all__ = ["Fig6Result", "fig6_setup", "run_fig6", "grid_line_bend", "FIG6_CASES"]

CELLS = 32
CELL_PX = 20.0
SIDE = CELLS * CELL_PX
#: the trapezoid: the top side shrinks to half its width, as a facade seen from below
TRAPEZOID = np.array([[160.0, 0.0], [480.0, 0.0], [640.0, 640.0], [0.0, 640.0]])
SQUARE = np.array([[0.0, 0.0], [SIDE, 0.0], [SIDE, SIDE], [0.0, SIDE]])
FIG6_CASES = [(kind, beta) for kind in ("linear", "flexible") for beta in (1e-4, 3.0)]


@dataclass(frozen=True)
class Fig6Result:
    kind: str
    beta: float
    warp: Warp
    rms_to_homography: float
    max_to_homography: float
    rms_to_bilinear: float
    max_bend: float
    homography_bend: float


def fig6_setup():
    """The grid, the homography ``H`` (square -> trapezoid) and the bilinear map's vertices."""
    grid = Grid(CELLS, CELLS, CELL_PX, origin=(0.0, 0.0))
    H = cv2.getPerspectiveTransform(SQUARE.astype(np.float32), TRAPEZOID.astype(np.float32)).astype(float)
    v = grid.vertices
    u, w = v[:, 0:1] / SIDE, v[:, 1:2] / SIDE
    t = TRAPEZOID
    bilinear = (1 - u) * (1 - w) * t[0] + u * (1 - w) * t[1] + u * w * t[2] + (1 - u) * w * t[3]
    return grid, H, bilinear


def apply_homography(H: np.ndarray, points: np.ndarray) -> np.ndarray:
    p = np.c_[points, np.ones(len(points))] @ H.T
    return p[:, :2] / p[:, 2:3]


def side_constraints(kind: str) -> list[LinePair]:
    """The four sides of the square, each tied to its side of the trapezoid."""
    out = []
    for k in range(4):
        a, b = SQUARE[k], SQUARE[(k + 1) % 4]
        ra, rb = TRAPEZOID[k], TRAPEZOID[(k + 1) % 4]
        out.append(LinePair(moving=(a, b), reference=(ra, rb), kind=kind, id=f"side{k}"))
    return out


def grid_line_bend(grid: Grid, vertices: np.ndarray) -> float:
    """Largest distance of a deformed grid line's vertices from the chord of its ends."""
    pts = vertices.reshape(grid.ny + 1, grid.nx + 1, 2)
    worst = 0.0
    for lines in (pts, pts.transpose(1, 0, 2)):  # rows, then columns
        a = lines[:, :1, :]
        b = lines[:, -1:, :]
        d = b - a
        length = np.linalg.norm(d, axis=2)
        rel = lines - a
        dist = np.abs(d[..., 0] * rel[..., 1] - d[..., 1] * rel[..., 0]) / length
        worst = max(worst, float(dist.max()))
    return worst


def run_fig6(kind: str, beta: float, alpha: float = 1.0) -> Fig6Result:
    grid, H, bilinear = fig6_setup()
    warper = Warper(grid, alpha=alpha, beta=beta)
    warp = warper.solve(side_constraints(kind))
    truth = apply_homography(H, grid.vertices)
    err = np.linalg.norm(warp.vertices - truth, axis=1)
    bil = np.linalg.norm(warp.vertices - bilinear, axis=1)
    return Fig6Result(
        kind,
        beta,
        warp,
        float(np.sqrt(np.mean(err**2))),
        float(err.max()),
        float(np.sqrt(np.mean(bil**2))),
        grid_line_bend(grid, warp.vertices),
        grid_line_bend(grid, truth),
    )
