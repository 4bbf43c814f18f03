"""Engine robustness (issue 8): the issue's smallest refused cases, contradictions that degrade,
no collapse, and property tests over generated consistent scenes."""
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from asapcore import ConstraintConflict, Grid, LinePair, PointPair, Warper
from asapcore.experiments.robustness import HOLD_PX, apply_homography, consistent_scene, constraint_misses, is_consistent
from asapcore.solve.fold_rule import HAND_PX
from asapcore.solve.guards import VISIBLE_PX

# --- the issue's smallest refused cases, now solved --------------------------------------------

ISSUE_PAIRS = [
    LinePair(((612.8333333333334, 299.33428643898645), (599.5, 26.166666666666668)),
             ((612.3680162739377, 298.4954718589482), (582.3944118422153, 3.0425135827230165)), id=4),
    LinePair(((602.8333333333334, 94.45857160974661), (612.8333333333334, 299.33428643898645)),
             ((589.7437817585419, 75.48602261051647), (612.3680162739377, 298.4954718589482)), id=5),
    LinePair(((614.7471571421001, 295.3124688674365), (604.0741471426301, 106.91040732689765)),
             ((613.9753194824254, 293.98969312139997), (591.7013531519755, 88.7850880221923)), id=6),
]


@pytest.mark.parametrize("beta", [1e-4, 1e-3, 3.0, 10.0])
def test_issue_three_pairs_sharing_a_vertex_solve_exactly(beta):
    grid = Grid.for_image(800, 600, cells=60)
    warp = Warper(grid, 1.0, beta).solve(ISSUE_PAIRS, strict=True)
    assert warp.conflicts == {}
    misses = constraint_misses(warp, ISSUE_PAIRS, grid.cell_size)
    assert max(misses.values()) < HOLD_PX
    # the shared vertex lands where both lines say
    np.testing.assert_allclose(warp(np.array([ISSUE_PAIRS[0].moving[0]]))[0], ISSUE_PAIRS[0].reference[0], atol=HOLD_PX)


@pytest.mark.parametrize("border", ["fixed", "sliding"])
def test_issue_corner_point_on_a_held_border_mapped_to_itself(border):
    grid = Grid.for_image(800, 600, cells=60)
    corner = tuple(grid.vertices[0])
    pairs = [PointPair(corner, corner, id="c")] + ISSUE_PAIRS
    warp = Warper(grid, border=border).solve(pairs, strict=True)
    assert warp.conflicts == {} and max(constraint_misses(warp, pairs, grid.cell_size).values()) < HOLD_PX


@pytest.mark.parametrize("border", ["fixed", "sliding"])
@pytest.mark.parametrize("kind", ["flexible", "linear"])
def test_issue_top_border_line_mapped_to_itself(border, kind):
    grid = Grid.for_image(800, 600, cells=60)
    x0, y0, x1, _ = grid.extent
    top = LinePair(((x0, y0), (x1, y0)), ((x0, y0), (x1, y0)), kind=kind, id="top")
    pairs = [top] + ISSUE_PAIRS
    warp = Warper(grid, border=border).solve(pairs, strict=True)
    assert warp.conflicts == {} and max(constraint_misses(warp, pairs, grid.cell_size).values()) < HOLD_PX


# --- contradictions degrade -----------------------------------------------------------------


def test_same_point_sent_to_two_places_gives_the_midpoint_and_names_both():
    # 60 cells, as in the issue: on 40 cells these three lines crowd one cell's coordinates and
    # have no exact solution (the oracle's least squares misses by 1.3e-4 px, and so does the solver)
    grid = Grid.for_image(800, 600, cells=60)
    p = (400.0, 300.0)
    pairs = ISSUE_PAIRS + [PointPair(p, (410.0, 300.0), id="a"), PointPair(p, (400.0, 320.0), id="b")]
    warp = Warper(grid).solve(pairs)
    assert set(warp.conflicts) == {"a", "b"}
    half = 10.0  # a miss is per row (px along x or y): the y rows disagree by 20 px
    assert warp.conflicts["a"] == pytest.approx(half, rel=1e-6) and warp.conflicts["b"] == pytest.approx(half, rel=1e-6)
    np.testing.assert_allclose(warp(np.array([p]))[0], (405.0, 310.0), atol=1e-5)
    assert np.all(np.isfinite(warp.vertices)) and len(warp.folded_cells) == 0
    for pid in (4, 5, 6):  # the consistent part still holds exactly
        assert warp.residuals[pid] < HOLD_PX
    with pytest.raises(ConstraintConflict) as err:
        Warper(grid).solve(pairs, strict=True)
    assert set(err.value.ids) == {"a", "b"}


def test_common_vertex_pulled_apart_names_the_two_lines():
    grid = Grid.for_image(800, 600, cells=40)
    a = LinePair(((200.0, 200.0), (500.0, 220.0)), ((205.0, 210.0), (495.0, 230.0)), id="a")
    b = LinePair(((200.0, 200.0), (230.0, 480.0)), ((209.0, 207.0), (240.0, 470.0)), id="b")  # vertex 5 px off
    warp = Warper(grid).solve([a, b])
    assert set(warp.conflicts) == {"a", "b"}
    assert warp.conflicts["a"] == pytest.approx(2.0, rel=1e-6)  # rows x and y: 4 and 3 px apart, halved
    assert len(warp.folded_cells) == 0


# --- no collapse ----------------------------------------------------------------------------


def keystone_verticals(lean=40.0):
    return [
        LinePair(((150.0, 550.0), (150.0 + lean, 50.0)), kind="vertical", id="left"),
        LinePair(((650.0, 550.0), (650.0 - lean, 50.0)), kind="vertical", id="right"),
        LinePair(((400.0, 560.0), (400.5, 40.0)), kind="vertical", id="middle"),
    ]


def polygon_area(quads):
    x, y = quads[..., 0], quads[..., 1]
    return float(0.5 * np.abs(np.sum(x * np.roll(y, -1, 1) - np.roll(x, -1, 1) * y, axis=1)).sum())


@pytest.mark.parametrize("beta", [1e-4, 1e-3, 1.0])
def test_converging_verticals_with_a_free_border_keep_the_photo(beta):
    grid = Grid.for_image(800, 600, cells=40)
    pairs = keystone_verticals()
    warp = Warper(grid, 1.0, beta).solve(pairs)
    assert warp.info["scale_held"]
    for p in pairs:
        a, b = warp(np.array(p.moving))
        tilt = math.degrees(math.atan2(abs(b[0] - a[0]), abs(b[1] - a[1])))
        assert tilt < 0.01
    ratio = polygon_area(warp.quads) / polygon_area(grid.vertices[grid.cells])
    assert 0.5 < ratio < 2.0
    assert len(warp.folded_cells) == 0
    # the rule only acts where scale is open: one vertical line is met by a rotation
    one = Warper(grid, 1.0, beta).solve(pairs[:1])
    assert not one.info["scale_held"] and one.energy < 1e-6


# --- property tests over generated consistent scenes --------------------------------------------


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    seed=st.integers(0, 2**32 - 1),
    kind=st.sampled_from(["box", "facade", "junctions", "border"]),
    cells=st.integers(10, 60),
    log_beta=st.floats(-4, 1),  # the issue's beta 1e-4..10
)
def test_consistent_scenes_solve_exactly(seed, kind, cells, log_beta):
    rng = np.random.default_rng(seed)
    sc = consistent_scene(rng, kind)
    grid = Grid.for_image(sc.width, sc.height, cells=cells)
    warp = Warper(grid, 1.0, 10**log_beta, border=sc.border).solve(sc.pairs)
    misses = constraint_misses(warp, sc.pairs, grid.cell_size)
    worst = max(misses.values())
    rule = warp.info.get("fold_rule")
    if rule is not None and rule["acted"]:
        # consistent only through a fold (the exact warp folds, the rows at HAND_PX do not):
        # degraded like a contradiction, and the rule keeps its promise
        check_fold_rule_result(warp, misses)
        return
    if rule is not None:  # the soft warp folds too: the energy's folds, the exact warp stands
        assert rule["folded_soft"] != 0 and len(warp.folded_cells) == rule["folded_before"]
    if warp.conflicts or worst > HOLD_PX:
        # only a scene with no exact grid solution within the photo may miss or be reported
        # as a conflict (the oracle decides)
        if is_consistent(sc, grid):
            assert warp.conflicts == {} and worst < HOLD_PX, (dict(warp.conflicts), worst)


def check_fold_rule_result(warp, misses):
    """The fold rule's promise: nothing folds, ``conflicts`` names exactly the pairs left visibly
    inexact (measured on the warp), and every pair it did not solve softly holds to HOLD_PX."""
    rule = warp.info["fold_rule"]
    assert len(warp.folded_cells) == 0 and rule["folded_after"] == 0 and rule["folded_before"] > 0
    assert np.all(np.isfinite(warp.vertices))
    assert set(warp.conflicts) == {i for i, v in misses.items() if v > VISIBLE_PX}
    assert all(miss > VISIBLE_PX for miss in warp.conflicts.values())
    kept = set(misses) - set(rule["softened"])
    assert all(misses[i] < HOLD_PX for i in kept), {i: misses[i] for i in kept if misses[i] >= HOLD_PX}


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["box", "facade", "junctions", "border"]),
       cells=st.integers(10, 60), log_beta=st.floats(-4, 1))
def test_scenes_consistent_only_through_a_fold_are_degraded_to_a_fold_free_warp(seed, kind, cells, log_beta):
    # the category by its definition: the exact warp folds and the rows at HAND_PX do not
    sc = consistent_scene(np.random.default_rng(seed), kind)
    grid = Grid.for_image(sc.width, sc.height, cells=cells)
    warper = Warper(grid, 1.0, 10**log_beta, border=sc.border, fold_rule=False)
    exact = warper.solve(sc.pairs)
    if exact.conflicts or not len(exact.folded_cells) or len(warper.solve(sc.pairs, precision=HAND_PX).folded_cells):
        return  # not in the category (a contradiction, fold-free, or the energy's folds)
    warp = Warper(grid, 1.0, 10**log_beta, border=sc.border).solve(sc.pairs)
    assert warp.info["fold_rule"]["acted"]
    check_fold_rule_result(warp, constraint_misses(warp, sc.pairs, grid.cell_size))


def test_regression_junctions_seed_17496508_holds_to_the_issues_bound():
    # rows near-dependent (the exact solution moves vertices 503 px): plain iterative refinement
    # with the dense factor contracted by 0.98 a step and stalled at 6e-3 px; GMRES holds it.
    # (The exact solve: its warp folds 27 cells, so by default the fold rule degrades it.)
    sc = consistent_scene(np.random.default_rng(17496508), "junctions")
    grid = Grid.for_image(sc.width, sc.height, cells=29)
    warp = Warper(grid, 1.0, 1.0, border=sc.border, fold_rule=False).solve(sc.pairs)
    assert is_consistent(sc, grid)
    assert warp.conflicts == {}
    assert max(constraint_misses(warp, sc.pairs, grid.cell_size).values()) < HOLD_PX


def test_a_consistent_scene_on_a_201_cell_grid():
    rng = np.random.default_rng(2)
    sc = consistent_scene(rng, "junctions")
    grid = Grid.for_image(sc.width, sc.height, cells=201)
    warp = Warper(grid, 1.0, 1e-3, border=sc.border).solve(sc.pairs)
    assert warp.conflicts == {}
    assert max(constraint_misses(warp, sc.pairs, grid.cell_size).values()) < HOLD_PX


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), cells=st.sampled_from([30, 45, 60]), shift=st.floats(0.5, 30.0),
       at=st.integers(0, 2))
def test_contradictory_points_degrade_with_the_right_ids(seed, cells, shift, at):
    rng = np.random.default_rng(seed)
    grid = Grid.for_image(800, 600, cells=cells)
    base = Warper(grid).solve(ISSUE_PAIRS[:2])  # consistent on every one of these grids
    assert base.conflicts == {}
    # the same moving point sent to two places, somewhere on the photo or on a line's vertex
    p = tuple(rng.uniform((100, 100), (700, 500))) if at == 0 else ISSUE_PAIRS[0].moving[at - 1]
    q = tuple(np.add(base(np.array([p]))[0], rng.normal(0, 3, 2)))
    bad = [PointPair(p, q, id="x"), PointPair(p, tuple(np.add(q, (shift, 0.0))), id="y")]
    warp = Warper(grid).solve(ISSUE_PAIRS[:2] + bad)
    assert set(warp.conflicts) >= {"x", "y"}
    if at == 0:  # two rows on that point: each misses by half (on a vertex the line's row joins in)
        assert warp.conflicts["x"] == pytest.approx(shift / 2, rel=1e-4)
    assert warp.residuals[ISSUE_PAIRS[1].id] < HOLD_PX or at
    assert np.all(np.isfinite(warp.vertices))


# --- on-line: the segment lands on the reference line, its ends slide ---------------------------


def test_on_line_segment_lands_on_the_line_with_ends_free():
    grid = Grid.for_image(800, 600, cells=40)
    anchors = ISSUE_PAIRS[:2] + [
        LinePair(((100.0, 500.0), (300.0, 520.0)), ((110.0, 505.0), (305.0, 530.0)), id="a"),
    ]
    # a roof line whose ends are hidden: its reference segment is shorter and shifted along it
    moving = ((200.0, 150.0), (500.0, 170.0))
    ref = ((260.0, 160.0), (380.0, 168.0))
    on = LinePair(moving, ref, kind="on-line", id="roof")
    warp = Warper(grid).solve(anchors + [on], strict=True)
    assert constraint_misses(warp, [on], grid.cell_size)["roof"] < HOLD_PX  # every sample on the line
    img = warp(np.array(moving))
    ra, rb = np.array(ref)
    # the ends were not pulled onto the reference ends (flexible would): they slid
    assert np.hypot(*(img[0] - ra)) > 5.0 and np.hypot(*(img[-1] - rb)) > 5.0
    flexible = Warper(grid).solve(anchors + [LinePair(moving, ref, id="roof")])
    assert np.hypot(*(flexible(np.array([moving[0]]))[0] - ra)) < HOLD_PX


@pytest.mark.parametrize("border", ["free", "fixed"])
def test_a_single_on_line_segment_does_not_shrink_to_a_point(border):
    grid = Grid.for_image(800, 600, cells=30)
    moving = ((200.0, 300.0), (600.0, 320.0))
    on = LinePair(moving, ((250.0, 330.0), (300.0, 335.0)), kind="on-line", id="l")
    warp = Warper(grid, border=border).solve([on])
    a, b = warp(np.array(moving))
    ratio = np.hypot(*(b - a)) / np.hypot(*np.subtract(moving[1], moving[0]))
    assert 0.5 < ratio < 2.0
    assert warp.max_residual < HOLD_PX and len(warp.folded_cells) == 0


# --- a drag decides dependent rows as the plain solve does (on the rows' Gram matrix) ---------------


def test_a_drag_frame_decides_dependent_rows_like_the_plain_solve():
    # a facade at beta 1e-4 on 20 cells, one linear line's moving end dragged with its reference end
    # following the true map.  The drag kept the other rows' factor with A's rank rule, which
    # called rows dependent that the Gram matrix keeps: its frames named pairs 4 and 23 as
    # conflicting (0.14-0.23 px) and sent vertices 1.8e4-2.9e4 px from the plain solve's warp,
    # which meets every row.  Now the drag's factor is built on the Gram rank's rows, and a
    # dependent row the drag's Schur complement finds must be one the Gram rank finds too
    rng = np.random.default_rng(18)
    sc = consistent_scene(rng, "facade")
    grid = Grid.for_image(sc.width, sc.height, cells=20)
    warper = Warper(grid, 1.0, 1e-4, border=sc.border, fold_rule=False)
    warper.drag_min_rows = 0
    pairs = list(sc.pairs)
    k = int(rng.integers(len(pairs)))
    base = pairs[k]
    assert base.kind == "linear" and base.id == 22
    warper.solve(pairs)
    dragged = 0
    for e in range(1, 6):
        a, b = base.moving
        b2 = (b[0] + 0.5 * e, b[1] + 0.3 * e)
        ref_b = tuple(apply_homography(sc.H, np.array([b2]))[0])
        pairs[k] = LinePair((a, b2), (base.reference[0], ref_b), kind=base.kind, id=base.id)
        warp = warper.solve(pairs)
        dragged += warper._drag is not None
        plain = Warper(grid, 1.0, 1e-4, border=sc.border, fold_rule=False).solve(pairs)
        assert warp.conflicts == {} == plain.conflicts
        assert max(constraint_misses(warp, pairs, grid.cell_size).values()) < HOLD_PX
        assert float(np.abs(warp.vertices - plain.vertices).max()) < 1.0  # (was 1.8e4 px)
    assert dragged >= 3  # the frames took the drag's path
