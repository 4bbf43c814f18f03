"""The registry's ``auto`` method (issue 10): the per-session choice by leave-one-line-out.

Independent truths: a known homography on a planar pair, and a rendered 3-D scene with
parallax whose held-out points come from the scene geometry, not from any warp.
"""
import numpy as np
import pytest

from asapcore import LinePair, methods
from asapcore.evaluation import cases, lines, scene
from asapcore.methods import auto
from asapcore.methods.transform import apply_homography

H = np.array([[1.05, 0.08, 12.0], [-0.04, 0.97, -9.0], [2.0e-4, -1.5e-4, 1.0]])
SIZE = (640, 480)


def _planar_pairs():
    seg = np.array([[[60, 50], [300, 70]], [[350, 40], [600, 90]], [[40, 120], [80, 420]],
                    [[590, 130], [560, 440]], [[120, 440], [500, 420]], [[200, 200], [420, 260]],
                    [[300, 300], [380, 120]], [[100, 300], [250, 390]]], dtype=float)
    dst = apply_homography(H, seg.reshape(-1, 2)).reshape(seg.shape)
    return [LinePair(tuple(map(tuple, m)), tuple(map(tuple, r)), id=k + 1) for k, (m, r) in enumerate(zip(seg, dst))]


def test_auto_is_registered_and_listed():
    assert "auto" in methods.names()
    assert {p.name for p in methods.spec("auto").params} == {"beta", "cells", "samples_per_cell"}


def test_auto_picks_and_reproduces_the_homography_on_a_plane():
    t = methods.solve("auto", SIZE, _planar_pairs())
    report = t.info["auto"]
    assert report["choice"] == "homography" and report["reason"] == "leave-one-line-out"
    assert report["loo_rms_px"]["homography"] < 0.01  # exact lines: any 7 predict the 8th (bilinear sampling rows: ~0.004 px)
    assert set(report["loo_rms_px"]) == {"homography", "aaap-h soft 4 px", "aaap-h soft 1 px", "aaap soft 1 px"}
    p = np.random.default_rng(1).uniform([20, 20], [620, 460], size=(300, 2))
    assert np.abs(t(p) - apply_homography(H, p)).max() < 1e-6
    assert t.method == "auto"


def _street():
    sc = scene.default_scenes(400, 300)[2]  # street C: the facades' depths differ most
    case = cases.scene_case(sc, 8, np.random.default_rng(0), heldout=200)
    return case, lines.make_pairs(case.segments, case.carried)


def test_auto_bends_on_parallax_and_beats_the_homography_on_held_out_points():
    case, pairs = _street()
    t = methods.solve("auto", case.size, pairs)
    report = t.info["auto"]
    assert report["method"] != "homography"
    h = methods.solve("homography", case.size, pairs)

    def rms(tr):
        return float(np.sqrt(np.mean(np.sum((tr(case.heldout_src) - case.heldout_dst) ** 2, axis=1))))

    assert rms(t) < 0.8 * rms(h)
    # the transform is the chosen candidate's own solve
    name, params = report["method"], report["params"]
    same = methods.solve(name, case.size, pairs, **params)
    assert np.abs(same(case.heldout_src) - t(case.heldout_src)).max() < 1e-9


def test_auto_is_deterministic_and_keeps_a_given_choice():
    case, pairs = _street()
    prepared = methods.prepare("auto", case.size)
    a, b = prepared.solve(pairs), methods.prepare("auto", case.size).solve(pairs)
    assert a.info["auto"]["choice"] == b.info["auto"]["choice"]
    assert a.info["auto"]["loo_rms_px"] == b.info["auto"]["loo_rms_px"]
    assert np.array_equal(a(case.heldout_src), b(case.heldout_src))
    kept = prepared.solve(pairs, choice=0)  # during a drag: no choosing, the kept candidate
    assert kept.info["auto"]["choice"] == "homography" and kept.info["auto"]["loo_rms_px"] == {}
    assert kept.info["auto"]["reason"].startswith("kept")


def test_a_kept_choice_judges_contradictions_without_the_fold_rule(monkeypatch):
    # a drag frame keeps the choice; its exact judge of contradictions (disagreements) leaves
    # the fold rule (4-6 more solves) to the settled solve, as the engine's own drag frames do
    from asapcore import Warper

    asked = []
    solve = Warper.solve

    def spy(self, constraints, **kw):
        asked.append(kw.get("fold_rule"))
        return solve(self, constraints, **kw)

    monkeypatch.setattr(Warper, "solve", spy)
    prepared = methods.prepare("auto", SIZE)
    pairs = _planar_pairs()
    settled = prepared.solve(pairs)
    judged_settled = asked[-1]
    kept = prepared.solve(pairs, choice=settled.info["auto"]["index"])
    assert judged_settled is None and asked[-1] is False
    assert set(kept.conflicts) == set(settled.conflicts)  # consistent lines: nothing named either way


def test_auto_with_few_lines_takes_soft_aaap_h():
    pairs = _planar_pairs()[:4]
    t = methods.solve("auto", SIZE, pairs)
    assert t.info["auto"]["choice"] == "aaap-h soft 4 px" and t.info["auto"]["reason"].startswith("fewer")
    ref = methods.solve("aaap-h", SIZE, pairs, precision=4.0)
    p = np.array([[100.0, 100.0], [500.0, 400.0]])
    assert np.abs(ref(p) - t(p)).max() < 1e-9


def test_the_evaluation_uses_the_registry_choice():
    from asapcore.evaluation import methods as ev

    case, pairs = _street()
    choice, scores = ev.loo_choice(case.size, pairs)
    t = methods.solve("auto", case.size, pairs)
    assert auto.candidate_label(choice) == t.info["auto"]["choice"]
    assert pytest.approx(list(scores.values())) == list(t.info["auto"]["loo_rms_px"].values())


def test_auto_names_the_pairs_that_contradict_with_their_miss():
    """Soft lines absorb a contradiction: auto still names the pairs (the exact AAAP's verdict)
    with their miss in the warp it shows; consistent lines name none."""
    pairs = _planar_pairs()
    t = methods.solve("auto", SIZE, pairs)
    assert dict(t.conflicts) == {}
    # the first line again, asked to land 12 px lower: it and line 1 cannot both hold
    first = pairs[0]
    clash = LinePair(first.moving, tuple((x, y + 12.0) for x, y in first.reference), id=9)
    t = methods.solve("auto", SIZE, pairs + [clash])
    assert t.info["auto"]["choice"] != "aaap"  # a soft or least-squares candidate: nothing is refused
    assert {1, 9} <= set(t.conflicts)
    for k in (1, 9):  # the miss reported is the shown warp's own, a sizeable share of the 12 px
        assert t.conflicts[k] == pytest.approx(t.residuals[k])
        assert t.conflicts[k] > 2.0
    assert t.info["auto"]["disagreeing"] == dict(t.conflicts)
