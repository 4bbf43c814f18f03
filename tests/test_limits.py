"""Limits on what a session may ask (asapcore.limits): each refused with its JSON path, before the work.

Hostile cases run in a child process whose address space is capped at 2 GiB, so a limit that
fails to hold shows up as a MemoryError or a dead child, not as a stalled machine.
"""
from __future__ import annotations

import io
import json
import os
import resource
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from asapcore import LinePair, cli, limits
from asapcore.errors import ConstraintError
from asapcore.experiments.fuzz import header_bomb
from asapcore.io import tempfiles
from asapcore.io.photos import PhotoError, atomic_write, image_size, read_image, write_image
from asapcore.io.session import Session, SessionError, load, save
from asapcore.methods.for_session import solve_session

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def folder(tmp_path):
    write_image(tmp_path / "ref.png", np.zeros((150, 200, 3), np.uint8))
    write_image(tmp_path / "mov.png", np.zeros((180, 240, 3), np.uint8))
    return tmp_path


def base() -> dict:
    return {
        "format": "rephoto-session",
        "version": 1,
        "reference": {"path": "ref.png"},
        "moving": {"path": "mov.png"},
        "lines": [{"id": 1, "moving": [[10, 10], [100, 80]], "reference": [[12, 9], [98, 83]]}],
        "points": [],
        "method": {},
    }


def changed(path: str, value) -> dict:
    data = base()
    *keys, last = path.split(".")
    obj = data
    for k in keys:
        obj = obj[int(k)] if isinstance(obj, list) else obj[k]
    obj[int(last) if isinstance(obj, list) else last] = value
    return data


Nested = int | list["Nested"]


def nested(depth: int) -> Nested:
    value: Nested = 0
    for _ in range(depth):
        value = [value]
    return value


# --- refused at load, with the field's JSON path ------------------------------------------

LOAD_REFUSALS = [
    (changed("method.cells", limits.MAX_CELLS + 1), "method.cells", "from 1 to 300"),
    (changed("method.samples_per_cell", 1e300), "method.samples_per_cell", "to 20"),
    (changed("lines.0.samples_per_cell", 1000), "lines[0].samples_per_cell", "the solve's memory"),
    (changed("method", {"alpha": 1, "beta": 1e-300}), "method.beta", "times alpha"),
    (changed("method", {"alpha": 1e12, "beta": 1e-3}), "method.alpha", "from 0.001 to 1000"),
    (changed("lines.0.reference.0", [-1e308, 0]), "lines[0].reference[0]", "within 1e+07"),
    (changed("lines.0.reference.0", [2**63, 0]), "lines[0].reference[0]", "within 1e+07"),
    (changed("lines.0.moving.0", [10**400, 0]), "lines[0].moving[0]", "expected two numbers"),
    (changed("lines.0.moving", [[10, 10], [10.00001, 10]]), "lines[0].moving", "shorter than 0.5 px"),
    (changed("lines.0.reference", [[10, 10], [10, 10.2]]), "lines[0].reference", "shorter than 0.5 px"),
    (changed("moving", {"path": "\ud800.png"}), "moving.path", "not valid Unicode"),
    (changed("view", nested(900)), "view" + "[0]" * 63, "nested more than 64"),
    (changed("unknown", {"a": nested(800)}), "unknown.a" + "[0]" * 62, "nested more than 64"),
    (changed("points", [{"id": k, "moving": [1, 1], "reference": [1, 1]} for k in range(10, 1011)]), "points", "at most 1000"),
]


@pytest.mark.parametrize("data, json_path, words", LOAD_REFUSALS, ids=[p for _, p, _ in LOAD_REFUSALS])
def test_load_refuses_with_the_json_path(folder, data, json_path, words):
    path = folder / "s.rephoto.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SessionError) as info:
        load(path)
    assert info.value.json_path == json_path
    assert words in str(info.value)
    assert "\n" not in str(info.value)


def test_the_limits_themselves_load_and_solve(folder):
    """The edges of every range are accepted: a limit must not refuse what it documents."""
    data = base()
    data["method"] = {"alpha": limits.ALPHA_RANGE[1], "beta": limits.ALPHA_RANGE[1] * limits.BETA_RATIO_RANGE[0],
                      "cells": 40, "samples_per_cell": limits.MAX_SAMPLES_PER_CELL}
    data["lines"][0]["moving"] = [[10, 10], [10 + limits.MIN_SEGMENT_PX, 10]]
    path = folder / "edge.rephoto.json"
    path.write_text(json.dumps(data))
    warp = solve_session(load(path))
    assert warp.max_residual < 1e-3
    # the reference end lands where the file says: an independent check of the solve
    assert np.allclose(warp(np.array([[10.0, 10.0]])), [[12, 9]], atol=1e-3)


def test_relative_coordinate_limit_at_solve(folder):
    """1e6 px is a legal number but 5,000 photo widths away: refused at solve, with the path."""
    path = folder / "far.rephoto.json"
    path.write_text(json.dumps(changed("lines.0.reference.1", [1e6, 83])))
    s = load(path)
    with pytest.raises(SessionError) as info:
        solve_session(s)
    assert info.value.json_path == "lines[0].reference[1]"
    span = limits.COORDINATE_MARGIN * 200
    ok = load_text(folder, changed("lines.0.reference.1", [200 + span - 1, 83]))
    ok.check_limits()  # just inside: accepted


def load_text(folder, data) -> Session:
    path = folder / "x.rephoto.json"
    path.write_text(json.dumps(data))
    return load(path)


def test_sample_limit_refused_before_the_factorisation(folder, monkeypatch):
    data = changed("method", {"cells": 300, "samples_per_cell": 20})
    data["lines"] = [{"id": k, "kind": "linear", "moving": [[0, k], [239, 179 - k]], "reference": [[0, k], [199, 149 - k]]}
                     for k in range(5)]
    s = load_text(folder, data)
    # refused before any factorisation: one would fail the test here (a timed bound on the
    # refusal was once the check, and a loaded machine can take seconds for anything)
    from asapcore.solve import factor, solver

    def factorised(*args, **kwargs):
        raise AssertionError("the solver was built before the limit was checked")

    monkeypatch.setattr(solver.Warper, "__init__", factorised)
    monkeypatch.setattr(factor.SPDFactor, "__init__", factorised)
    with pytest.raises(SessionError) as info:
        solve_session(s)
    assert info.value.json_path == "lines[0]"
    assert f"more than the {limits.MAX_SAMPLES}" in str(info.value)


def test_sample_count_matches_the_solver(folder):
    """limits.samples_of must count what compile_constraint samples, or the bound means nothing."""
    from asapcore.mesh.grid import Grid
    from asapcore.solve.constraints import compile_constraint

    grid = Grid.for_image(240, 180, cells=37)
    rng = np.random.default_rng(0)
    for k in range(50):
        a, b = rng.uniform(-30, 260, 2), rng.uniform(-30, 260, 2)
        spc = float(rng.uniform(0.2, 5))
        pair = LinePair((tuple(a), tuple(b)), ((0, 0), (50, 50)), "flexible", id=k, samples_per_cell=spc)
        try:
            cc = compile_constraint(pair, grid.extent, grid.cell_size, 1.0)
        except ConstraintError:
            continue
        assert np.allclose(limits.samples_of(pair, grid, 1.0), cc.samples)


def test_touched_vertices_limit(folder):
    """Many points spread over a fine grid touch more vertices than the Gamma table holds."""
    data = changed("method", {"cells": 300})
    # 900 points in 900 different cells of 0.8 px: 900 samples, 3,600 vertices
    data["points"] = [{"id": 10 + k, "moving": [1 + (k % 40) * 5.5, 1 + (k // 40) * 8], "reference": [5, 5]}
                      for k in range(900)]
    s = load_text(folder, data)
    with pytest.raises(SessionError) as info:
        s.check_limits()
    assert "grid vertices" in str(info.value) and info.value.json_path == "lines"


def test_tiny_segments_refused_by_the_solver_too():
    """Built in code (not from a file) a 1e-5 px segment is refused by the same rule, not as a conflict."""
    from asapcore import Grid, Warper

    w = Warper(Grid.for_image(200, 100, cells=10))
    with pytest.raises(ConstraintError, match="shorter than 0.5 px"):
        w.solve([LinePair(((50, 50), (50.00001, 50)), ((10, 10), (90, 20)), id=1)])


# --- photos: header bombs, FIFOs, devices -------------------------------------------------


def test_both_photos_checked_from_the_header(folder):
    (folder / "bomb.png").write_bytes(header_bomb(32000, 32000))
    assert (folder / "bomb.png").stat().st_size < 200
    for role in ("reference", "moving"):
        s = load_text(folder, changed(role, {"path": "bomb.png"}))
        with pytest.raises(PhotoError, match=f"The {role} photo 'bomb.png' is 32000 x 32000"):
            solve_session(s)


def test_fifo_folder_device_refused_promptly(folder):
    os.mkfifo(folder / "pipe.png")
    os.mkdir(folder / "dir.png")
    os.symlink("/dev/zero", folder / "zero.png")
    for name, words in (("pipe.png", "is a pipe"), ("dir.png", "is a folder"), ("zero.png", "is a device")):
        for call in (image_size, read_image):
            # in a thread: reading a pipe with no writer (or /dev/zero) would block the test for
            # ever; refused from the file's type it returns at once, however loaded the machine
            raised = []

            def attempt(call=call, name=name):
                try:
                    call(folder / name)
                except BaseException as exc:
                    raised.append(exc)

            t = threading.Thread(target=attempt, daemon=True)
            t.start()
            t.join(120)
            assert not t.is_alive(), f"{call.__name__} blocked on {name}"
            assert len(raised) == 1 and isinstance(raised[0], PhotoError), raised
            assert words in str(raised[0])


@pytest.mark.parametrize("name, words", [("pipe.png", "is a pipe"), ("dir.png", "is a folder"),
                                         ("zero.png", "is a device"), ("gone.png", "link to a file that does not exist")])
def test_cli_names_what_the_photo_really_is(folder, name, words):
    if name == "pipe.png":
        os.mkfifo(folder / name)
    elif name == "dir.png":
        os.mkdir(folder / name)
    elif name == "zero.png":
        os.symlink("/dev/zero", folder / name)
    else:
        os.symlink(folder / "nothing.png", folder / name)
    path = folder / "s.rephoto.json"
    path.write_text(json.dumps(changed("moving", {"path": name})))
    out, err = io.StringIO(), io.StringIO()
    code = cli.main(["info", str(path)], out, err)
    assert code == 2
    assert words in err.getvalue() and "cannot find" not in err.getvalue()
    assert err.getvalue().count("\n") == 1


HOSTILE_CLI = [
    ("bomb", "32000 x 32000"),
    ("truncated", "truncated or damaged"),
    ("cells", "method.cells"),
]


def _capped_cli(args, cwd):
    cap = 2 << 30
    return subprocess.run(
        [sys.executable, "-m", "asapcore.cli", *args], capture_output=True, text=True, timeout=300, cwd=cwd,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
        preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_AS, (cap, cap)),
    )


@pytest.mark.parametrize("case, words", HOSTILE_CLI)
def test_warp_on_hostile_input_says_one_line_under_a_memory_cap(folder, case, words):
    if case == "bomb":
        (folder / "bomb.png").write_bytes(header_bomb(32000, 32000))
        data = changed("reference", {"path": "bomb.png"})
    elif case == "truncated":
        good = (folder / "mov.png").read_bytes()
        (folder / "cut.png").write_bytes(good[: len(good) // 2])
        data = changed("moving", {"path": "cut.png"})
    else:
        data = changed("method", {"cells": 1000})
    (folder / "s.rephoto.json").write_text(json.dumps(data))
    done = _capped_cli(["warp", "s.rephoto.json", "-o", "out.png"], folder)
    assert done.returncode == 2, done.stderr
    assert words in done.stderr and done.stderr.count("\n") == 1 and "Traceback" not in done.stderr
    assert not (folder / "out.png").exists()


# --- temporary files of interrupted saves --------------------------------------------------


def test_stale_temps_removed_on_the_next_save(folder):
    s = load_text(folder, base())
    target = folder / "job.rephoto.json"
    save(s, target)
    stale = folder / f".{target.name}.0123abcd.tmp"
    fresh = folder / f".{target.name}.89abcdef.tmp"
    other = folder / ".other.rephoto.json.0123abcd.tmp"
    for p in (stale, fresh, other):
        p.write_bytes(b"half a session")
    old = time.time() - tempfiles.STALE_AFTER_S - 5
    os.utime(stale, (old, old))
    os.utime(other, (old, old))
    save(s, target)
    assert not stale.exists()  # interrupted long ago: removed
    assert fresh.exists()  # may belong to a save running right now: kept
    assert other.exists()  # another file's: not ours to remove
    assert load(target) == s


def test_stale_temps_removed_by_any_atomic_write(folder):
    out = folder / "render.png"
    stale = folder / f".{out.name}.deadbeef.tmp"
    stale.write_bytes(b"x")
    old = time.time() - 3600
    os.utime(stale, (old, old))
    atomic_write(out, lambda f: f.write(b"data"))
    assert out.read_bytes() == b"data" and not stale.exists()


def test_memory_error_said_in_words(folder, monkeypatch):
    from asapcore.solve import solver

    def no_memory(self, *args, **kwargs):
        raise MemoryError()

    monkeypatch.setattr(solver.Warper, "_solve", no_memory)
    s = load_text(folder, base())
    with pytest.raises(SessionError, match="not enough memory"):
        solve_session(s)
    out, err = io.StringIO(), io.StringIO()
    (folder / "s.rephoto.json").write_text(json.dumps(base()))
    assert cli.main(["map", str(folder / "s.rephoto.json")], out, err, io.StringIO("1,1\n")) == 2
    assert "not enough memory" in err.getvalue()


def test_png_header_bomb_under_the_pixel_limit_refused_before_decoding(folder, monkeypatch):
    """14000 x 14000 (196 MP) with 12 bytes of data: too little to hold it, refused without decoding."""
    import cv2

    (folder / "b.png").write_bytes(header_bomb(14000, 14000))
    monkeypatch.setattr(cv2, "imdecode", lambda *a: pytest.fail("the decoder was called"))
    with pytest.raises(PhotoError, match="cannot hold the 14000 x 14000 pixels"):
        read_image(folder / "b.png")
    assert image_size(folder / "b.png") == (14000, 14000)  # the header itself is readable


def test_libpng_messages_go_into_the_error_not_on_stderr(folder):
    """A PNG whose compressed data is damaged: libpng's own words end the PhotoError, fd 2 stays clean."""
    code = (
        "import sys; from asapcore.io.photos import read_image, PhotoError\n"
        "try:\n    read_image(sys.argv[1])\nexcept PhotoError as e:\n    print(e)\n"
    )
    good = bytearray((folder / "mov.png").read_bytes())
    start = good.find(b"IDAT") + 8
    for k in range(start, start + 200):
        good[k] ^= 0x5A
    (folder / "bad.png").write_bytes(bytes(good))
    done = subprocess.run([sys.executable, "-c", code, str(folder / "bad.png")], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert done.stderr == ""
    assert "damaged and cannot be read (libpng error:" in done.stdout
    assert done.stdout.count("\n") == 1


def test_lone_surrogates_anywhere_refused_at_load_and_at_save(folder):
    """JSON can spell \\ud800, UTF-8 cannot: such a file could be opened but never saved again."""
    data = base()
    data["view"] = {"zoom": {"a": {"b": "\ud800.png"}}}
    path = folder / "s.rephoto.json"
    path.write_text(json.dumps(data))  # ensure_ascii: the file holds the \\ud800 escape
    with pytest.raises(SessionError) as info:
        load(path)
    assert info.value.json_path == "view.zoom.a.b" and "not valid Unicode" in str(info.value)
    s = Session(folder / "ref.png", folder / "mov.png", view={"note": "\udc80"})
    with pytest.raises(SessionError, match="not valid Unicode"):
        save(s, folder / "out.rephoto.json")
    assert not (folder / "out.rephoto.json").exists()
    assert not [p for p in folder.iterdir() if p.name.endswith(".tmp")]


def test_the_solver_refuses_a_dense_problem_beyond_its_bound_without_a_session():
    """Warper.solve called directly (as the app does) with 10,000 points: refused before the dense
    blocks (which would be 20,000 x 20,000 and more), in a child capped at 2 GiB."""
    code = (
        "import resource; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30))\n"
        "from asapcore import Grid, Warper, PointPair, LinePair\n"
        "from asapcore.errors import ConstraintError\n"
        "w = Warper(Grid.for_image(400, 300, cells=100))\n"
        "pts = [PointPair((k % 400, (k // 400) % 300), (k % 400 + 1, (k // 400) % 300), id=k) for k in range(10000)]\n"
        "for case in (pts, [LinePair(((0, 0), (399, 299)), ((0, 0), (399, 299)), id=1, samples_per_cell=1e9)]):\n"
        "    try:\n        w.solve(case)\n    except ConstraintError as e:\n        print('refused:', e)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert done.returncode == 0, done.stderr[-1500:]
    lines = done.stdout.splitlines()
    assert len(lines) == 2 and all(line.startswith("refused:") for line in lines)
    assert "more than the 2000" in lines[0] and "samples along the line" in lines[1]


def test_a_hostile_key_cannot_break_the_one_line_message(folder):
    """Found by the 10,000-case fuzz run: a key holding a newline ended up raw in the JSON path."""
    data = base()
    data["moving"]["x\ny"] = ["\ud800"]
    path = folder / "k.rephoto.json"
    path.write_text(json.dumps(data))
    with pytest.raises(SessionError) as info:
        load(path)
    assert "\n" not in str(info.value)
    assert info.value.json_path == 'moving["x\\ny"][0]'


def test_the_solver_load_counts_distinct_vertices_when_the_sets_overlap(monkeypatch):
    # the sum of the sets bounds the distinct vertices, so the union is only taken above the
    # limit: overlapping sets whose sum is over it but whose union is not still pass
    import numpy as np

    from asapcore import limits
    from asapcore.errors import ConstraintError

    monkeypatch.setattr(limits, "MAX_TOUCHED_VERTICES", 10)
    same = [np.arange(8), np.arange(8), np.arange(2, 10)]  # 24 in all, 10 distinct
    limits.check_solver_load([1, 1, 1], same)
    with pytest.raises(ConstraintError, match="touch 11 grid vertices"):
        limits.check_solver_load([1, 1], [np.arange(8), np.arange(5, 11)])  # 14 in all, 11 distinct
