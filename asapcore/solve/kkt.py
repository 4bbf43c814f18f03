"""Plain sparse KKT solve of problem (4), built from scratch every time.

This is the independent check of :class:`asapcore.Warper` and the baseline of the benchmark:
no factorisation is kept, no structure is exploited beyond scipy's ``spsolve``.
"""
from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..mesh.assembly import assemble_grid, real_form
from ..mesh.grid import Grid
from .constraints import Constraint, check_ids, compile_constraint
from .solver import constraint_rows, fixed_dofs

__all__ = ["kkt_solve"]


def kkt_solve(
    grid: Grid,
    constraints: Iterable[Constraint],
    alpha: float = 1.0,
    beta: float = 1e-3,
    border: str = "free",
    samples_per_cell: float = 1.0,
) -> np.ndarray:
    """Vertex positions (n, 2) minimising ``x^T M x`` subject to the constraints.

    Solves ``[[M, C^T], [C, 0]] [x; lam] = [0; d]`` with the border's fixed coordinates added as
    rows of ``C``.  Needs constraints that fix the similarity freedom (else the matrix is
    singular) and independent rows.
    """
    n = grid.n_vertices
    M = real_form(assemble_grid(grid, alpha, beta))
    compiled = [
        compile_constraint(c, grid.extent, grid.cell_size, samples_per_cell) for c in check_ids(constraints)
    ]
    C, d, _ = constraint_rows(grid, compiled)
    fixed = fixed_dofs(grid, border)
    if len(fixed):
        g = np.concatenate([grid.vertices[:, 0], grid.vertices[:, 1]])
        F = sp.coo_matrix((np.ones(len(fixed)), (np.arange(len(fixed)), fixed)), shape=(len(fixed), 2 * n))
        C = sp.vstack([C, F], format="csr")
        d = np.concatenate([d, g[fixed]])
    kkt = sp.bmat([[M, C.T], [C, None]], format="csc")
    rhs = np.concatenate([np.zeros(2 * n), d])
    sol = spla.spsolve(kkt, rhs)
    x = sol[: 2 * n]
    return np.stack([x[:n], x[n:]], axis=1)
