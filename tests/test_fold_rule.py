"""The fold rule (issue 8): a hard constraint set is held exactly unless exactness folds the photo.

asapcore/solve/fold_rule.py, docs/architecture.md ("The fold rule").  The noisy facades' acceptance
is in tests/test_out_of_reach.py; the property over generated scenes in tests/test_robustness.py.
"""
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from asapcore import Grid, LinePair, Warper, cli
from asapcore.experiments.robustness import HOLD_PX, constraint_misses, noisy_facade
from asapcore.solve import fold_rule
from asapcore.solve.fold_rule import HAND_PX, degrade, held_against_folding, softening_order
from asapcore.transforms.grid_warp import Warp

ROOT = Path(__file__).resolve().parents[1]


# --- the search, on warps made by hand -------------------------------------------------------------


def _warp(grid, folded: bool, residuals: dict, energy: float = 1.0) -> Warp:
    v = grid.vertices.copy()
    if folded:  # one vertex pushed across its cell's diagonal: that cell (and its neighbours) fold
        v[grid.nx + 2] += 2.5 * grid.cell_size
    return Warp(grid, v, energy=energy, residuals=residuals)


def test_the_search_softens_the_fewest_pairs_the_soft_warp_misses_most():
    grid = Grid(6, 6, 10.0)
    misses = {"a": 0.2, "b": 3.0, "c": 0.01, "d": 1.5, "e": 0.7}
    assert softening_order(_warp(grid, False, misses)) == ["b", "d", "e", "a", "c"]
    asked = []

    def solve(soft_ids):
        asked.append(soft_ids)
        # folds until both of the two pairs the soft warp misses most are soft
        return _warp(grid, not {"b", "d"} <= soft_ids, dict(misses))

    exact = _warp(grid, True, dict.fromkeys(misses, 0.0))
    out = degrade(exact, solve)
    assert asked[0] == frozenset(misses)  # the soft warp first
    assert out.warp is not None and set(out.softened) == {"b", "d"} and len(out.warp.folded_cells) == 0
    assert out.folded_before == len(exact.folded_cells) > 0 and out.solves == len(asked) <= 4
    assert out.info()["acted"] and out.info()["folded_after"] == 0


def test_when_the_soft_warp_folds_too_the_exact_warp_stands():
    grid = Grid(6, 6, 10.0)
    exact = _warp(grid, True, {"a": 0.0, "b": 0.0})
    out = degrade(exact, lambda soft_ids: _warp(grid, True, {"a": 0.5, "b": 0.1}))
    assert out.warp is None and out.solves == 1 and out.folded_soft > 0 and not out.info()["acted"]


def test_a_fold_free_mixed_warp_that_costs_much_more_energy_than_the_soft_one_is_not_taken():
    grid = Grid(6, 6, 10.0)
    misses = {"a": 2.0, "b": 1.0}

    def solve(soft_ids):
        # holding "b" exactly folds nothing but triples the energy of the soft warp
        return _warp(grid, False, dict(misses), energy=1.0 if len(soft_ids) == 2 else 3.0)

    out = degrade(_warp(grid, True, dict.fromkeys(misses, 0.0)), solve)
    assert fold_rule.ENERGY_FACTOR == 2.0
    assert set(out.softened) == {"a", "b"}  # the soft warp: the mixed one cost 3x


# --- on the Warper ------------------------------------------------------------------------------


def test_a_fold_free_exact_solve_is_untouched():
    sc = noisy_facade(np.random.default_rng(0), noise=0.0)  # the facade without hand noise
    grid = Grid.for_image(sc.width, sc.height, cells=30)
    warp = Warper(grid, beta=1e-2).solve(sc.pairs)
    exact = Warper(grid, beta=1e-2, fold_rule=False).solve(sc.pairs)
    assert len(exact.folded_cells) == 0 and "fold_rule" not in warp.info
    assert np.array_equal(warp.vertices, exact.vertices) and warp.conflicts == {}


def test_the_energys_own_folds_keep_the_exact_warp():
    # lines mirrored left-right: every warp that meets them, exactly or at a hand's precision,
    # is orientation-reversing and folds; the rule leaves the exact minimiser as it is
    grid = Grid.for_image(400, 300, cells=20)
    pairs = [LinePair(((100.0, 50.0 + 40 * k), (300.0, 60.0 + 40 * k)), ((300.0, 50.0 + 40 * k), (100.0, 60.0 + 40 * k)),
                      id=k) for k in range(5)]
    warp = Warper(grid, beta=1e-2).solve(pairs)
    exact = Warper(grid, beta=1e-2, fold_rule=False).solve(pairs)
    assert len(exact.folded_cells) > 0
    rule = warp.info["fold_rule"]
    assert not rule["acted"] and rule["folded_soft"] > 0 and rule["solves"] == 1
    assert np.array_equal(warp.vertices, exact.vertices) and warp.conflicts == {}
    assert not held_against_folding(warp)


def test_a_drag_is_not_disturbed_by_the_rule():
    # a drag through states whose exact warp folds: every frame equals a fresh Warper's answer,
    # and the frames after a folding one still take the drag's fast path
    sc = noisy_facade(np.random.default_rng(1))  # (its exact solves need no reach rule, which ends a drag)
    grid = Grid.for_image(sc.width, sc.height, cells=30)
    warper = Warper(grid, beta=1e-2)
    warper.drag_min_rows = 0
    pairs = list(sc.pairs)
    k = 3
    base = pairs[k]
    acted = 0
    for step in range(6):
        (ax, ay), b = base.reference
        pairs[k] = LinePair(base.moving, ((ax + 0.7 * step, ay - 0.4 * step), b), id=base.id)
        warp = warper.solve(pairs)
        fresh = Warper(grid, beta=1e-2).solve(pairs)
        np.testing.assert_allclose(warp.vertices, fresh.vertices, atol=1e-6)
        assert dict(warp.conflicts).keys() == dict(fresh.conflicts).keys()
        acted += bool((warp.info.get("fold_rule") or {}).get("acted"))
        assert len(warp.folded_cells) == 0
        if step >= 2:
            assert warper._drag is not None  # the drag's kept factor survived the rule's solves
    assert acted >= 1


def test_mixed_solves_hold_the_pairs_they_do_not_soften_exactly():
    sc = noisy_facade(np.random.default_rng(1))
    grid = Grid.for_image(sc.width, sc.height, cells=60)
    warper = Warper(grid, beta=1e-2)
    soft_ids = frozenset(p.id for p in sc.pairs[:5])
    warper._fold_pass = True  # the rule's own entry point: one mixed solve
    try:
        mixed = warper._solve(list(sc.pairs), False, HAND_PX**2, soft_ids)
    finally:
        warper._fold_pass = False
    misses = constraint_misses(mixed, sc.pairs, grid.cell_size)
    assert all(misses[p.id] < HOLD_PX for p in sc.pairs[5:])
    assert max(misses[i] for i in soft_ids) > 0.01  # soft: they give way


# --- the CLI's one line ---------------------------------------------------------------------------


def _noisy_session(tmp_path: Path) -> Path:
    for f in (ROOT / "resources" / "demo").iterdir():
        shutil.copy(f, tmp_path / f.name)
    session = json.loads((tmp_path / "demo.rephoto.json").read_text())
    sc = noisy_facade(np.random.default_rng(2), width=788, height=522)
    session["lines"] = [{"id": int(p.id) + 1, "kind": p.kind, "moving": [list(p.moving[0]), list(p.moving[1])],
                         "reference": [list(p.reference[0]), list(p.reference[1])], "enabled": True} for p in sc.pairs]
    session["method"]["beta"] = 1e-2
    path = tmp_path / "noisy.rephoto.json"
    path.write_text(json.dumps(session))
    return path


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main([str(a) for a in argv], out, err, io.StringIO(""))
    return code, out.getvalue(), err.getvalue()


def test_the_cli_says_pairs_are_held_to_avoid_folding_and_strict_exits_2(tmp_path):
    path = _noisy_session(tmp_path)
    out = tmp_path / "out.png"
    code, _, err = run("warp", path, "-o", out, "--preview")
    assert code == 0 and out.exists(), err
    lines = [line for line in err.splitlines() if "fold" in line]
    assert len(lines) == 1 and "would fold the photo" in lines[0] and "contradict" not in lines[0]
    assert " px)" in lines[0]
    strict = tmp_path / "strict.png"
    code, _, err = run("warp", path, "-o", strict, "--strict")
    assert code == 2 and not strict.exists() and "--strict" in err and len(err.strip().splitlines()) == 1
    code, text, _ = run("info", path)
    assert code == 0 and "conflicts" in text


def test_the_status_bar_sentence_says_held_to_avoid_folding():
    pytest.importorskip("PySide6")
    from types import SimpleNamespace

    from app.qt.statusbar import problem_text

    sc = noisy_facade(np.random.default_rng(0))
    grid = Grid.for_image(sc.width, sc.height, cells=60)
    warp = Warper(grid, beta=1e-2).solve(sc.pairs)
    assert held_against_folding(warp)
    text = problem_text(SimpleNamespace(ok=True, warp=warp))
    worst = max(warp.conflicts, key=warp.conflicts.__getitem__)
    assert text.startswith(f"Pairs {worst}") and "to avoid folding the photo" in text and "contradict" not in text
