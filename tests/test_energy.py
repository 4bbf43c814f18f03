"""Energies against independent truths: Fourier structure, nullities, the Appendix, quadrature."""
import numpy as np
import pytest
import scipy.sparse as sp

from asapcore.mesh.assembly import assemble, assemble_grid, real_form
from asapcore.mesh.energy import (
    PRESETS,
    mean_value_alpha,
    mean_value_matrix,
    preset,
    quad_matrices,
    square_matrix,
    triangle_matrices,
)
from asapcore.mesh.grid import Grid

SQUARE = np.array([0, 1, 1 + 1j, 1j])
rng = np.random.default_rng(7)


def energy(S, q):
    return float(np.real(q.conj() @ S @ q))


def test_first_row_matches_errata():
    a, b = 0.3, 0.7
    row = square_matrix(a, b)[0]
    np.testing.assert_allclose(row, [a + b, -a + 1j * b, a - b, -a - 1j * b])


def test_hermitian_circulant_eigenvalues():
    S = square_matrix(0.2, 0.9)
    np.testing.assert_allclose(S, S.conj().T)
    for k in range(4):
        np.testing.assert_allclose(np.roll(np.roll(S, k, 0), k, 1), S)
    np.testing.assert_allclose(sorted(np.linalg.eigvalsh(S)), [0, 0, 4 * 0.2, 4 * 0.9], atol=1e-12)


def test_appendix_matrices_entry_by_entry():
    s_tri = 0.25 * np.array(
        [
            [2, -1 + 1j, 0, -1 - 1j],
            [-1 - 1j, 2, -1 + 1j, 0],
            [0, -1 - 1j, 2, -1 + 1j],
            [-1 + 1j, 0, -1 - 1j, 2],
        ]
    )
    s_bil = (1 / 12) * np.array(
        [
            [4, -1 + 3j, -2, -1 - 3j],
            [-1 - 3j, 4, -1 + 3j, -2],
            [-2, -1 - 3j, 4, -1 + 3j],
            [-1 + 3j, -2, -1 - 3j, 4],
        ]
    )
    np.testing.assert_allclose(square_matrix(0.25, 0.25), s_tri, atol=1e-15)
    np.testing.assert_allclose(square_matrix(1 / 12, 0.25), s_bil, atol=1e-15)
    # the two triangles of the Appendix, summed, are S_tri
    s1 = 0.25 * np.outer(np.array([1j - 1, 1, 0, -1j]), np.array([-1j - 1, 1, 0, 1j]))
    s2 = 0.25 * np.outer(np.array([0, 1j, -1j + 1, -1]), np.array([0, -1j, 1j + 1, -1]))
    np.testing.assert_allclose(s1 + s2, s_tri, atol=1e-15)


def test_presets():
    assert PRESETS["two-triangle"].alpha == 0.25 and PRESETS["two-triangle"].beta == 0.25
    assert PRESETS["bilinear"].alpha == pytest.approx(1 / 12)
    assert (PRESETS["asap"].alpha, PRESETS["asap"].beta) == (1.0, 3.0)
    assert PRESETS["aaap"].alpha == 1.0 and 1e-4 <= PRESETS["aaap"].beta <= 1e-2
    with pytest.raises(ValueError, match="unknown energy preset"):
        preset("nope")


def test_mean_value_alpha_matches_paper():
    # errata: alpha = 0.085516..., rounded by the paper to 62/725; beta = 1/4
    alpha = mean_value_alpha()
    assert alpha == pytest.approx(62 / 725, abs=2e-6)
    assert alpha == pytest.approx(0.0855161, abs=1e-6)
    S = mean_value_matrix()
    np.testing.assert_allclose(S, square_matrix(alpha, 0.25), atol=1e-7)
    # Appendix: diagonal 410/1222, opposite corner -88/535
    assert S[0, 0].real == pytest.approx(410 / 1222, abs=1e-4)
    assert S[0, 2].real == pytest.approx(-88 / 535, abs=1e-4)
    assert preset("mean-value").alpha == pytest.approx(alpha)


def random_quad():
    return rng.normal(size=4) + 1j * rng.normal(size=4)


def test_nullity_claims():
    for _ in range(20):
        x, y, z = rng.normal(size=3) + 1j * rng.normal(size=3)
        para = np.array([x, y, z, x + z - y])
        cross = np.array([x, y, z, -1j * x + 1j * z + y])
        assert energy(square_matrix(1, 0), para) < 1e-12
        assert energy(square_matrix(0, 1), cross) < 1e-12
        # a generic parallelogram is not a crossgram and vice versa
        assert energy(square_matrix(0, 1), para) > 1e-6
        assert energy(square_matrix(1, 0), cross) > 1e-6
        r, t = rng.normal() + 1j * rng.normal(), rng.normal() + 1j * rng.normal()
        assert energy(square_matrix(0.7, 1.3), r * SQUARE + t) < 1e-12
    # oriented crossgrams only: the mirrored Fourier square conj(s), s = (1, i, -1, -i), costs
    # 16 beta (errata); the mirrored unit square (side 1 instead of sqrt 2) costs half that
    s = np.array([1, 1j, -1, -1j])
    assert energy(square_matrix(1.0, 0.5), s) < 1e-12
    assert energy(square_matrix(1.0, 0.5), s.conj()) == pytest.approx(16 * 0.5)
    assert energy(square_matrix(1.0, 0.5), SQUARE.conj()) == pytest.approx(8 * 0.5)


def bilinear_conformal_energy(q, n=40):
    """2 * integral |df/dzbar|^2 of the bilinear map of the unit square onto q (Gauss)."""
    x, w = np.polynomial.legendre.leggauss(n)
    u, wu = (x + 1) / 2, w / 2
    uu, vv = np.meshgrid(u, u, indexing="ij")
    ww = np.outer(wu, wu)
    fu = (1 - vv) * (q[1] - q[0]) + vv * (q[2] - q[3])
    fv = (1 - uu) * (q[3] - q[0]) + uu * (q[2] - q[1])
    dzbar = 0.5 * (fu + 1j * fv)
    return 2 * float(np.sum(ww * np.abs(dzbar) ** 2))


def two_triangle_conformal_energy(q):
    """Same for the two-triangle map: (0, 1, i) and (1, 1+i, i) mapped affinely."""
    total = 0.0
    for (a, b, c) in ((0, 1, 3), (1, 2, 3)):
        s = SQUARE[[a, b, c]]
        t = q[[a, b, c]]
        # affine f(z) = r z + p zbar + const through the three points
        M = np.array([[s[0], s[0].conjugate(), 1], [s[1], s[1].conjugate(), 1], [s[2], s[2].conjugate(), 1]])
        r, p, _ = np.linalg.solve(M, t)
        area = 0.5
        total += 2 * abs(p) ** 2 * area
    return total


def test_conformal_energy_by_quadrature():
    for _ in range(25):
        q = random_quad() * 3
        assert energy(square_matrix(1 / 12, 1 / 4), q) == pytest.approx(bilinear_conformal_energy(q), rel=1e-10)
        assert energy(square_matrix(1 / 4, 1 / 4), q) == pytest.approx(two_triangle_conformal_energy(q), rel=1e-10)
        # and the bilinear map always has the lower energy (it is harmonic)
        assert energy(square_matrix(1 / 12, 1 / 4), q) <= energy(square_matrix(1 / 4, 1 / 4), q) + 1e-12


def test_general_quad_matrix():
    # a square of any size, position and rotation gets the unit-square matrix
    for _ in range(5):
        r, t = rng.normal() + 1j * rng.normal(), rng.normal() + 1j * rng.normal()
        S = quad_matrices((r * SQUARE + t)[None], 0.4, 0.6)[0]
        np.testing.assert_allclose(S, square_matrix(0.4, 0.6), atol=1e-12)
    # a general convex quad: affine copies have zero alpha-energy, similar copies zero energy
    src = np.array([0, 2 + 0.3j, 2.5 + 2j, -0.2 + 1.4j])
    Sa = quad_matrices(src[None], 1.0, 0.0)[0]
    S = quad_matrices(src[None], 1.0, 0.5)[0]
    np.testing.assert_allclose(S, S.conj().T, atol=1e-14)
    for _ in range(5):
        r, p, t = rng.normal(size=3) + 1j * rng.normal(size=3)
        assert energy(Sa, r * src + p * src.conj() + t) < 1e-12
        assert energy(S, r * src + t) < 1e-12
    assert energy(S, src.conj()) > 1e-3


def test_triangle_matrix():
    tri = np.array([[0, 2 + 0.5j, 0.7 + 1.9j]])
    S = triangle_matrices(tri)[0]
    area = 0.5 * np.imag(np.conj(tri[0, 1] - tri[0, 0]) * (tri[0, 2] - tri[0, 0]))
    np.testing.assert_allclose(S, S.conj().T)
    r, t = 1.3 - 0.4j, 2 + 1j
    assert energy(S, r * tri[0] + t) < 1e-12
    # normalisation of section 3.4: a mirrored copy costs 2A
    assert energy(S, tri[0].conj()) == pytest.approx(2 * area)
    # the two triangles of the unit square sum to S_tri
    two = triangle_matrices(np.array([[0, 1, 1j], [1, 1 + 1j, 1j]]))
    L = assemble(np.array([[0, 1, 3], [1, 2, 3]]), two, 4).toarray()
    np.testing.assert_allclose(L, square_matrix(0.25, 0.25), atol=1e-14)
    # an affine map's energy equals the quadrature of 2 |p|^2 A
    q = rng.normal(size=3) + 1j * rng.normal(size=3)
    M = np.c_[tri[0], tri[0].conj(), np.ones(3)]
    _, p, _ = np.linalg.solve(M, q)
    assert energy(S, q) == pytest.approx(2 * abs(p) ** 2 * area)


def null_dim(M, tol=1e-9):
    w = np.linalg.eigvalsh(M)
    return int(np.sum(w < tol * w.max()))


def test_grid_matrix_properties():
    grid = Grid(6, 5, 10.0)
    L = assemble_grid(grid, 1.0, 0.3)
    dense = L.toarray()
    np.testing.assert_allclose(dense, dense.conj().T, atol=1e-14)
    # co-rank 2 for beta > 0 (complex), four in the real form
    assert null_dim(dense) == 2
    assert null_dim(real_form(L).toarray()) == 4
    # beta = 0: co-rank of the order of the number of border vertices
    L0 = assemble_grid(grid, 1.0, 0.0).toarray()
    corank = null_dim(L0)
    assert corank >= len(grid.border_vertices) // 3 and corank > 10
    # imaginary entries only between border vertices
    imag = sp.coo_matrix(L.imag)
    border = set(grid.border_vertices.tolist())
    mask = np.abs(imag.data) > 1e-14
    assert all(i in border and j in border for i, j in zip(imag.row[mask], imag.col[mask]))
    # the undeformed grid has zero energy
    z = grid.vertices[:, 0] + 1j * grid.vertices[:, 1]
    assert abs(z.conj() @ dense @ z) < 1e-9


def test_alpha_equal_beta_gives_grid_adjacency():
    grid = Grid(5, 4, 1.0)
    L = assemble_grid(grid, 0.25, 0.25).toarray()
    ii, jj = np.divmod(np.arange(grid.n_vertices), grid.nx + 1)[::-1]
    for a in range(grid.n_vertices):
        for b in range(grid.n_vertices):
            adjacent = abs(ii[a] - ii[b]) + abs(jj[a] - jj[b]) == 1
            if a != b and not adjacent:
                assert abs(L[a, b]) < 1e-15
            if adjacent:
                assert abs(L[a, b]) > 0.1
    # interior vertices: the combinatorial Laplacian up to the factor (4 on the diagonal, -1)
    interior = [v for v in range(grid.n_vertices) if v not in set(grid.border_vertices.tolist())]
    v = interior[0]
    assert L[v, v].real == pytest.approx(2.0)
    assert L[v, v + 1].real == pytest.approx(-0.5)
    # with alpha != beta the diagonals fill in
    Lb = assemble_grid(grid, 1 / 12, 0.25).toarray()
    assert abs(Lb[v, v + grid.nx + 2]) > 1e-3


def test_real_form_energy_and_symmetry():
    grid = Grid(4, 3, 7.0)
    L = assemble_grid(grid, 1.0, 0.2)
    M = real_form(L)
    h = rng.normal(size=grid.n_vertices) + 1j * rng.normal(size=grid.n_vertices)
    x = np.r_[h.real, h.imag]
    assert x @ (M @ x) == pytest.approx(np.real(h.conj() @ (L @ h)))
    np.testing.assert_allclose(M.toarray(), M.toarray().T, atol=1e-15)
    n = grid.n_vertices
    J = np.block([[np.zeros((n, n)), -np.eye(n)], [np.eye(n), np.zeros((n, n))]])
    np.testing.assert_allclose(M.toarray() @ J, J @ M.toarray(), atol=1e-14)


def test_triangulated_grid_energy_is_the_two_triangle_preset():
    from asapcore.mesh.assembly import assemble_triangles, grid_triangles

    grid = Grid(7, 5, 3.0)
    # either diagonal: S_tri is invariant under the quarter turn of the square (circulant)
    for diagonal in ("TR-BL", "TL-BR"):
        L_tri = assemble_triangles(grid.vertices, grid_triangles(grid, diagonal)).toarray()
        np.testing.assert_allclose(L_tri, assemble_grid(grid, 0.25, 0.25).toarray(), atol=1e-12)


def test_warper_accepts_any_energy_matrix():
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from asapcore import LinePair, Warper
    from asapcore.solve.constraints import check_ids, compile_constraint
    from asapcore.solve.solver import constraint_rows

    # per-cell weights (the paper's "content-aware" suggestion): an energy no preset gives
    grid = Grid(12, 10, 10.0)
    weights = rng.uniform(0.2, 5.0, grid.n_cells)
    L = assemble(grid.cells, weights[:, None, None] * square_matrix(1.0, 1e-2)[None], grid.n_vertices)
    pairs = [
        LinePair(((10.0, 10.0), (100.0, 20.0)), ((15.0, 12.0), (95.0, 30.0)), id=1),
        LinePair(((20.0, 80.0), (90.0, 60.0)), ((22.0, 85.0), (99.0, 70.0)), id=2),
    ]
    warp = Warper(grid, matrix=L).solve(pairs)
    assert warp.max_residual < 1e-6
    M = real_form(L)
    C, d, _ = constraint_rows(grid, [compile_constraint(c, grid.extent, grid.cell_size) for c in check_ids(pairs)])
    x = spla.spsolve(sp.bmat([[M, C.T], [C, None]], format="csc"), np.r_[np.zeros(M.shape[0]), d])
    n = grid.n_vertices
    assert np.abs(warp.vertices - np.stack([x[:n], x[n : 2 * n]], 1)).max() < 1e-6
    uniform = Warper(grid, 1.0, 1e-2).solve(pairs)
    assert np.abs(warp.vertices - uniform.vertices).max() > 0.1  # the weights matter
