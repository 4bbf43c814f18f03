"""The command line on the demo session: outputs checked against the photos and the truth."""
import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from asapcore import cli
from asapcore.io.photos import read_image
from asapcore.rendering.composite import blend, checker, common_format, difference, side_by_side

ROOT = Path(__file__).resolve().parents[1]


def run(*argv, stdin=""):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main([str(a) for a in argv], out, err, io.StringIO(stdin))
    return code, out.getvalue(), err.getvalue()


def ncc(a, b, mask):
    a = a[mask].astype(float)
    b = b[mask].astype(float)
    a -= a.mean()
    b -= b.mean()
    return float((a * b).sum() / np.sqrt((a * a).sum() * (b * b).sum()))


def test_warp_aligns_the_demo_mural(demo, tmp_path):
    out = tmp_path / "warped.png"
    code, text, err = run("warp", demo, "-o", out)
    assert code == 0, err
    assert "wrote" in text
    warped = read_image(out).pixels
    ref = read_image(tmp_path / "dogman_front.png").pixels
    assert warped.shape[:2] == ref.shape[:2]
    assert warped.shape[2] == 4  # uncovered pixels are transparent
    mask = warped[..., 3] > 0
    # the mural (upper-left two thirds of the reference frame) lines up; the identity does not
    mural = np.zeros_like(mask)
    mural[30:430, 0:600] = True
    grey_w = warped[..., :3].mean(axis=2)
    grey_r = ref.mean(axis=2)
    aligned = ncc(grey_w, grey_r, mask & mural)
    moving = read_image(tmp_path / "dogman_angle.png").pixels.mean(axis=2)
    unaligned = ncc(moving, grey_r, mural)
    # measured 0.83 here; the published homography itself scores 0.95 and the identity 0.06
    assert aligned > 0.8, aligned
    assert unaligned < 0.3
    # never overwrite: a second run refuses, and a session photo is refused as output
    code, _, err = run("warp", demo, "-o", out)
    assert code == 2 and "exists" in err
    code, _, err = run("warp", demo, "-o", tmp_path / "dogman_front.png", "--overwrite")
    assert code == 2 and "session's photos" in err
    assert read_image(tmp_path / "dogman_front.png").pixels.shape == ref.shape


def test_map_sends_endpoints_to_their_reference_endpoints(demo):
    session = json.loads(demo.read_text())
    lines = session["lines"][:5]
    pts = "\n".join(f"{l['moving'][0][0]},{l['moving'][0][1]}" for l in lines)
    code, text, err = run("map", demo, stdin="x,y\n" + pts + "\n")
    assert code == 0, err
    got = np.array([[float(v) for v in row.split(",")] for row in text.split()])
    want = np.array([l["reference"][0] for l in lines])
    assert np.abs(got - want).max() < 1e-3
    # and back
    back_in = "\n".join(f"{x},{y}" for x, y in got)
    code, text, _ = run("map", demo, "--inverse", stdin=back_in)
    back = np.array([[float(v) for v in row.split(",")] for row in text.split()])
    assert np.abs(back - np.array([l["moving"][0] for l in lines])).max() < 1e-3
    code, _, err = run("map", demo, stdin="1,2\nthree,4\n")
    assert code == 2 and "line 2" in err


def test_info_lists_every_constraint(demo):
    code, text, err = run("info", demo)
    assert code == 0, err
    session = json.loads(demo.read_text())
    for line in session["lines"]:
        assert f" {line['id']}  flexible" in text
    assert "largest residual" in text and "folded     0 cells" in text


def test_export_mesh_json_and_npz(demo, tmp_path):
    code, _, err = run("export-mesh", demo, "-o", tmp_path / "mesh.json")
    assert code == 0, err
    mesh = json.loads((tmp_path / "mesh.json").read_text())
    g = mesh["grid"]
    assert len(mesh["deformed_vertices"]) == (g["nx"] + 1) * (g["ny"] + 1)
    code, _, err = run("export-mesh", demo, "-o", tmp_path / "mesh.npz")
    assert code == 0, err
    data = np.load(tmp_path / "mesh.npz")
    # the map says where each reference pixel samples the moving photo: check with map --inverse
    ys, xs = np.nonzero(data["mask"])
    pick = np.linspace(0, len(xs) - 1, 7).astype(int)
    pts = "\n".join(f"{xs[k]},{ys[k]}" for k in pick)
    _, text, _ = run("map", demo, "--inverse", stdin=pts)
    back = np.array([[float(v) for v in row.split(",")] for row in text.split()])
    got = np.stack([data["map_x"][ys[pick], xs[pick]], data["map_y"][ys[pick], xs[pick]]], axis=1)
    assert np.abs(back - got).max() < 1e-2
    np.testing.assert_allclose(data["displacement"][ys[pick], xs[pick], 0], got[:, 0] - xs[pick], atol=1e-3)


def test_composites(demo, tmp_path):
    for mode in ("blend", "side-by-side", "difference", "checker"):
        out = tmp_path / f"{mode}.png"
        code, _, err = run("composite", demo, "-o", out, "--mode", mode)
        assert code == 0, err
        assert out.exists()
    code, _, err = run("composite", demo, "-o", tmp_path / "x.png", "--opacity", "1.5")
    assert code == 2 and "opacity" in err


def test_composite_functions_closed_form():
    ref = np.full((4, 6, 3), 100, np.uint8)
    mov = np.full((4, 6, 3), 200, np.uint8)
    mask = np.zeros((4, 6), bool)
    mask[:, 3:] = True
    b = blend(ref, mov, mask, 0.25)
    assert (b[:, :3] == 100).all() and (b[:, 3:] == 125).all()
    d = difference(ref, mov, mask)
    assert (d[:, 3:] == 100).all() and (d[:, :3] == 0).all()
    c = checker(ref, mov, mask, size=1)
    assert c[0, 3, 0] == 200 and c[0, 4, 0] == 100 and c[0, 0, 0] == 100
    s = side_by_side(ref, mov, mask, gap=2)
    assert s.shape == (4, 14, 3) and s[0, 8, 0] == 0 and s[0, 13, 0] == 200
    r16, m8 = common_format(np.zeros((2, 2), np.uint16), np.full((2, 2, 4), 255, np.uint8))
    assert r16.dtype == m8.dtype == np.uint16 and m8.shape == (2, 2, 3) and m8.max() == 65535


def test_bad_input_exits_2_with_one_line(tmp_path, demo):
    broken = tmp_path / "broken.rephoto.json"
    broken.write_text('{"format": "rephoto-session", "version": 1, "lines": [')
    code, _, err = run("info", broken)
    assert code == 2 and err.count("\n") == 1 and "JSON" in err
    code, _, err = run("info", tmp_path / "nope.rephoto.json")
    assert code == 2 and "no such file" in err
    (tmp_path / "dogman_angle.png").unlink()
    code, _, err = run("warp", demo, "-o", tmp_path / "o.png")
    assert code == 2 and "moving photo" in err
    code, _, err = run("warp")
    assert code == 2


def test_the_entry_point_runs_without_qt(demo):
    code = (
        "import sys\n"
        "from app.launcher import main\n"
        f"rc = main(['info', {str(demo)!r}])\n"
        "assert not any(m.startswith('PySide6') for m in sys.modules), 'Qt was imported'\n"
        "sys.exit(rc)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "constraints (24 enabled of 24)" in out.stdout


def _contradicting(demo):
    """The demo session plus one moving point pinned to two places 6 px apart."""
    session = json.loads(demo.read_text())
    first = session["lines"][0]
    p, q = first["moving"][0], first["reference"][0]
    ids = [l["id"] for l in session["lines"]] + [pt["id"] for pt in session.get("points", [])]
    a, b = max(ids) + 1, max(ids) + 2
    session.setdefault("points", []).extend([
        {"id": a, "moving": p, "reference": q},
        {"id": b, "moving": p, "reference": [q[0] + 6.0, q[1]]},
    ])
    bad = demo.with_name("bad.rephoto.json")
    bad.write_text(json.dumps(session))
    return bad, a, b


def test_contradicting_pairs_warn_and_write_but_strict_exits_2(demo, tmp_path):
    bad, a, b = _contradicting(demo)
    out = tmp_path / "out.png"
    code, _, err = run("warp", bad, "-o", out, "--preview")
    assert code == 0 and out.exists()
    warning = [line for line in err.splitlines() if "contradict" in line]
    # three rows pin that point (the line's endpoint, a, b): least squares puts it at their
    # mean, 2 px from q, so the line and a miss by 2 px and b by 4 px
    line_id = json.loads(demo.read_text())["lines"][0]["id"]
    assert len(warning) == 1 and f"{b} (4 px), " in warning[0]
    assert f"{a} (2 px)" in warning[0] and f"{line_id} (2 px)" in warning[0]
    code, text, err = run("info", bad)
    assert code == 0 and "conflicts" in text and f"{b}: 4 px" in text
    strict_out = tmp_path / "strict.png"
    code, _, err = run("warp", bad, "-o", strict_out, "--strict")
    assert code == 2 and not strict_out.exists()
    assert len(err.strip().splitlines()) == 1 and "contradict" in err and "--strict" in err
    # a consistent session is unaffected by --strict
    code, _, err = run("info", demo, "--strict")
    assert code == 0 and "contradict" not in err
