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
    warp = s.solve()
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
