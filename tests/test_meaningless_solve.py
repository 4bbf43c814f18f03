"""Issue 8 / issue 12 defect 3: a numerically meaningless solve is never reported as a success.

The reproducer of the evaluation: 16 exact linear lines of the synthetic scene "street B" at
beta 1e-2 sent the non-strict solve's vertices to 1.7e12 px (rows a few 1e-5 of a cell apart
met exactly by a factor with cond 4e15).  Now the solve falls back to counting such rows as
dependent (least-squares share, named in ``conflicts``), and a result that is still
meaningless raises :class:`UnstableSolve` (a ``ConstraintError``) naming the pairs.
"""
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import asapcore.solve.guards as guards
from asapcore import cli
from asapcore.errors import ConstraintError, UnstableSolve
from asapcore.mesh.grid import Grid
from asapcore.solve.constraints import LinePair
from asapcore.solve.solver import VISIBLE_PX, Warper

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def street_b():
    from asapcore.evaluation.cases import scene_case
    from asapcore.evaluation.scene import default_scenes

    scene = next(s for s in default_scenes() if s.name == "street B")
    case = scene_case(scene, 16, np.random.default_rng(2026), 50)
    pairs = [LinePair(tuple(map(tuple, case.segments[i])), tuple(map(tuple, case.carried[i])), kind="linear", id=i)
             for i in range(16)]
    return case.size, pairs


def _inside(warp, size, multiple):
    w, h = size
    v = warp.vertices
    return bool(np.all(np.isfinite(v)) and np.all(v > -multiple * max(w, h)) and np.all(v < (1 + multiple) * max(w, h)))


def test_street_b_sixteen_linear_lines_is_a_real_warp(street_b):
    size, pairs = street_b
    grid = Grid.for_image(*size, cells=60)
    warp = Warper(grid, beta=1e-2).solve(pairs)
    # before: vertices at 1.7e12 px, all 16 pairs "conflicting" by up to 7e7 px, 1273 cells folded
    assert _inside(warp, size, 0.5)
    assert warp.conflicts == {} and max(warp.residuals.values()) < VISIBLE_PX
    assert len(warp.folded_cells) == 0
    # every row is held (rank 646 of 646: the GMRES refinement resolves what A's factor cannot)
    assert max(warp.residuals.values()) < 1e-5
    # an independent path: the soft solve (shifted, differently conditioned factor) tends to
    # the exact one as its precision shrinks (6.7 px apart at 1e-3 px, 0.005 px at 1e-6 px:
    # the rows are near-dependent, so a thousandth of a px of slack moves vertices far)
    soft = Warper(grid, beta=1e-2).solve(pairs, precision=1e-6)
    assert float(np.abs(soft.vertices - warp.vertices).max()) < 0.05


@pytest.mark.parametrize("beta", [1e-2, 1e-3])
def test_noisy_lines_sharing_an_end_share_the_miss_instead_of_folding(beta):
    # two linear lines whose moving ends are 1e-3 px apart, their reference ends (1, -1) px apart:
    # met exactly this stretched the warp 1000x (304 folded cells, vertices at 19,564 px)
    a = LinePair(((100.0, 100.0), (300.0, 130.0)), ((102.0, 101.0), (305.0, 128.0)), kind="linear", id="a")
    b = LinePair(((100.001, 100.0), (120.0, 400.0)), ((103.0, 100.0), (118.0, 405.0)), kind="linear", id="b")
    warp = Warper(Grid.for_image(800, 600, cells=60), beta=beta).solve([a, b])
    assert len(warp.folded_cells) == 0 and _inside(warp, (800, 600), 0.1)
    # least squares splits the (1, -1) px disagreement of the one shared point: 0.5 px per coordinate each
    assert set(warp.conflicts) == {"a", "b"}
    assert warp.conflicts["a"] == pytest.approx(0.5, abs=2e-3)
    assert warp.conflicts["b"] == pytest.approx(0.5, abs=2e-3)
    with pytest.raises(Exception) as err:
        Warper(Grid.for_image(800, 600, cells=60), beta=beta).solve([a, b], strict=True)
    assert set(err.value.ids) == {"a", "b"}


def test_lines_a_tenth_of_a_pixel_apart_are_still_met_exactly():
    # 0.1 px is 7.5e-3 of a cell: beyond the dependent gap, the rows are independent and held
    a = LinePair(((100.0, 100.0), (300.0, 130.0)), ((102.0, 101.0), (305.0, 128.0)), kind="linear", id="a")
    b = LinePair(((100.1, 100.0), (120.0, 400.0)), ((103.0, 100.0), (118.0, 405.0)), kind="linear", id="b")
    grid = Grid.for_image(800, 600, cells=60)
    exact = Warper(grid, beta=1e-2, fold_rule=False).solve([a, b])
    assert exact.conflicts == {} and max(exact.residuals.values()) < 1e-4
    # held exactly, the ends 0.1 px apart asked 1 px apart fold 75 cells while the rows at the
    # hand's precision fold none: the fold rule solves one of them softly (named), holds the other
    assert len(exact.folded_cells) > 0
    warp = Warper(grid, beta=1e-2).solve([a, b])
    assert len(warp.folded_cells) == 0 and warp.info["fold_rule"]["acted"]
    assert len(warp.conflicts) == 1 and 0.3 < max(warp.conflicts.values()) < 2.0
    assert min(warp.residuals.values()) < 1e-5


def test_a_still_meaningless_result_raises_naming_the_pairs(street_b, monkeypatch):
    # street B now solves exactly (every row held to 2e-8 px), so a meaningless result is made
    # by the extent rule: any vertex 0.01 photo sizes out counts as "sent away"; after its
    # retries the solve must raise, naming the near-dependent pairs
    monkeypatch.setattr(guards, "MAX_EXTENT", 0.01)
    size, pairs = street_b
    for strict in (False, True):
        with pytest.raises(UnstableSolve) as err:
            Warper(Grid.for_image(*size, cells=60), beta=1e-2).solve(pairs, strict=strict)
        assert isinstance(err.value, ConstraintError)
        msg = str(err.value)
        assert "\n" not in msg and "photo sizes away" in msg and err.value.ids
        assert all(i in range(16) for i in err.value.ids)
        assert msg.split("constraints ")[1].startswith(str(err.value.ids[0]))


def test_the_cli_says_so_and_exits_2(tmp_path, monkeypatch):
    for f in (ROOT / "resources" / "demo").iterdir():
        shutil.copy(f, tmp_path / f.name)
    session = json.loads((tmp_path / "demo.rephoto.json").read_text())
    session["method"]["beta"] = 1e-2
    session["lines"] += [
        {"id": 50, "kind": "linear", "moving": [[100.0, 100.0], [300.0, 130.0]],
         "reference": [[102.0, 101.0], [305.0, 128.0]], "enabled": True},
        {"id": 51, "kind": "linear", "moving": [[100.00001, 100.0], [120.0, 400.0]],
         "reference": [[103.0, 100.0], [118.0, 405.0]], "enabled": True},
    ]
    bad = tmp_path / "near.rephoto.json"
    bad.write_text(json.dumps(session))
    monkeypatch.setattr(guards, "DEPENDENT_GAP", 1e-12)  # no fallback: the exact solve is garbage
    monkeypatch.setattr(guards, "MAX_EXTENT", 100.0)  # its vertices reach ~1,300 photo sizes: keep a margin
    out = tmp_path / "out.png"
    err = io.StringIO()
    code = cli.main(["warp", str(bad), "-o", str(out)], io.StringIO(), err, io.StringIO(""))
    assert code == 2 and not out.exists()
    lines = err.getvalue().strip().splitlines()
    assert len(lines) == 1 and "50" in lines[0] and "51" in lines[0] and "too close to each other" in lines[0]
    # with the fallback the same session warps, the two pairs named as contradicting
    monkeypatch.undo()
    err = io.StringIO()
    code = cli.main(["warp", str(bad), "-o", str(out), "--preview"], io.StringIO(), err, io.StringIO(""))
    assert code == 0 and out.exists() and "contradict" in err.getvalue()

