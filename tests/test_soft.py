"""Soft constraints ("line precision"): the Warper against an independent sparse least squares."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla

from asapcore import Grid, LinePair, PointPair, Warper
from asapcore.mesh.assembly import assemble_grid, real_form
from asapcore.solve.constraints import check_ids, compile_constraint
from asapcore.solve.solver import constraint_rows, fixed_dofs


def soft_oracle(grid, pairs, alpha, beta, border, precision):
    """argmin x^T M x + |C x - d|^2 / precision^2, by one sparse solve of the normal equations."""
    n = grid.n_vertices
    M = real_form(assemble_grid(grid, alpha, beta))
    compiled = [compile_constraint(c, grid.extent, grid.cell_size, 1.0) for c in check_ids(pairs)]
    C, d, _ = constraint_rows(grid, compiled)
    mu = 1.0 / precision**2
    H = (M + mu * (C.T @ C)).tocsr()
    rhs = mu * (C.T @ d)
    g = np.r_[grid.vertices[:, 0], grid.vertices[:, 1]]
    fixed = fixed_dofs(grid, border)
    free = np.setdiff1d(np.arange(2 * n), fixed)
    x = g.copy()
    x[free] = spla.spsolve(H[free][:, free].tocsc(), rhs[free] - H[free][:, fixed] @ g[fixed])
    return np.stack([x[:n], x[n:]], axis=1)


def scene(rng, size):
    pairs = []
    for k in range(6):
        a, b = rng.uniform(0.1 * size, 0.9 * size, (2, 2))
        pairs.append(LinePair((a, b), (a + rng.normal(0, 6, 2), b + rng.normal(0, 6, 2)), id=k))
    # a contradiction: the same point sent to two places (soft rows take it in their stride)
    p = rng.uniform(0.2 * size, 0.8 * size, 2)
    pairs += [PointPair(p, p + 3, id="p"), PointPair(p, p - 2, id="q")]
    return pairs


@pytest.mark.parametrize("border", ["free", "fixed", "sliding"])
@pytest.mark.parametrize("precision", [0.5, 2.0])
def test_soft_solve_is_the_least_squares_minimiser(border, precision):
    rng = np.random.default_rng(5)
    grid = Grid(30, 30, 10.0)
    pairs = scene(rng, 300)
    for beta in (1e-3, 1.0):
        expect = soft_oracle(grid, pairs, 1.0, beta, border, precision)
        got = Warper(grid, 1.0, beta, border=border, precision=precision).solve(pairs)
        assert np.abs(got.vertices - expect).max() < 1e-6
        # per solve, on an exact Warper, gives the same
        again = Warper(grid, 1.0, beta, border=border).solve(pairs, precision=precision)
        assert np.abs(again.vertices - expect).max() < 1e-6
        assert got.conflicts == {} and got.info["precision"] == precision


def test_soft_approaches_exact_as_precision_goes_to_zero():
    rng = np.random.default_rng(8)
    grid = Grid(30, 30, 10.0)
    pairs = scene(rng, 300)[:6]  # consistent: lines only
    exact = Warper(grid).solve(pairs)
    assert exact.max_residual < 1e-5
    errors = []
    for precision in (1.0, 0.1, 0.01, 0.001):
        soft = Warper(grid).solve(pairs, precision=precision)
        errors.append(np.abs(soft.vertices - exact.vertices).max())
    assert errors[-1] < 1e-3
    assert all(b < a for a, b in zip(errors, errors[1:]))


def test_soft_drag_reuses_the_factor_and_matches_a_fresh_solve():
    rng = np.random.default_rng(9)
    grid = Grid(30, 30, 10.0)
    pairs = scene(rng, 300)
    warper = Warper(grid, precision=1.0)
    warper.drag_min_rows = 1
    warper.solve(pairs)
    for _step in range(3):
        p = pairs[0]
        pairs[0] = LinePair(p.moving, (p.reference[0], (p.reference[1][0] + 2, p.reference[1][1] + 1)), id=p.id)
        got = warper.solve(pairs)
        assert np.abs(got.vertices - soft_oracle(grid, pairs, 1.0, 1e-3, "free", 1.0)).max() < 1e-6
    assert warper._drag is not None
    # switching to exact per solve drops the soft factor
    exact = warper.solve(pairs[:6], precision=None)
    assert exact.max_residual < 1e-5


def test_precision_is_validated():
    grid = Grid(5, 5, 10.0)
    for bad in (0.0, -1.0, float("nan"), "x"):
        with pytest.raises(ValueError, match="precision"):
            Warper(grid, precision=bad)
        with pytest.raises(ValueError, match="precision"):
            Warper(grid).solve([], precision=bad)
