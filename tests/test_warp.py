"""Grids, point location, and the warp value: forward, inverse, folds."""
import numpy as np
import pytest

from asapcore import Grid, LinePair, Warp, Warper
from asapcore.transforms.grid_warp import inverse_bilinear


def test_grid_for_image_sizes():
    g = Grid.for_image(1200, 800, cells=60)
    assert g.nx == 60 and g.cell_size == pytest.approx(20.0)
    assert g.ny == 40
    g = Grid.for_image(1000, 777, cells=60)
    x0, y0, x1, y1 = g.extent
    assert (x0, y0) == (-0.5, -0.5)
    assert x1 == pytest.approx(999.5)
    # the short side overhangs by less than a cell, and is covered
    assert 776.5 <= y1 < 776.5 + g.cell_size
    assert g.n_vertices == 61 * (g.ny + 1)
    with pytest.raises(ValueError):
        Grid.for_image(0, 10)


def test_locate_and_bilinear_weights():
    g = Grid(5, 4, 10.0)
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.5, -0.5], [49.5, 39.5], size=(200, 2))
    index, weight = g.interpolation(pts)
    np.testing.assert_allclose(weight.sum(axis=1), 1.0)
    assert weight.min() >= -1e-12
    # the weights reproduce the point from the undeformed vertices
    np.testing.assert_allclose(np.einsum("nk,nkd->nd", weight, g.vertices[index]), pts, atol=1e-12)
    # a vertex is located exactly
    idx, w = g.interpolation(g.vertices[[7]])
    np.testing.assert_allclose(np.einsum("nk,nkd->nd", w, g.vertices[idx]), g.vertices[[7]])


def homography_warp(grid, H):
    p = np.c_[grid.vertices, np.ones(grid.n_vertices)] @ H.T
    return Warp.from_vertices(grid, p[:, :2] / p[:, 2:])


def test_forward_and_inverse_round_trip():
    grid = Grid(30, 20, 10.0)
    H = np.array([[1.05, 0.08, 12.0], [-0.03, 0.97, 5.0], [2e-4, -1e-4, 1.0]])
    warp = homography_warp(grid, H)
    assert len(warp.folded_cells) == 0
    rng = np.random.default_rng(1)
    pts = rng.uniform([0, 0], [299, 199], size=(5000, 2))
    back = warp.inverse(warp(pts))
    assert np.abs(back - pts).max() < 1e-8
    # vertices map exactly, and points outside the deformed grid get NaN
    np.testing.assert_allclose(warp(grid.vertices), warp.vertices, atol=1e-12)
    far = warp.inverse(np.array([[-500.0, -500.0], [5000.0, 10.0]]))
    assert np.isnan(far).all()


def test_inverse_bilinear_closed_form():
    rng = np.random.default_rng(2)
    quads = np.array([[0, 0], [10, 1], [12, 9], [-1, 11]], dtype=float)[None].repeat(1000, 0)
    quads += rng.normal(0, 1.0, quads.shape)
    u, v = rng.uniform(0, 1, (2, 1000))
    q = quads
    pts = ((1 - u) * (1 - v))[:, None] * q[:, 0] + (u * (1 - v))[:, None] * q[:, 1]
    pts += (u * v)[:, None] * q[:, 2] + ((1 - u) * v)[:, None] * q[:, 3]
    uu, vv = inverse_bilinear(quads, pts)
    assert np.abs(uu - u).max() < 1e-10 and np.abs(vv - v).max() < 1e-10
    # a parallelogram (no quadratic term) is handled too
    para = np.array([[[0, 0], [4, 0], [5, 3], [1, 3]]], dtype=float)
    uu, vv = inverse_bilinear(para, np.array([[2.5, 1.5]]))
    np.testing.assert_allclose([uu[0], vv[0]], [0.5, 0.5])


def test_folded_cells_are_reported():
    grid = Grid(4, 4, 10.0)
    v = grid.vertices.copy()
    centre = grid.vertex_index(2, 2)
    v[centre] += [25.0, 25.0]  # drag one vertex across its neighbours
    warp = Warp.from_vertices(grid, v)
    assert len(warp.folded_cells) >= 1
    assert set(warp.folded_cells) <= {5, 6, 9, 10}
    assert len(Warp.identity(grid).folded_cells) == 0


def test_warp_is_immutable_and_reports_solve():
    grid = Grid(10, 10, 10.0)
    warp = Warper(grid).solve([LinePair(((10.0, 10.0), (80.0, 15.0)), ((12.0, 14.0), (85.0, 10.0)), id="x")])
    with pytest.raises(ValueError):
        warp.vertices[0, 0] = 1.0
    with pytest.raises(Exception):
        warp.energy = 3.0
    assert set(warp.residuals) == {"x"} and warp.residuals["x"] < 1e-6
    assert warp.energy >= 0 and warp.solve_time_ms > 0
    rebuilt = Warp.from_vertices(grid, warp.vertices)
    pts = np.array([[33.3, 44.4], [70.0, 5.0]])
    np.testing.assert_allclose(rebuilt(pts), warp(pts))


def test_folded_cells_reads_the_corner_jacobians_of_every_cell_from_the_vertex_lattice():
    # folded_cells takes its Jacobians from the vertex lattice, not from the gathered quads:
    # the same cells must come out, on smooth warps and on folding ones, and the same values
    from asapcore.transforms.grid_warp import _lattice_jacobians, corner_jacobians

    rng = np.random.default_rng(3)
    grid = Grid(7, 5, 10.0, (-0.5, -0.5))
    for noise in (0.5, 4.0, 9.0):
        v = grid.vertices + rng.normal(0, noise, grid.vertices.shape)
        warp = Warp(grid, v)
        quads_jac = corner_jacobians(v[grid.cells])  # (cells, 4)
        assert np.array_equal(_lattice_jacobians(v, grid).T, quads_jac)
        expected = np.flatnonzero(quads_jac.min(axis=1) <= 1e-12 * grid.cell_size**2)
        assert np.array_equal(warp.folded_cells, expected)
    assert len(Warp(grid, v).folded_cells) > 0  # the last one folds: both sides of the rule are seen


def test_collapse_areas_from_the_vertex_lattice_are_the_gathered_quads_areas():
    # collapse_reason sums the cells' areas straight from the vertex lattice (the status bar
    # asks it of every drag frame): the same values as the shoelace areas of the gathered quads
    from asapcore.transforms.degenerate import _area, _lattice_areas

    rng = np.random.default_rng(5)
    for nx, ny in ((60, 40), (7, 5), (1, 1)):
        grid = Grid(nx, ny, 10.0)
        for noise in (0.1, 5.0, 30.0):  # smooth, rough, and folding lattices
            v = grid.vertices + rng.normal(0, noise, grid.vertices.shape)
            assert np.array_equal(_lattice_areas(v, nx, ny), _area(v[grid.cells]))
