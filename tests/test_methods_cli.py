"""The registry through the command line and the session file."""
import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest

from asapcore import cli, methods
from asapcore.io import session
from asapcore.io.photos import image_size, read_image
from asapcore.rendering.render import render

ROOT = Path(__file__).resolve().parents[1]


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main([str(a) for a in argv], out, err, io.StringIO(""))
    return code, out.getvalue(), err.getvalue()


def test_methods_command_lists_every_registered_method():
    code, text, _ = run("methods")
    assert code == 0
    listed = [line.split()[0] for line in text.splitlines() if line and not line.startswith(" ")]
    assert listed == list(methods.names())
    assert "mesh=grid (grid|equilateral)" in text


def test_warp_with_a_registry_method_renders_that_method(demo, tmp_path):
    out = tmp_path / "h.png"
    code, text, err = run("warp", demo, "--method", "homography", "-o", out)
    assert code == 0, err
    got = read_image(out).pixels
    s = session.load(demo)
    t = methods.solve("homography", image_size(s.moving_path), s.enabled_pairs())
    moving = read_image(s.moving_path).pixels
    w, h = image_size(s.reference_path)
    want, mask = render(moving, t, (h, w))
    assert np.array_equal(got[..., :3][mask], want[mask])
    # and it is not what AAAP gives
    aaap, _ = render(moving, methods.solve("aaap", image_size(s.moving_path), s.enabled_pairs()), (h, w))
    assert np.mean(np.abs(aaap[mask].astype(int) - want[mask])) > 1.0


def test_info_reports_the_method_parameters_and_precision(demo):
    code, text, err = run("info", demo, "--method", "tri-asap", "--param", "mesh=equilateral", "--precision", "2")
    assert code == 0, err
    assert "method     tri-asap" in text and "mesh equilateral" in text and "precision 2.0" in text
    residuals = [float(line.split()[-1]) for line in text.splitlines() if line.strip()[:1].isdigit()]
    assert residuals and max(residuals) > 0.01  # soft lines: they give a little


@pytest.mark.parametrize("argv, message", [
    (("--method", "nope"), "unknown method 'nope'"),
    (("--method", "tri-asap", "--param", "foo=1"), "has no parameter 'foo'"),
    (("--method", "tri-asap", "--param", "mesh"), "KEY=VALUE"),
    (("--method", "tri-asap", "--param", "mesh=hex"), "expected one of grid, equilateral"),
    (("--precision", "-1"), "positive number of px"),
])
def test_bad_method_options_are_one_line_errors(demo, argv, message):
    code, out, err = run("info", demo, *argv)
    assert code == 2
    assert message in err and err.count("\n") == 1


def test_export_mesh_refuses_a_method_without_a_grid(demo, tmp_path):
    code, _, err = run("export-mesh", demo, "--method", "homography", "-o", tmp_path / "m.json")
    assert code == 2 and "no quad mesh" in err


def test_session_keeps_the_method_and_its_parameters(demo, tmp_path):
    from asapcore.methods.for_session import method_with, registry_call

    s = session.load(demo)
    s2 = dataclasses.replace(s, method=method_with(s.method, "tri-asap", mesh="equilateral", precision=1.5))
    path = tmp_path / "saved.rephoto.json"
    session.save(s2, path)
    data = json.loads(path.read_text())
    assert data["method"]["name"] == "tri-asap"
    assert data["method"]["params"] == {"mesh": "equilateral", "precision": 1.5}
    back = session.load(path)
    assert back.method == s2.method
    assert registry_call(back.method) == ("tri-asap", {"cells": 60, "samples_per_cell": 1.0,
                                                       "mesh": "equilateral", "precision": 1.5})


def test_old_session_files_load_and_solve_as_before(demo):
    data = json.loads(demo.read_text())
    assert "params" not in data["method"]  # the demo is an old-style file
    s = session.load(demo)
    from asapcore.methods.for_session import solve_session

    t = solve_session(s)
    warp = s.warper().solve(s.enabled_pairs())  # the quad grid's own Warper, no registry
    assert np.allclose(t.grid_warp.vertices, warp.vertices, atol=1e-6)


def test_session_with_a_non_energy_method_needs_no_alpha_beta(demo, tmp_path):
    data = json.loads(demo.read_text())
    data["method"] = {"name": "mls-rigid", "params": {"tolerance": 0.5}}
    path = tmp_path / "mls.rephoto.json"
    path.write_text(json.dumps(data))
    s = session.load(path)
    assert s.method.name == "mls-rigid" and s.method.params["tolerance"] == 0.5
    data["method"] = {"name": "custom"}  # neither a preset nor a method: still refused
    path.write_text(json.dumps(data))
    with pytest.raises(session.SessionError, match="alpha"):
        session.load(path)
    data["method"] = {"name": "aaap", "params": {"precision": [1]}}
    path.write_text(json.dumps(data))
    with pytest.raises(session.SessionError, match="method.params.precision"):
        session.load(path)


def test_a_session_is_solved_by_its_own_method(demo):
    """``asapcore.solve_session`` (README's way) solves with the session's method, not always the
    grid; the session value has no solve of its own that could ignore the method."""
    import asapcore

    assert not hasattr(session.Session, "solve")
    s = session.load(demo)
    homography = dataclasses.replace(s, method=session.Method(name="homography"))
    t = asapcore.solve_session(homography)
    assert t.method == "homography" and t.grid_warp is None
    by_hand = methods.solve("homography", image_size(s.moving_path), s.enabled_pairs())
    np.testing.assert_allclose(t.H, by_hand.H, atol=1e-12)
    grid = asapcore.solve_session(dataclasses.replace(s, method=session.Method.from_preset("asap")))
    assert grid.method == "asap" and grid.params["beta"] == 3.0
    # a new session's default is "auto": chosen per session, reported as such
    fresh = session.Session.new(s.reference_path, s.moving_path)
    assert fresh.method.name == "auto"
    pairs = dataclasses.replace(fresh, line_pairs=s.line_pairs)
    assert asapcore.solve_session(pairs).method == methods.solve(
        "auto", image_size(s.moving_path), s.enabled_pairs()).method


def test_mean_value_is_a_registered_method_read_by_cli_session_and_gui(demo, tmp_path):
    """The mean-value energy is one registry entry: solved with the quadrature's alpha, listed by
    ``rephoto methods``, taken by ``--method``, and a file naming it needs no alpha."""
    from asapcore.mesh.energy import PRESET_NAMES, mean_value_alpha

    assert "mean-value" in methods.names()
    grid_methods = [n for n in methods.names() if methods.spec(n).build.__qualname__.startswith("_grid_preset")]
    assert grid_methods == list(PRESET_NAMES)  # one list: the energy presets are the registry's grid methods
    s = session.load(demo)
    t = methods.solve("mean-value", image_size(s.moving_path), s.enabled_pairs())
    assert t.params["alpha"] == pytest.approx(mean_value_alpha()) and t.params["beta"] == 0.25
    assert t.params["alpha"] == pytest.approx(62 / 725, rel=1e-3)  # the paper's rounding
    code, text, _ = run("methods")
    assert code == 0 and "mean-value" in [line.split()[0] for line in text.splitlines() if line[:1].strip()]
    code, text, err = run("info", demo, "--method", "mean-value")
    assert code == 0, err
    assert f"method     mean-value (alpha {mean_value_alpha():g}, beta 0.25)" in text
    data = json.loads(demo.read_text())
    data["method"] = {"name": "mean-value", "cells": 20}
    path = tmp_path / "mv.rephoto.json"
    path.write_text(json.dumps(data))
    loaded = session.load(path)
    assert (loaded.method.alpha, loaded.method.beta) == (pytest.approx(mean_value_alpha()), 0.25)


def test_solve_session_refuses_a_grid_with_no_free_vertex_in_a_sentence(demo):
    """Found by the fuzzer: 1 cell with the sliding border leaves nothing to solve; the registry's
    solve must say so as a SessionError (as Session.solve did), not crash in the factorisation."""
    import asapcore

    s = session.load(demo)
    one = dataclasses.replace(s, method=session.Method.from_preset("asap", cells=1, border="sliding"))
    with pytest.raises(session.SessionError, match="no grid vertex is free to move") as info:
        asapcore.solve_session(one)
    assert info.value.json_path == "method.cells"
    session.save(one, demo.parent / "one.rephoto.json")
    code, _, err = run("warp", demo.parent / "one.rephoto.json", "-o", demo.parent / "x.png")
    assert code == 2 and "no grid vertex is free to move" in err
    assert not (demo.parent / "x.png").exists()
