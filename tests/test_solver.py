"""The prefactored solver against a plain KKT solve, closed forms, and bad input."""
import math

import numpy as np
import pytest

from asapcore import ConstraintConflict, ConstraintError, Grid, LinePair, PointPair, Warper
from asapcore.solve.constraints import check_ids, compile_constraint
from asapcore.solve.kkt import kkt_solve
from asapcore.solve.solver import constraint_rows


def random_lines(rng, size, count, kinds=("flexible",), jitter=8.0):
    out = []
    for k in range(count):
        a = rng.uniform(0.1 * size, 0.9 * size, 2)
        b = rng.uniform(0.1 * size, 0.9 * size, 2)
        if np.hypot(*(b - a)) < 0.15 * size:
            b = a + np.array([0.3 * size, 0.1 * size])
            b = np.clip(b, 0, size - 1)
        kind = kinds[k % len(kinds)]
        ref = None if kind in ("vertical", "horizontal") else (a + rng.normal(0, jitter, 2), b + rng.normal(0, jitter, 2))
        out.append(LinePair(moving=(a, b), reference=ref, kind=kind, id=k))
    return out


def residual_check(grid, pairs, vertices, spc=1.0):
    compiled = [compile_constraint(c, grid.extent, grid.cell_size, spc) for c in check_ids(pairs)]
    C, d, _ = constraint_rows(grid, compiled)
    x = np.r_[vertices[:, 0], vertices[:, 1]]
    return float(np.abs(C @ x - d).max())


@pytest.mark.parametrize("cells,border", [(10, "free"), (30, "free"), (30, "fixed"), (30, "sliding"), (60, "free")])
def test_matches_plain_kkt(cells, border):
    rng = np.random.default_rng(cells)
    grid = Grid(cells, cells, 10.0)
    size = cells * 10
    pairs = random_lines(rng, size, 5) + [PointPair((0.5 * size, 0.3 * size), (0.52 * size, 0.31 * size), id="p")]
    # the paper's exact minimiser (fold_rule=False): at 60 cells it folds, and the fold rule
    # (issue 8) would solve a pair softly instead
    warper = Warper(grid, 1.0, 1e-3, border=border, fold_rule=False)
    warp = warper.solve(pairs)
    truth = kkt_solve(grid, pairs, 1.0, 1e-3, border)
    assert np.abs(warp.vertices - truth).max() < 1e-5
    assert residual_check(grid, pairs, warp.vertices) < 1e-5
    assert warp.max_residual < 1e-5


@pytest.mark.slow
def test_matches_plain_kkt_121():
    rng = np.random.default_rng(121)
    grid = Grid(120, 120, 5.0)
    pairs = random_lines(rng, 600, 10, kinds=("flexible", "flexible", "linear"))
    for beta in (1e-4, 3.0):
        warp = Warper(grid, 1.0, beta).solve(pairs)
        truth = kkt_solve(grid, pairs, 1.0, beta)
        assert np.abs(warp.vertices - truth).max() < 1e-5
        assert warp.max_residual < 1e-5


def similarity(points, r=complex(0.9, 0.25), t=complex(12, -7)):
    z = points[..., 0] + 1j * points[..., 1]
    w = r * z + t
    return np.stack([w.real, w.imag], axis=-1)


def affine(points, A=np.array([[1.1, 0.2], [-0.05, 0.85]]), t=np.array([5.0, -3.0])):
    return points @ A.T + t


@pytest.mark.parametrize("beta", [1e-4, 1e-3, 1e-2, 0.25, 1.0, 3.0, 30.0])
def test_similarity_constraints_are_reproduced_exactly(beta):
    grid = Grid(20, 15, 10.0)
    rng = np.random.default_rng(3)
    pairs = []
    for k in range(4):
        a, b = rng.uniform(10, 140, 2), rng.uniform(10, 140, 2)
        pairs.append(LinePair((a, b), tuple(similarity(np.array([a, b]))), kind=("flexible", "linear")[k % 2], id=k))
    warp = Warper(grid, 1.0, beta).solve(pairs)
    assert np.abs(warp.vertices - similarity(grid.vertices)).max() < 1e-6
    assert warp.energy < 1e-8


def test_affine_constraints_approach_affine_as_beta_shrinks():
    # flexible lines on a grid-aligned square and one across it, all consistent with an affine
    # map; inside the square AAAP tends to that map linearly in beta (outside it the warp is
    # free, and parallelogram-only energies leave spacing along the lines open, so we look inside)
    grid = Grid(24, 24, 10.0)
    corners = np.array([[19.5, 19.5], [219.5, 19.5], [219.5, 219.5], [19.5, 219.5]])
    pairs = []
    for k in range(4):
        a, b = corners[k], corners[(k + 1) % 4]
        pairs.append(LinePair((a, b), tuple(affine(np.array([a, b]))), id=k))
    mid = np.array([[59.5, 119.5], [179.5, 129.5]])
    pairs.append(LinePair(tuple(mid), tuple(affine(mid)), id=9))
    inside = np.all((grid.vertices >= 19) & (grid.vertices <= 220), axis=1)
    errors = []
    for beta in (1.0, 1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6):
        warp = Warper(grid, 1.0, beta).solve(pairs)
        assert warp.max_residual < 1e-6
        errors.append(np.abs(warp.vertices - affine(grid.vertices))[inside].max())
    assert all(e2 < e1 for e1, e2 in zip(errors, errors[1:])), errors
    assert errors[-2] < 0.2 * errors[-3] and errors[-1] < 0.2 * errors[-2]
    assert errors[-1] < 0.01  # px on a 240 px grid
    # ASAP (beta = 1) is far from the affine map: a conformal map cannot shear
    assert errors[0] > 5.0


def test_no_constraints_gives_identity_and_one_point_a_least_motion_similarity():
    grid = Grid(12, 9, 10.0)
    warper = Warper(grid)
    warp = warper.solve([])
    assert np.abs(warp.vertices - grid.vertices).max() < 1e-12
    p, q = np.array([30.0, 20.0]), np.array([41.0, 26.0])
    warp = warper.solve([PointPair(p, q, id="a")])
    assert np.abs(warp(p[None])[0] - q).max() < 1e-9
    assert warp.energy < 1e-9
    # closed form: among similarities z -> q + r (z - p), the one moving the vertices least
    z = grid.vertices[:, 0] + 1j * grid.vertices[:, 1]
    zp, zq = complex(*p), complex(*q)
    d = z - zp
    r = np.vdot(d, z - zq) / np.vdot(d, d)
    expect = zq + r * d
    assert np.abs(warp.vertices[:, 0] + 1j * warp.vertices[:, 1] - expect).max() < 1e-8


def test_line_kinds_do_what_they_say():
    grid = Grid(20, 20, 10.0)
    base = [
        LinePair(((20.0, 20.0), (180.0, 20.0)), ((25.0, 30.0), (170.0, 15.0)), id="top"),
        LinePair(((20.0, 180.0), (180.0, 180.0)), ((15.0, 185.0), (190.0, 180.0)), id="bottom"),
    ]
    vertical = LinePair(((60.0, 30.0), (75.0, 170.0)), kind="vertical", id="v")
    horizontal = LinePair(((40.0, 100.0), (160.0, 90.0)), kind="horizontal", id="h")
    angled = LinePair(((100.0, 40.0), (150.0, 70.0)), kind="angle", angle=30.0, id="a")
    warp = Warper(grid).solve(base + [vertical, horizontal, angled])
    assert warp.max_residual < 1e-6
    for pair, check in ((vertical, 0), (horizontal, 1)):
        t = np.linspace(0, 1, 40)[:, None]
        pts = np.array(pair.moving[0]) * (1 - t) + np.array(pair.moving[1]) * t
        img = warp(pts)
        # the sampled points line up exactly; in between, bilinear cells stay within a fraction of a px
        assert np.ptp(img[[0, -1], check]) < 1e-6
        assert np.ptp(img[:, check]) < 0.5
    a, b = warp(np.array(angled.moving))
    ang = math.degrees(math.atan2(-(b[1] - a[1]), b[0] - a[0]))
    assert ang == pytest.approx(30.0, abs=1e-6)
    # flexible: the endpoints are pinned, samples on the reference line
    top = warp(np.array(base[0].moving))
    np.testing.assert_allclose(top, np.array(base[0].reference), atol=1e-6)


def test_border_conditions():
    grid = Grid(16, 12, 10.0)
    pairs = [LinePair(((40.0, 40.0), (120.0, 60.0)), ((45.0, 50.0), (110.0, 55.0)), id=1)]
    fixed = Warper(grid, border="fixed").solve(pairs)
    b = grid.border_vertices
    assert np.abs(fixed.vertices[b] - grid.vertices[b]).max() < 1e-12
    sliding = Warper(grid, border="sliding").solve(pairs)
    v, g = sliding.vertices, grid.vertices
    left = np.flatnonzero(np.isclose(g[:, 0], g[:, 0].min()))
    top = np.flatnonzero(np.isclose(g[:, 1], g[:, 1].min()))
    assert np.abs(v[left, 0] - g[left, 0]).max() < 1e-12
    assert np.abs(v[top, 1] - g[top, 1]).max() < 1e-12
    assert np.abs(v[left, 1] - g[left, 1]).max() > 1e-3  # they do slide
    assert sliding.max_residual < 1e-6 and fixed.max_residual < 1e-6


def test_reference_side_edit_needs_no_new_solves_and_is_exact():
    rng = np.random.default_rng(5)
    grid = Grid(40, 40, 10.0)
    pairs = random_lines(rng, 400, 6)
    warper = Warper(grid, fold_rule=False)  # the exact minimiser is compared (its warp folds)
    warper.solve(pairs)
    edited = list(pairs)
    p = edited[2]
    edited[2] = LinePair(p.moving, (p.reference[0], (p.reference[1][0] + 7, p.reference[1][1] - 4)), id=p.id)
    warp = warper.solve(edited)
    assert warper.last_stats["new_vertices"] == 0
    assert warper.last_stats["fresh_blocks"] == 0
    assert np.abs(warp.vertices - kkt_solve(grid, edited)).max() < 1e-5
    # a moving-side drag only adds the vertices its new samples touch
    q = edited[3]
    edited[3] = LinePair((q.moving[0], (q.moving[1][0] + 2.0, q.moving[1][1] + 1.0)), q.reference, id=q.id)
    warp = warper.solve(edited)
    assert warper.last_stats["new_vertices"] <= 12
    assert warper.last_stats["fresh_blocks"] == len(edited)
    assert np.abs(warp.vertices - kkt_solve(grid, edited)).max() < 1e-5
    # and a fresh warper agrees
    assert np.abs(Warper(grid, fold_rule=False).solve(edited).vertices - warp.vertices).max() < 1e-7


def test_shared_endpoint_is_fine_but_two_places_for_one_point_is_a_conflict():
    grid = Grid(20, 20, 10.0)
    a = LinePair(((30.0, 30.0), (150.0, 40.0)), ((35.0, 35.0), (140.0, 50.0)), id="a")
    b = LinePair(((30.0, 30.0), (40.0, 160.0)), ((35.0, 35.0), (50.0, 150.0)), id="b")  # snapped common vertex
    warp = Warper(grid).solve([a, b])
    assert warp.max_residual < 1e-6 and warp.conflicts == {}
    bad = LinePair(((30.0, 30.0), (40.0, 160.0)), ((38.0, 35.0), (50.0, 150.0)), id="b")
    with pytest.raises(ConstraintConflict) as err:
        Warper(grid).solve([a, bad], strict=True)
    assert set(err.value.ids) == {"a", "b"}
    assert "a" in str(err.value) and "b" in str(err.value)
    # not strict: the common vertex lands half way (least squares), both named with their miss
    warp = Warper(grid).solve([a, bad])
    assert set(warp.conflicts) == {"a", "b"}
    assert warp.conflicts["a"] == pytest.approx(1.5, abs=1e-6) and warp.conflicts["b"] == pytest.approx(1.5, abs=1e-6)
    np.testing.assert_allclose(warp(np.array([[30.0, 30.0]])), [[36.5, 35.0]], atol=1e-6)
    assert len(warp.folded_cells) == 0
    p1 = PointPair((77.0, 66.0), (80.0, 60.0), id=1)
    p2 = PointPair((77.0, 66.0), (90.0, 60.0), id=2)
    with pytest.raises(ConstraintConflict) as err:
        Warper(grid).solve([p1, p2, a], strict=True)
    assert set(err.value.ids) == {1, 2}
    # the rule changed from "the first row wins, the other misses by 10 px" to least squares:
    # each of the two misses by half the disagreement
    assert err.value.residual == pytest.approx(5.0, rel=1e-6)
    warp = Warper(grid).solve([p1, p2, a])
    assert set(warp.conflicts) == {1, 2} and warp.residuals["a"] < 1e-5
    np.testing.assert_allclose(warp(np.array([[77.0, 66.0]])), [[85.0, 60.0]], atol=1e-6)


def test_more_rows_than_unknowns_is_reported():
    grid = Grid(1, 1, 10.0)  # 8 unknowns
    rng = np.random.default_rng(2)
    pts = [PointPair(rng.uniform(0, 9, 2), rng.uniform(0, 9, 2), id=k) for k in range(5)]  # 10 rows
    with pytest.raises(ConstraintConflict) as err:
        Warper(grid).solve(pts, strict=True)
    assert len(err.value.ids) >= 2
    warp = Warper(grid).solve(pts)
    assert len(warp.conflicts) >= 2 and np.all(np.isfinite(warp.vertices))


def test_fixed_border_conflict_names_the_constraint():
    grid = Grid(10, 10, 10.0)
    corner = grid.vertices[0]
    with pytest.raises(ConstraintConflict, match="border") as err:
        Warper(grid, border="fixed").solve([PointPair(corner, corner + 5, id="c")], strict=True)
    assert err.value.ids == ("c",)
    warp = Warper(grid, border="fixed").solve([PointPair(corner, corner + 5, id="c")])
    assert warp.conflicts == {"c": pytest.approx(5.0)}
    np.testing.assert_allclose(warp.vertices, grid.vertices)


def test_bad_input_is_refused_with_the_id():
    grid = Grid(10, 10, 10.0)
    w = Warper(grid)
    with pytest.raises(ConstraintError, match="constraint 4: the moving segment has zero length"):
        w.solve([LinePair(((5.0, 5.0), (5.0, 5.0)), ((1.0, 1.0), (9.0, 9.0)), id=4)])
    with pytest.raises(ConstraintError, match="constraint 5: the reference segment has zero length"):
        w.solve([LinePair(((5.0, 5.0), (50.0, 5.0)), ((1.0, 1.0), (1.0, 1.0)), id=5)])
    with pytest.raises(ConstraintError, match="constraint 6: the moving segment lies entirely outside"):
        w.solve([LinePair(((500.0, 5.0), (600.0, 5.0)), ((1.0, 1.0), (9.0, 9.0)), id=6)])
    with pytest.raises(ConstraintError, match="constraint 7: .*not finite"):
        LinePair(((np.nan, 5.0), (50.0, 5.0)), ((1.0, 1.0), (9.0, 9.0)), id=7)
    with pytest.raises(ConstraintError, match="constraint 8: .*not finite"):
        PointPair((1.0, np.inf), (2.0, 2.0), id=8)
    with pytest.raises(ConstraintError, match="unknown kind"):
        LinePair(((5.0, 5.0), (50.0, 5.0)), ((1.0, 1.0), (9.0, 9.0)), kind="curvy", id=9)
    with pytest.raises(ConstraintError, match="share the id"):
        w.solve([PointPair((5, 5), (6, 6), id=1), PointPair((50, 50), (60, 60), id=1)])
    with pytest.raises(ValueError, match="beta must be positive"):
        Warper(grid, beta=0.0)


def test_partly_outside_segment_is_clipped():
    grid = Grid(10, 10, 10.0)  # covers [-0.5, 99.5]
    pair = LinePair(((-50.0, 50.0), (50.0, 50.0)), ((-50.0, 60.0), (50.0, 60.0)), kind="linear", id=1)
    warp = Warper(grid).solve([pair, PointPair((80.0, 20.0), (80.0, 30.0), id=2)])
    assert warp.max_residual < 1e-6
    # the clipped start maps where the linear correspondence puts it: (x, 50) -> (x, 60)
    x0 = grid.extent[0]
    np.testing.assert_allclose(warp(np.array([[x0, 50.0], [50.0, 50.0]])), [[x0, 60.0], [50.0, 60.0]], atol=1e-6)


def test_disabled_pairs_are_ignored():
    grid = Grid(10, 10, 10.0)
    on = PointPair((50.0, 50.0), (55.0, 52.0), id=1)
    off = PointPair((20.0, 20.0), (90.0, 90.0), id=2, enabled=False)
    a = Warper(grid).solve([on, off])
    b = Warper(grid).solve([on])
    np.testing.assert_allclose(a.vertices, b.vertices)
    assert 2 not in a.residuals


def test_drags_reuse_the_factor_and_stay_exact():
    rng = np.random.default_rng(9)
    grid = Grid(40, 40, 10.0)
    pairs = random_lines(rng, 400, 8)
    # two lines sharing a snapped endpoint: dependent rows, inside and outside the dragged line
    a = LinePair(((50.0, 50.0), (200.0, 60.0)), ((55.0, 52.0), (195.0, 70.0)), id="a")
    b = LinePair(((50.0, 50.0), (70.0, 250.0)), ((55.0, 52.0), (80.0, 240.0)), id="b")
    pairs += [a, b]
    warper = Warper(grid)
    warper.drag_min_rows = 1
    warper.solve(pairs)
    for side in ("reference", "moving", "reference"):
        for _step in range(4):
            p = pairs[-1]
            if side == "reference":
                pairs[-1] = LinePair(p.moving, (p.reference[0], (p.reference[1][0] + 3, p.reference[1][1] + 1)), id=p.id)
            else:
                pairs[-1] = LinePair((p.moving[0], (p.moving[1][0] + 2, p.moving[1][1] - 3)), p.reference, id=p.id)
            warp = warper.solve(pairs)
            assert warp.max_residual < 1e-5
            fresh = Warper(grid).solve(pairs)
            assert np.abs(warp.vertices - fresh.vertices).max() < 1e-6
        assert warper._drag is not None and warper._drag.k == (len(pairs) - 1,)
    # the dragged line's shared endpoint pulled away from its partner is a conflict, named
    p = pairs[-1]
    pairs[-1] = LinePair(p.moving, ((60.0, 52.0), p.reference[1]), id=p.id)
    with pytest.raises(ConstraintConflict) as err:
        warper.solve(pairs, strict=True)
    assert set(err.value.ids) == {"a", "b"}
    assert set(warper.solve(pairs).conflicts) == {"a", "b"}


@pytest.mark.parametrize("precision", [None, 1.0])
def test_an_endpoint_shared_by_two_lines_drags_both_and_keeps_the_others_factor(precision):
    # the canvas moves every endpoint under the pointer: a junction's drag edits two constraints
    # at once on every frame; the factor of all the other rows is kept for them too, and every
    # frame is the fresh solve's warp
    rng = np.random.default_rng(12)
    grid = Grid(40, 40, 10.0)
    pairs = random_lines(rng, 400, 8)
    a = LinePair(((50.0, 50.0), (200.0, 60.0)), ((55.0, 52.0), (195.0, 70.0)), id="a")
    b = LinePair(((50.0, 50.0), (70.0, 250.0)), ((55.0, 52.0), (80.0, 240.0)), id="b")
    pairs += [a, b]
    warper = Warper(grid, precision=precision)
    warper.drag_min_rows = 1
    warper.solve(pairs)
    dragged = []
    for side in ("reference", "moving"):
        for step in range(1, 6):
            moved = []
            for p in pairs[-2:]:  # the shared end (index 0 of both) moves, as the carried endpoint does
                if side == "reference":
                    end = (55.0 + 2 * step, 52.0 + 1.5 * step)
                    moved.append(LinePair(p.moving, (end, p.reference[1]), id=p.id))
                else:
                    end = (50.0 - 1.5 * step, 50.0 + step)
                    moved.append(LinePair((end, p.moving[1]), p.reference, id=p.id))
            pairs[-2:] = moved
            warp = warper.solve(pairs)
            dragged.append(warp.info["dragged"])
            fresh = Warper(grid, precision=precision).solve(pairs)
            assert np.abs(warp.vertices - fresh.vertices).max() < 1e-6
            if precision is None:
                assert warp.max_residual < 1e-5
    # the first frame factors plainly (no set of rows changed before it); every later one, on
    # either side, keeps the other eight lines' factor, though the two lines' shared samples are
    # dependent on each other (the Gram rank says which row is dropped, and S is factored on the
    # others)
    assert dragged == [0] + [2] * 9
    # then one of them alone: a new drag, of one constraint
    p = pairs[-1]
    for step in range(1, 3):
        pairs[-1] = LinePair(p.moving, (p.reference[0], (p.reference[1][0] + 3 * step, p.reference[1][1])), id=p.id)
        warp = warper.solve(pairs)
        assert np.abs(warp.vertices - Warper(grid, precision=precision).solve(pairs).vertices).max() < 1e-6
        assert warp.info["dragged"] == (0 if step == 1 else 1)


def test_a_line_along_a_fixed_border_names_the_border():
    grid = Grid(10, 10, 10.0)
    # a linear line just inside the top border, asked to move down: its samples' rows lean on
    # border coordinates that the fixed border holds
    pair = LinePair(((5.0, 0.5), (90.0, 0.5)), ((5.0, 8.0), (90.0, 8.0)), kind="linear", id=9)
    with pytest.raises(ConstraintConflict, match="border") as err:
        Warper(grid, border="fixed", samples_per_cell=4).solve([pair], strict=True)
    assert err.value.ids == (9,)


@pytest.mark.parametrize("border", ["free", "fixed", "sliding"])
def test_reported_energy_is_the_quadratic_form(border):
    from asapcore.mesh.assembly import grid_energy

    rng = np.random.default_rng(4)
    grid = Grid(20, 20, 10.0)
    pairs = random_lines(rng, 200, 5)
    for beta in (1e-3, 3.0):
        warp = Warper(grid, 1.0, beta, border=border).solve(pairs)
        assert warp.energy == pytest.approx(grid_energy(grid, warp.vertices, 1.0, beta), rel=1e-7)


def test_results_do_not_depend_on_the_green_function_cache():
    rng = np.random.default_rng(3)
    grid = Grid(40, 40, 10.0)
    pairs = random_lines(rng, 400, 6)
    small = Warper(grid)
    small.max_cached_vertices = 60  # forces Gamma to be rebuilt on every new geometry
    small.solve(pairs)
    for step in range(3):
        p = pairs[step]
        pairs[step] = LinePair((p.moving[0], (p.moving[1][0] + 30, p.moving[1][1] + 20)), p.reference, id=p.id)
        got = small.solve(pairs)
        assert np.abs(got.vertices - Warper(grid).solve(pairs).vertices).max() < 1e-7
    assert small._greens.epoch >= 2
