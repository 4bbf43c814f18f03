"""Issue 8 item 5: rows no photo-scale warp can hold exactly are given up (the reach rule).

An exact solve that needs a vertex moved beyond the photo's diagonal, and whose rows' minimum-norm
solution does too, gives up the directions out of reach: their rows are shared in least squares
and named in ``conflicts`` (asapcore/solve/reach.py, docs/architecture.md).  A scene the tests'
oracle calls consistent has an exact solution within the diagonal, so the rule never touches it.
"""
import math

import numpy as np
import pytest
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from asapcore import ConstraintConflict, Grid, LinePair, PointPair, Warper
from asapcore.experiments.robustness import (
    HOLD_PX,
    consistent_scene,
    constraint_misses,
    held_out_error,
    is_consistent,
    noisy_facade,
)
from asapcore.solve.constraints import check_ids, compile_constraint
from asapcore.solve.fold_rule import HAND_PX
from asapcore.solve.guards import VISIBLE_PX
from asapcore.solve.reach import unreachable_rows
from asapcore.solve.rows import constraint_rows, fixed_dofs

# three lines sharing a vertex near the right edge (the smallest case; consistent)
ANCHORS = [
    LinePair(((612.8333333333334, 299.33428643898645), (599.5, 26.166666666666668)),
             ((612.3680162739377, 298.4954718589482), (582.3944118422153, 3.0425135827230165)), id=4),
    LinePair(((602.8333333333334, 94.45857160974661), (612.8333333333334, 299.33428643898645)),
             ((589.7437817585419, 75.48602261051647), (612.3680162739377, 298.4954718589482)), id=5),
    LinePair(((614.7471571421001, 295.3124688674365), (604.0741471426301, 106.91040732689765)),
             ((613.9753194824254, 293.98969312139997), (591.7013531519755, 88.7850880221923)), id=6),
]


def free_rows(grid, pairs, border="free"):
    """The scene's rows on the coordinates its border leaves free, and what they ask (px)."""
    compiled = [compile_constraint(c, grid.extent, grid.cell_size, 1.0) for c in check_ids(pairs)]
    C, d, _ = constraint_rows(grid, compiled)
    n = grid.n_vertices
    g = np.r_[grid.vertices[:, 0], grid.vertices[:, 1]]
    free = np.ones(2 * n, bool)
    free[fixed_dofs(grid, border)] = False
    C = C.tocsr()
    return C[:, np.flatnonzero(free)], d - C @ g


# --- the rule itself, against a closed form ----------------------------------------------------


@pytest.mark.parametrize("e", [1e-3, 1e-5])
def test_two_nearly_equal_rows_reach_q_over_e(e):
    # rows x0 = 0 and x0 + e x1 = q: the only (so the least) solution is (0, q / e)
    C = sp.csr_matrix(np.array([[1.0, 0.0], [1.0, e]]))
    r = np.array([0.0, 1.0])
    found = unreachable_rows(C, r, 2.0 / e)
    assert len(found.rows) == 0 and found.before == pytest.approx(1.0 / e, rel=1e-6)
    found = unreachable_rows(C, r, 0.5 / e)
    assert len(found.rows) == 1  # one direction given up: one row
    # what is left is the rows' common direction, asked 0.5 each: x = (0.5, 0.5 e)
    assert found.after == pytest.approx(0.5, rel=1e-3)


def test_rows_within_reach_and_dependent_rows_are_left_alone():
    C = sp.csr_matrix(np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]))
    # the third row is the sum of the others (dependent: the solver's rank rule shares it)
    found = unreachable_rows(C, np.array([3.0, 4.0, 9.0]), 10.0)
    assert len(found.rows) == 0 and found.before <= 10.0


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["box", "facade", "junctions", "border"]),
       cells=st.integers(10, 60))
def test_the_rule_never_gives_up_rows_of_a_scene_the_oracle_calls_consistent(seed, kind, cells):
    sc = consistent_scene(np.random.default_rng(seed), kind)
    grid = Grid.for_image(sc.width, sc.height, cells=cells)
    if not is_consistent(sc, grid):
        return  # no exact solution within the photo's size: the rule may act
    C, r = free_rows(grid, sc.pairs, sc.border)
    found = unreachable_rows(C, r, math.hypot(*np.subtract(grid.extent[2:], grid.extent[:2])))
    assert len(found.rows) == 0


# --- contradictory scenes whose rows are a hair apart: finite, fold-free, the right ids -----------


@pytest.mark.parametrize("beta", [1e-2, 1e-3])
def test_two_points_a_hair_apart_sent_to_two_places_share_the_miss(beta):
    grid = Grid.for_image(800, 600, cells=60)
    p, q = (400.0, 300.0), (400.001, 300.0)  # one point to the warp (7.5e-5 of a cell apart)
    pairs = ANCHORS + [PointPair(p, (410.0, 300.0), id="a"), PointPair(q, (400.0, 320.0), id="b")]
    warp = Warper(grid, beta=beta).solve(pairs)
    # before the rule: met exactly, 212 (beta 1e-2) to 764 (1e-3) folded cells
    assert warp.info["given_up"] == 2
    assert set(warp.conflicts) == {"a", "b"}
    # least squares: the y rows are 20 px apart, each misses by 10 px; the point lands between
    assert warp.conflicts["a"] == pytest.approx(10.0, rel=1e-4) and warp.conflicts["b"] == pytest.approx(10.0, rel=1e-4)
    np.testing.assert_allclose(warp(np.array([p]))[0], (405.0, 310.0), atol=1e-3)
    assert np.all(np.isfinite(warp.vertices)) and len(warp.folded_cells) == 0
    for pid in (4, 5, 6):  # the consistent part still holds exactly (200 px away)
        assert warp.residuals[pid] < HOLD_PX
    with pytest.raises(ConstraintConflict) as err:
        Warper(grid, beta=beta).solve(pairs, strict=True)
    assert set(err.value.ids) == {"a", "b"}


@pytest.mark.parametrize("beta", [1e-2, 1e-3])
def test_a_common_vertex_snapped_a_hair_off_and_pulled_apart_names_the_two_lines(beta):
    grid = Grid.for_image(800, 600, cells=40)
    a = LinePair(((200.0, 200.0), (500.0, 220.0)), ((205.0, 210.0), (495.0, 230.0)), id="a")
    b = LinePair(((200.001, 200.0), (230.0, 480.0)), ((209.0, 207.0), (240.0, 470.0)), id="b")  # 5 px off
    warp = Warper(grid, beta=beta).solve([a, b])
    # (met exactly this is meaningless, beyond 1,000 photo sizes: the near-dependent retry shares it)
    assert set(warp.conflicts) == {"a", "b"}
    # rows x and y 4 and 3 px apart: each line misses by half of the larger
    assert warp.conflicts["a"] == pytest.approx(2.0, rel=1e-3) and warp.conflicts["b"] == pytest.approx(2.0, rel=1e-3)
    assert np.all(np.isfinite(warp.vertices)) and len(warp.folded_cells) == 0


@pytest.mark.parametrize("seed", [0, 4])
@pytest.mark.parametrize("beta", [1e-2, 1e-3])
def test_a_consistent_facade_with_one_noisy_shared_end_names_only_that_pair(seed, beta):
    sc = consistent_scene(np.random.default_rng(seed), "facade")
    grid = Grid.for_image(sc.width, sc.height, cells=60)
    assert is_consistent(sc, grid)
    alone = Warper(grid, beta=beta).solve(sc.pairs)
    assert alone.conflicts == {} and len(alone.folded_cells) == 0
    # in the corner, clear of the facade: two ends 1e-3 px apart asked (1, -1) px apart
    a = LinePair(((20.0, 20.0), (110.0, 30.0)), ((22.0, 21.0), (115.0, 28.0)), kind="linear", id="a")
    b = LinePair(((20.001, 20.0), (25.0, 60.0)), ((23.0, 20.0), (23.0, 65.0)), kind="linear", id="b")
    warp = Warper(grid, beta=beta).solve(list(sc.pairs) + [a, b])
    assert set(warp.conflicts) == {"a", "b"}
    assert warp.conflicts["a"] == pytest.approx(0.5, abs=2e-3) and warp.conflicts["b"] == pytest.approx(0.5, abs=2e-3)
    assert max(constraint_misses(warp, sc.pairs, grid.cell_size).values()) < HOLD_PX  # the facade: exact
    assert np.all(np.isfinite(warp.vertices)) and len(warp.folded_cells) == 0


# --- noisy facades ---------------------------------------------------------------------------------


@pytest.mark.parametrize("seed, before", [(3, 280.7), (6, 244.1), (7, 170.4)])
def test_noisy_facades_out_of_reach_come_back_within_the_photo(seed, before):
    # the reach rule on its own (fold_rule=False: the fold rule acts after it, see below).
    # 1 px of hand noise on every distinct endpoint; these three need 1,116-16,060 px of motion
    # (minimum-norm) to be met exactly, and the exact warp strays `before` px (RMS, held-out)
    sc = noisy_facade(np.random.default_rng(seed))
    grid = Grid.for_image(sc.width, sc.height, cells=60)
    warp = Warper(grid, beta=1e-2, fold_rule=False).solve(sc.pairs)
    assert warp.info["given_up"] >= 1 and warp.conflicts
    assert all(miss > 0.01 for miss in warp.conflicts.values())
    assert np.all(np.isfinite(warp.vertices))
    assert float(np.abs(warp.vertices - grid.vertices).max()) < math.hypot(sc.width, sc.height)
    assert held_out_error(warp, sc) < before / 5  # measured: 33.0, 23.6, 20.7 px
    assert len(warp.folded_cells) > 0  # still folded (128-201 cells): the fold rule's part


@pytest.mark.parametrize("beta", [1e-2, 1e-3])
@pytest.mark.parametrize("seed", range(4))
def test_noisy_facades_are_fold_free_within_1_5x_of_the_soft_solve(seed, beta):
    # the fold rule (asapcore/solve/fold_rule.py): the exact warp folds 90-808 cells, the rows at
    # the hand's precision (HAND_PX) fold none, so the fewest pairs are solved softly and the
    # rest held exactly (measured held-out / soft: 0.99-1.02 at beta 1e-2, 1.02-1.05 at 1e-3)
    sc = noisy_facade(np.random.default_rng(seed))
    grid = Grid.for_image(sc.width, sc.height, cells=60)
    exact = Warper(grid, beta=beta, fold_rule=False).solve(sc.pairs)
    assert len(exact.folded_cells) > 50  # what the rule is for
    warper = Warper(grid, beta=beta)
    warp, soft = warper.solve(sc.pairs), warper.solve(sc.pairs, precision=HAND_PX)
    assert len(soft.folded_cells) == 0
    rule = warp.info["fold_rule"]
    assert rule["acted"] and rule["folded_before"] == len(exact.folded_cells) and rule["folded_after"] == 0
    assert np.all(np.isfinite(warp.vertices)) and len(warp.folded_cells) == 0
    assert held_out_error(warp, sc) <= 1.5 * held_out_error(soft, sc)
    # the right ids: exactly the pairs left visibly inexact, measured on the warp itself
    misses = constraint_misses(warp, sc.pairs, grid.cell_size)
    assert warp.conflicts and set(warp.conflicts) == {i for i, v in misses.items() if v > VISIBLE_PX}
    assert set(warp.conflicts) <= set(rule["softened"])
    for pid, miss in warp.conflicts.items():  # a row's miss is along x or y, an end's miss a distance
        assert miss * (1 - 1e-9) <= misses[pid] <= math.sqrt(2) * miss * (1 + 1e-9)
    # ... and every pair it did not soften is held exactly: the consistent part is met
    assert len(rule["softened"]) < len(sc.pairs)
    for pid in set(misses) - set(rule["softened"]):
        assert misses[pid] < HOLD_PX, (pid, misses[pid])
    with pytest.raises(ConstraintConflict) as err:
        Warper(grid, beta=beta).solve(sc.pairs, strict=True)
    if not exact.conflicts:  # (else the reach rule's contradiction is what strict reports)
        assert set(err.value.ids) == set(warp.conflicts) and "folding the photo" in str(err.value)
