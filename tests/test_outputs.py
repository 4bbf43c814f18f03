"""The one output guard, through the command line: nothing a photographer owns is written over."""
import io
import json
import os
from pathlib import Path

import numpy as np
import pytest

from asapcore import cli
from asapcore.io.outputs import OutputError, check_output, same_file

ROOT = Path(__file__).resolve().parents[1]


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main([str(a) for a in argv], out, err, io.StringIO(""))
    return code, out.getvalue(), err.getvalue()


def digest(path):
    return Path(path).read_bytes()


def photos_of(session):
    data = json.loads(Path(session).read_text())
    folder = Path(session).parent
    return [folder / Path(data[k]).name for k in ("reference", "moving") if k in data] or sorted(folder.glob("*.png"))


# --- the guard itself ------------------------------------------------------------------------------
def test_guard_refuses_each_kind_of_danger(tmp_path):
    photo = tmp_path / "photo.png"
    photo.write_bytes(b"x")
    link = tmp_path / "link.png"
    link.symlink_to(photo)
    hard = tmp_path / "hard.png"
    os.link(photo, hard)
    (tmp_path / "dir.png").mkdir()
    cases = {
        "exists": (photo, {}),
        "protected through a symlink": (link, dict(overwrite=True, protected=[photo])),
        "protected through a hard link": (hard, dict(overwrite=True, protected=[photo])),
        "folder": (tmp_path / "dir.png", dict(overwrite=True)),
        "folder path": (tmp_path, dict(overwrite=True)),
        "suffix": (tmp_path / "new.gif", {}),
        "missing folder": (tmp_path / "nope" / "new.png", {}),
        "empty": ("", {}),
    }
    for what, (path, kw) in cases.items():
        with pytest.raises(OutputError) as info:
            check_output(path, **kw)
        assert "\n" not in str(info.value), what
    assert same_file(hard, photo) and same_file(link, photo)
    assert check_output(tmp_path / "new.png") == tmp_path / "new.png"
    assert check_output(photo, overwrite=True, protected=[tmp_path / "other.png"]) == photo
    assert check_output(tmp_path / "mesh.npz", kinds="mesh").suffix == ".npz"
    assert not (tmp_path / "nope").exists()


# --- through the commands ---------------------------------------------------------------------------
def test_warp_and_composite_never_write_a_photo_or_the_session(demo, tmp_path):
    ref = tmp_path / "dogman_front.png"
    before = {p: digest(p) for p in (ref, demo)}
    alias = tmp_path / "alias.png"
    os.link(ref, alias)
    for cmd in ("warp", "composite"):
        for target in (ref, alias, demo):
            code, _, err = run(cmd, demo, "-o", target, "--overwrite")
            assert code == 2, (cmd, target, err)
            assert err.count("\n") == 1 and "Traceback" not in err
    assert {p: digest(p) for p in before} == before


def test_export_mesh_refuses_the_session_even_with_overwrite(demo, tmp_path):
    before = digest(demo)
    code, _, err = run("export-mesh", demo, "-o", demo, "--overwrite")
    assert code == 2 and "session" in err
    assert digest(demo) == before


def test_demo_command_keeps_existing_files_and_refuses_bad_names(tmp_path):
    existing = tmp_path / "photo.png"
    existing.write_bytes(b"precious")
    code, _, err = run("demo", "-o", existing)
    assert code == 2 and "--overwrite" in err
    assert existing.read_bytes() == b"precious"
    for bad in (tmp_path / "fig.xyz", tmp_path, tmp_path / "missing" / "fig.png"):
        code, _, err = run("demo", "-o", bad)
        assert code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    assert not (tmp_path / "missing").exists()


# --- collapsed results are no success ---------------------------------------------------------------
def test_converging_verticals_with_a_free_border_do_not_write_a_blank_photo(demo, tmp_path):
    """Only direction lines: scale and position float; a collapsed warp is refused, not written."""
    from asapcore.io import session as sessions
    from asapcore.transforms.degenerate import collapse_reason

    s = sessions.load(demo)
    data = json.loads(demo.read_text())
    pairs = data.get("line_pairs") or data.get("lines")
    assert pairs, "the demo session has line pairs"
    # a session with two converging vertical lines and nothing else
    from asapcore import LinePair

    w = 640
    lines = (LinePair(moving=((100.0, 50.0), (120.0, 400.0)), reference=None, kind="vertical", id=1),
             LinePair(moving=((w - 100.0, 50.0), (w - 120.0, 400.0)), reference=None, kind="vertical", id=2))
    import dataclasses

    s2 = dataclasses.replace(s, line_pairs=lines, point_pairs=())
    path = tmp_path / "verticals.rephoto.json"
    sessions.save(s2, path)
    out = tmp_path / "out.png"
    from asapcore import solve_session

    warp = solve_session(s2)
    reason = collapse_reason(warp)
    code, text, err = run("warp", path, "-o", out)
    if reason is None:
        # the engine no longer collapses (its robustness fix is in): then the photo must be real
        assert code == 0, err
        from asapcore.io.photos import read_image

        assert read_image(out).pixels[..., 3].any()
    else:
        assert code == 2 and ("collapse" in err or "fold" in err or "covers no pixel" in err), err
        assert not out.exists()


def test_collapse_reason_on_a_known_collapsed_and_a_known_good_warp():
    from asapcore.mesh.grid import Grid
    from asapcore.transforms.degenerate import collapse_reason
    from asapcore.transforms.grid_warp import Warp

    g = Grid(4, 3, 10.0)
    assert collapse_reason(Warp.identity(g)) is None
    squashed = Warp.from_vertices(g, np.zeros_like(g.vertices) + 5.0 + 1e-9 * g.vertices)
    assert "collapses" in collapse_reason(squashed)
    assert "covers no pixel" in collapse_reason(Warp.identity(g), mask=np.zeros((5, 5), bool))


def test_the_guard_is_the_only_writer_check_in_the_cli():
    texts = {p.name: p.read_text() for p in (ROOT / "asapcore" / "cli").glob("*.py")}
    texts["export.py"] = (ROOT / "asapcore" / "io" / "export.py").read_text()
    assert "check_output" in texts["writing.py"] and "check_output" in texts["export.py"]
    assert not any(".exists() and not overwrite" in t for t in texts.values())
