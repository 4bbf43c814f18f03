"""Constraint rows on the grid: border-held coordinates, where samples sit, each constraint's rows.

A constraint compiled to ``T p = d`` on its sample positions ``p`` becomes rows on the
coordinates of the vertices its samples touch, ``R = T W`` (``W`` the bilinear weights).
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..mesh.grid import Grid
from .constraints import BORDER_CONDITIONS, CompiledConstraint

__all__ = ["Samples", "Rows", "fixed_dofs", "samples", "constraint_rows"]


def fixed_dofs(grid: Grid, border: str) -> np.ndarray:
    """Real coordinates (x block then y block) held in place by a border condition.

    ``fixed``: both coordinates of every border vertex.  ``sliding``: the coordinate across
    the border (x on the left and right sides, y on the top and bottom), so border vertices
    slide along their straight border line; corners keep both.
    """
    if border not in BORDER_CONDITIONS:
        raise ValueError(f"unknown border condition {border!r} (expected one of {', '.join(BORDER_CONDITIONS)})")
    n = grid.n_vertices
    if border == "free":
        return np.zeros(0, dtype=np.int64)
    b = grid.border_vertices
    if border == "fixed":
        return np.concatenate([b, b + n])
    jj, ii = np.divmod(np.arange(n), grid.nx + 1)
    xs = np.flatnonzero((ii == 0) | (ii == grid.nx))
    ys = np.flatnonzero((jj == 0) | (jj == grid.ny))
    return np.concatenate([xs, ys + n])


@dataclass
class Samples:
    """Moving-side data of one constraint: where its samples sit in the grid."""

    vertices: np.ndarray  # (V,) unique grid vertices touched
    dofs: np.ndarray  # (2V,) their real coordinates, ordered (v0x, v0y, v1x, v1y, ...)
    Wd: np.ndarray  # (2s, 2V): sample coordinates as combinations of those dofs
    index: np.ndarray  # (s, 4)
    weight: np.ndarray  # (s, 4)
    gamma_index: np.ndarray | None = None  # rows of Gamma for ``dofs``, valid for gamma_epoch
    gamma_epoch: int = -1


@dataclass
class Rows:
    """One constraint's rows: on vertex coordinates, on the null space, and as sparse T."""

    R: np.ndarray  # (m_k, 2V)
    B: np.ndarray  # (m_k, nnull)
    rhs: np.ndarray  # (m_k,) d - C g: what the displacement must do
    t_row: np.ndarray
    t_col: np.ndarray
    t_val: np.ndarray


def samples(grid: Grid, points: np.ndarray) -> Samples:
    """The bilinear weights of ``points`` on the vertices they touch."""
    n = grid.n_vertices
    index, weight = grid.interpolation(points)
    verts, local = np.unique(index, return_inverse=True)
    local = local.reshape(index.shape)
    s, nv = len(points), len(verts)
    wd = np.zeros((2 * s, 2 * nv))
    rows = np.repeat(np.arange(s), 4)
    np.add.at(wd, (2 * rows, 2 * local.ravel()), weight.ravel())
    np.add.at(wd, (2 * rows + 1, 2 * local.ravel() + 1), weight.ravel())
    dofs = np.stack([verts, verts + n], axis=1).ravel()
    return Samples(verts, dofs, wd, index, weight)


def constraint_rows(grid: Grid, compiled: Sequence[CompiledConstraint]) -> tuple[sp.csr_matrix, np.ndarray, list]:
    """The global sparse rows ``C x = d`` of compiled constraints (for checks and baselines).

    Returns ``C`` of shape (m, 2n), ``d`` of shape (m,), and the owning id of each row.
    """
    blocks, rhs, owners = [], [], []
    n = grid.n_vertices
    for cc in compiled:
        smp = samples(grid, cc.samples)
        local = sp.csr_matrix(cc.T @ smp.Wd)
        cols = smp.dofs[local.indices]
        blocks.append(sp.csr_matrix((local.data, cols, local.indptr), shape=(local.shape[0], 2 * n)))
        rhs.append(cc.d)
        owners += [cc.id] * len(cc.d)
    if not blocks:
        return sp.csr_matrix((0, 2 * n)), np.zeros(0), []
    return sp.vstack(blocks, format="csr"), np.concatenate(rhs), owners
