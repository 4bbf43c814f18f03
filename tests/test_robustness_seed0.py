"""Named regressions from the issue-8 acceptance run (``python -m asapcore.experiments.robustness
--cases 10000 --seed 0``): each case is drawn exactly as the run draws it and solved by a Warper of
its own (``--case INDEX`` reproduces it from the command line)."""
import numpy as np
import pytest

from asapcore import Grid, Warper
from asapcore.experiments.robustness import HOLD_PX, constraint_misses, draw_case, is_consistent, rows_consistent
from asapcore.solve.guards import VISIBLE_PX


def solve_case(index, fold_rule=True):
    sc, cells, beta = draw_case(0, index)
    grid = Grid.for_image(sc.width, sc.height, cells=cells)
    warp = Warper(grid, 1.0, beta, border=sc.border, fold_rule=fold_rule).solve(sc.pairs)
    return sc, grid, warp, constraint_misses(warp, sc.pairs, grid.cell_size)


@pytest.mark.parametrize("index", [
    2381,  # junctions, beta 3.2, 60 cells: 3.2e-5 px after 24 GMRES steps (1.8e-4 in the run); 32 steps hold it
    3919,  # junctions, beta 3e-3, 135 cells: 1.3e-5 px after 24 steps
    5861,  # facade, beta 10, 90 cells: 1.1e-5 px after 24 steps; 46 hold it
])
def test_consistent_case_holds_once_gmres_runs_until_it_stalls(index):
    # near-dependent rows (lines 1-3 px apart, T-junctions): the dense factor is only a
    # preconditioner and is wrong in tens of directions, so a fixed cap of 24 GMRES steps
    # stopped short; the refinement now runs until the rows hold or it stops making progress.
    # The exact solve (fold_rule=False): all three exact warps fold (99, 275, 105 cells) while
    # the rows at HAND_PX do not, so by default the fold rule degrades them (the run counts them
    # as "consistent only through a fold")
    sc, grid, warp, misses = solve_case(index, fold_rule=False)
    assert is_consistent(sc, grid)
    assert warp.conflicts == {}
    assert max(misses.values()) < HOLD_PX, {k: v for k, v in misses.items() if v >= HOLD_PX}
    assert len(warp.folded_cells) > 0
    _, _, ruled, ruled_misses = solve_case(index)
    assert ruled.info["fold_rule"]["acted"] and len(ruled.folded_cells) == 0
    assert set(ruled.conflicts) == {k for k, v in ruled_misses.items() if v > VISIBLE_PX}


def test_case_3023_near_coincident_lines_degrade_instead_of_refusing():
    # two linear lines 0.2 px apart asked to different places (a junction scene at beta 1e-4 on
    # 20 cells): the rows have no exact solution (the oracle's least squares misses by ~1 px), and
    # the exact solve sends the photo 2e3 sizes away.  The retry that counts rows within
    # DEPENDENT_GAP as dependent used to promote those very rows back (they are farther than
    # rounding from the others' span) and raised UnstableSolve; now it shares their misses
    miss, _reach = rows_consistent(*solve_inputs(3023))
    assert miss > VISIBLE_PX  # truly contradictory: a conflict is the right answer
    sc, grid, warp, misses = solve_case(3023, fold_rule=False)
    assert np.all(np.isfinite(warp.vertices))
    assert {4, 7} <= set(warp.conflicts)  # the two near-coincident lines are named
    assert all(misses[k] < VISIBLE_PX for k in misses if k not in warp.conflicts)
    # that least-squares warp folds 64 cells; the fold rule solves the pairs the soft warp
    # misses most softly instead (0 and 3) and holds the rest, the near-coincident lines included
    assert len(warp.folded_cells) > 0
    sc, grid, warp, misses = solve_case(3023)
    assert len(warp.folded_cells) == 0 and warp.info["fold_rule"]["acted"]
    assert set(warp.conflicts) == {k for k, v in misses.items() if v > VISIBLE_PX}


def solve_inputs(index):
    sc, cells, _beta = draw_case(0, index)
    return sc, Grid.for_image(sc.width, sc.height, cells=cells)


def test_the_run_counts_a_refusal_as_a_failure_only_where_an_exact_solution_exists(monkeypatch):
    from asapcore.errors import UnstableSolve
    from asapcore.experiments import robustness

    def refuse(self, pairs, **kwargs):
        raise UnstableSolve("refused for the test", ())

    monkeypatch.setattr(robustness.Warper, "solve", refuse)
    # 3023: no exact grid solution (the oracle's least squares misses by ~1 px)
    counts = robustness.run_group(0, [3023])
    assert (counts["errors"], counts["refused_inconsistent"], counts["inconsistent"]) == (0, 1, 1)
    # 2381: an exact solution exists, so a refusal is a failure, named with its index
    counts = robustness.run_group(0, [2381])
    assert (counts["errors"], counts["refused_inconsistent"]) == (1, 0)
    assert counts["failures"][0][0] == 2381 and "UnstableSolve" in counts["failures"][0][-1]


def test_case_flag_reproduces_one_case_from_the_command_line(capsys):
    from asapcore.experiments.robustness import main

    assert main(["--case", "3023", "--seed", "0"]) == 0  # its conflicts are right: not a failure
    out = capsys.readouterr().out
    assert out.startswith("index=3023 kind='junctions' cells=20 beta=0.0001 border='free'")
    assert "consistent=False" in out and "conflicts={" in out and "error=" not in out
