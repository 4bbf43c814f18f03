"""Tests of asapcore.io.session: the file format, its refusals, atomic saving and solving."""
from __future__ import annotations

import copy
import json
import os
import shutil
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from app.model import edits
from asapcore import Grid, LinePair, PointPair, Warper, preset
from asapcore.errors import RephotoError
from asapcore.io import atomic
from asapcore.io import session as sm
from asapcore.io.photos import PhotoError, write_image
from asapcore.io.session import Extra, Method, Session, SessionError, load, save
from asapcore.methods.for_session import solve_session

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
DOGMAN = DATA / "hpatches_v_dogman"


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


@pytest.fixture
def photos(tmp_path):
    """A reference and a moving photo (small PNGs) in tmp_path/photos."""
    folder = tmp_path / "photos"
    folder.mkdir()
    write_image(folder / "then.png", np.zeros((30, 40), np.uint8))
    write_image(folder / "now.png", np.zeros((60, 80, 3), np.uint8))
    return folder / "then.png", folder / "now.png"


def rich_session(reference, moving) -> Session:
    lines = (
        LinePair(((1, 2), (30, 4)), ((2, 3), (31, 5)), "flexible", id=1),
        LinePair(((5, 5), (5, 50)), ((6, 5), (6, 52)), "linear", id="edge", samples_per_cell=2.5),
        LinePair(((10, 1), (11, 55)), None, "vertical", id=3, enabled=False),
        LinePair(((0, 20), (70, 21)), None, "horizontal", id=4),
        LinePair(((3, 3), (40, 30)), None, "angle", id="roof", angle=-12.25),
    )
    points = (
        PointPair((7.5, 8.25), (7.0, 9.0), id=10),
        PointPair((60, 40), (59.5, 41.5), id="tower", enabled=False),
    )
    method = Method("asap", 1.0, 3.0, cells=40, samples_per_cell=2.0, border="sliding")
    view = {"zoom": 1.75, "center": [12.5, 40], "panels": {"history": True, "names": ["a", "ß"]}}
    return Session(reference, moving, lines, points, method, view)


def minimal_dict() -> dict:
    return {
        "format": "rephoto-session",
        "version": 1,
        "reference": {"path": "photos/then.png"},
        "moving": {"path": "photos/now.png"},
        "lines": [
            {"id": 1, "kind": "flexible", "moving": [[1, 2], [30, 4]], "reference": [[2, 3], [31, 5]], "enabled": True},
            {"id": 2, "kind": "vertical", "moving": [[10, 1], [11, 55]], "reference": None, "enabled": True},
            {"id": 3, "kind": "angle", "moving": [[3, 3], [40, 30]], "reference": None, "angle": 30, "enabled": True},
            {"id": 4, "kind": "linear", "moving": [[5, 5], [5, 50]], "reference": [[6, 5], [6, 52]], "enabled": True},
        ],
        "points": [{"id": 10, "moving": [7, 8], "reference": [7, 9], "enabled": True}],
        "method": {"name": "aaap", "alpha": 1.0, "beta": 0.001, "cells": 60, "samples_per_cell": 1.0, "border": "free"},
        "view": {},
    }


def write_json(path: Path, data) -> Path:
    path.write_text(json.dumps(data, ensure_ascii=False), encoding="utf-8")
    return path


# --- round trips ------------------------------------------------------------------------------------


def test_round_trip_of_a_rich_session(tmp_path, photos):
    s = rich_session(*photos)
    save(s, tmp_path / "job.rephoto")
    again = load(tmp_path / "job.rephoto")
    assert again == s
    assert again.line_pairs == s.line_pairs and again.point_pairs == s.point_pairs
    assert again.warnings == () and again.missing == {}
    # and a second generation changes nothing, byte for byte
    save(again, tmp_path / "job2.rephoto")
    assert (tmp_path / "job2.rephoto").read_bytes() == (tmp_path / "job.rephoto").read_bytes()


def test_the_file_says_what_the_format_says(tmp_path, photos):
    save(rich_session(*photos), tmp_path / "job.rephoto")
    data = json.loads((tmp_path / "job.rephoto").read_text(encoding="utf-8"))
    assert data["format"] == "rephoto-session" and data["version"] == 2 and data["mode"] == "rephoto"
    assert data["reference"] == {"path": "photos/then.png"}
    assert data["moving"] == {"path": "photos/now.png"}
    assert data["lines"][0] == {
        "id": 1, "kind": "flexible", "moving": [[1.0, 2.0], [30.0, 4.0]],
        "reference": [[2.0, 3.0], [31.0, 5.0]], "enabled": True,
    }
    assert data["lines"][1]["samples_per_cell"] == 2.5
    assert data["lines"][2]["reference"] is None and data["lines"][2]["enabled"] is False
    assert data["lines"][4]["angle"] == -12.25 and data["lines"][4]["kind"] == "angle"
    assert data["points"][1] == {"id": "tower", "moving": [60.0, 40.0], "reference": [59.5, 41.5], "enabled": False}
    assert data["method"] == {"name": "asap", "alpha": 1.0, "beta": 3.0, "cells": 40,
                              "samples_per_cell": 2.0, "border": "sliding"}
    assert data["view"]["panels"]["names"] == ["a", "ß"]


def test_unicode_paths_round_trip_and_are_stored_as_utf8(tmp_path):
    folder = tmp_path / "Früher und heute"
    folder.mkdir()
    ref, mov = folder / "Straße 1890 — 北京.png", folder / "Straße 2024 ✓.png"
    for p in (ref, mov):
        write_image(p, np.zeros((4, 4), np.uint8))
    s = Session.new(ref, mov)
    save(s, folder / "Sitzung ü.rephoto")
    raw = (folder / "Sitzung ü.rephoto").read_bytes()
    assert "Straße 1890 — 北京.png".encode() in raw  # readable, not \\u escapes
    again = load(folder / "Sitzung ü.rephoto")
    assert again == s and again.missing == {}


def test_floats_survive_exactly(tmp_path, photos):
    x = 0.1 + 0.2  # 0.30000000000000004
    s = edits.put_pair(Session.new(*photos), PointPair((x, 1 / 3), (2 / 3, 1e-300), id=1))
    save(s, tmp_path / "f.rephoto")
    assert load(tmp_path / "f.rephoto").point_pairs[0].moving == (x, 1 / 3)


def test_a_byte_order_mark_is_accepted(tmp_path, photos):
    text = json.dumps(minimal_dict())
    (tmp_path / "bom.rephoto").write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert len(load(tmp_path / "bom.rephoto").line_pairs) == 4


def test_defaults_of_a_minimal_file(tmp_path, photos):
    data = {"format": "rephoto-session", "version": 1,
            "reference": {"path": "photos/then.png"}, "moving": {"path": "photos/now.png"}}
    s = load(write_json(tmp_path / "min.rephoto", data))
    assert s.line_pairs == () and s.point_pairs == () and dict(s.view) == {}
    assert s.method == Method("aaap", 1.0, 1e-3, 60, 1.0, "free")
    data["lines"] = [{"id": "a", "moving": [[0, 0], [9, 9]], "reference": [[1, 1], [8, 8]]}]
    data["method"] = {"name": "two-triangle", "border": "fixed"}
    s = load(write_json(tmp_path / "min.rephoto", data))
    assert s.line_pairs[0] == LinePair(((0, 0), (9, 9)), ((1, 1), (8, 8)), "flexible", id="a", enabled=True)
    assert (s.method.alpha, s.method.beta, s.method.border) == (0.25, 0.25, "fixed")


# --- paths ----------------------------------------------------------------------------------------


def test_paths_are_stored_relative_and_resolved_against_the_session_folder(tmp_path, photos):
    (tmp_path / "sessions").mkdir()
    save(Session.new(*photos), tmp_path / "sessions" / "job.rephoto")
    data = json.loads((tmp_path / "sessions" / "job.rephoto").read_text())
    assert data["reference"]["path"] == "../photos/then.png"
    # move the whole tree: the session still finds its photos
    moved = tmp_path.parent / (tmp_path.name + "-moved")
    shutil.copytree(tmp_path, moved)
    try:
        s = load(moved / "sessions" / "job.rephoto")
        assert s.reference_path == moved / "photos" / "then.png"
        assert s.moving_path == moved / "photos" / "now.png"
        assert s.reference_path.is_absolute() and s.missing == {}
    finally:
        shutil.rmtree(moved)


def test_relative_paths_do_not_depend_on_the_current_folder(tmp_path, photos, monkeypatch):
    save(Session.new(*photos), tmp_path / "job.rephoto")
    elsewhere = tmp_path / "photos"
    monkeypatch.chdir(elsewhere)
    assert load(tmp_path / "job.rephoto").reference_path == photos[0]
    monkeypatch.chdir(tmp_path)
    assert load("job.rephoto").moving_path == photos[1]


def test_absolute_paths_are_accepted_on_load(tmp_path, photos):
    data = minimal_dict()
    data["reference"]["path"] = str(photos[0])
    (tmp_path / "far").mkdir()
    s = load(write_json(tmp_path / "far" / "abs.rephoto", data))
    assert s.reference_path == photos[0]
    assert s.moving_path == tmp_path / "far" / "photos" / "now.png"  # still relative to the session


def test_session_paths_given_relative_become_absolute(tmp_path, photos, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = Session.new("photos/then.png", "photos/now.png")
    assert s.reference_path == photos[0] and s.moving_path == photos[1]
    assert replace(s, moving_path="photos/x.png").moving_path == tmp_path / "photos" / "x.png"


def test_missing_photos_are_reported_and_the_session_still_loads(tmp_path, photos):
    save(rich_session(*photos), tmp_path / "job.rephoto")
    photos[1].rename(tmp_path / "now-moved.png")
    s = load(tmp_path / "job.rephoto")
    assert s.missing == {"moving": photos[1]}
    assert len(s.line_pairs) == 5  # all the work is there
    relinked = edits.relink(s, "moving", tmp_path / "now-moved.png")
    assert relinked.missing == {} and relinked.line_pairs == s.line_pairs
    photos[0].unlink()
    assert set(load(tmp_path / "job.rephoto").missing) == {"reference", "moving"}


# --- unknown fields -----------------------------------------------------------------------------------


def test_unknown_fields_survive_a_re_save(tmp_path, photos):
    data = minimal_dict()
    data["author"] = {"name": "Ana", "tags": ["1890", "market"]}
    data["reference"]["sha256"] = "abc123"
    data["moving"]["size"] = [80, 60]
    data["method"]["solver_hint"] = "cholmod"
    data["lines"][0]["colour"] = "#ff0000"
    data["lines"][2]["label"] = {"text": "roof", "size": 12}
    data["points"][0]["note"] = "church tower"
    s = load(write_json(tmp_path / "a.rephoto", data))
    assert dict(s.extra.top) == {"author": {"name": "Ana", "tags": ["1890", "market"]}}
    assert dict(s.extra.lines[1]) == {"colour": "#ff0000"}
    save(s, tmp_path / "b.rephoto")
    out = json.loads((tmp_path / "b.rephoto").read_text())
    assert out["author"] == data["author"]
    assert out["reference"]["sha256"] == "abc123" and out["moving"]["size"] == [80, 60]
    assert out["method"]["solver_hint"] == "cholmod"
    assert out["lines"][0]["colour"] == "#ff0000"
    assert out["lines"][2]["label"] == {"text": "roof", "size": 12}
    assert out["points"][0]["note"] == "church tower"
    assert load(tmp_path / "b.rephoto") == s


def test_unknown_line_fields_follow_their_line_through_edits(tmp_path, photos):
    data = minimal_dict()
    data["lines"][0]["colour"] = "#ff0000"
    s = load(write_json(tmp_path / "a.rephoto", data))
    moved = edits.put_pair(s, replace(s.line_pairs[0], reference=((0, 0), (20, 1))))
    save(moved, tmp_path / "b.rephoto")
    line = json.loads((tmp_path / "b.rephoto").read_text())["lines"][0]
    assert line["colour"] == "#ff0000" and line["reference"] == [[0.0, 0.0], [20.0, 1.0]]
    removed = edits.remove_pair(s, 1)
    assert 1 not in removed.extra.lines
    readded = edits.put_pair(removed, s.line_pairs[0])  # a new line that happens to reuse the id
    save(readded, tmp_path / "c.rephoto")
    assert "colour" not in json.loads((tmp_path / "c.rephoto").read_text())["lines"][-1]


def test_unknown_keys_never_override_known_ones(tmp_path, photos):
    s = replace(Session.new(*photos), extra=Extra(top={"format": "evil", "colour": 1}, method={"beta": 5}))
    save(s, tmp_path / "x.rephoto")
    data = json.loads((tmp_path / "x.rephoto").read_text())
    assert data["format"] == "rephoto-session" and data["method"]["beta"] == 0.001 and data["colour"] == 1


def test_a_newer_version_is_read_as_far_as_understood_and_kept(tmp_path, photos):
    data = minimal_dict()
    data["version"] = 3
    data["layers"] = [{"name": "sky mask"}]
    data["lines"].insert(1, {"id": 99, "kind": "arc", "moving": [[0, 0], [5, 5]], "bulge": 0.3})
    s = load(write_json(tmp_path / "v3.rephoto", data))
    assert [p.id for p in s.line_pairs] == [1, 2, 3, 4]
    assert s.version == 3
    assert any("newer" in w and "version 3" in w for w in s.warnings)
    assert any(w.startswith("lines[1] is kept but not used: lines[1].kind: expected one of") for w in s.warnings)
    assert [p.id for p in s.enabled_pairs()] == [1, 2, 3, 4, 10]  # the arc is not solved with
    save(s, tmp_path / "v3-again.rephoto")
    out = json.loads((tmp_path / "v3-again.rephoto").read_text())
    assert out["version"] == 3  # older versions must keep warning about it
    assert out["layers"] == [{"name": "sky mask"}]
    assert {"id": 99, "kind": "arc", "moving": [[0, 0], [5, 5]], "bulge": 0.3} in out["lines"]
    assert load(tmp_path / "v3-again.rephoto") == s


def test_an_unknown_kind_in_a_version_1_file_is_an_error(tmp_path, photos):
    data = minimal_dict()
    data["lines"][1]["kind"] = "arc"
    with pytest.raises(SessionError) as info:
        load(write_json(tmp_path / "v1.rephoto", data))
    assert info.value.json_path == "lines[1].kind"


# --- refusals -------------------------------------------------------------------------------------------


def _set(path: str, value):
    """A mutation of minimal_dict(): set (or, for value DELETE, remove) the item at ``path``."""

    def mutate(data):
        keys = [int(k) if k.isdigit() else k for k in path.replace("[", ".").replace("]", "").split(".")]
        target = data
        for key in keys[:-1]:
            target = target[key]
        if value is DELETE:
            del target[keys[-1]]
        else:
            target[keys[-1]] = value
        return data

    return mutate


DELETE = object()

REFUSALS = [
    # (mutation, json_path, message after "json_path: ")
    (lambda d: [d], "", "expected an object {...}"),
    (_set("format", DELETE), "format", "missing; this is not a Rephoto session file"),
    (_set("format", "photoshop"), "format", 'expected "rephoto-session", got "photoshop"'),
    (_set("version", DELETE), "version", "missing"),
    (_set("version", "1"), "version", "expected a whole number, 1 or more"),
    (_set("version", 0), "version", "expected a whole number, 1 or more"),
    (_set("version", True), "version", "expected a whole number, 1 or more"),
    (_set("reference", DELETE), "reference", "missing"),
    (_set("reference", "then.png"), "reference", 'expected an object {...}, got "then.png"'),
    (_set("moving.path", DELETE), "moving.path", "missing"),
    (_set("moving.path", 42), "moving.path", "expected a text, got 42"),
    (_set("moving.path", "  "), "moving.path", "expected a text"),
    (_set("lines", {}), "lines", "expected a list [...]"),
    (_set("lines[2]", "line"), "lines[2]", "expected an object {...}"),
    (_set("lines[3].moving[1]", ["a", 3]), "lines[3].moving[1]", 'expected two numbers, got ["a", 3]'),
    (_set("lines[3].moving[1]", [1, 2, 3]), "lines[3].moving[1]", "expected two numbers"),
    (_set("lines[0].moving[0]", [1, True]), "lines[0].moving[0]", "expected two numbers"),
    (_set("lines[0].moving", [[1, 2]]), "lines[0].moving", "expected two points [[x, y], [x, y]]"),
    (_set("lines[0].moving", DELETE), "lines[0].moving", "missing"),
    (_set("lines[0].reference[1]", None), "lines[0].reference[1]", "expected two numbers, got null"),
    (_set("lines[0].reference", None), "lines[0].reference", "a flexible line needs a reference segment"),
    (_set("lines[3].reference", DELETE), "lines[3].reference", "a linear line needs a reference segment"),
    (_set("lines[1].reference", [[1, 2]]), "lines[1].reference", "expected two points"),
    (_set("lines[0].id", DELETE), "lines[0].id", "missing"),
    (_set("lines[0].id", 1.5), "lines[0].id", "expected a text or a whole number, got 1.5"),
    (_set("lines[0].id", None), "lines[0].id", "expected a text or a whole number, got null"),
    (_set("lines[1].kind", "curvy"), "lines[1].kind",
     'expected one of flexible, linear, vertical, horizontal, angle, on-line, got "curvy"'),
    (_set("lines[2].angle", DELETE), "lines[2].angle", "an angle line needs its angle in degrees"),
    (_set("lines[2].angle", "30"), "lines[2].angle", 'expected a number, got "30"'),
    (_set("lines[0].enabled", "yes"), "lines[0].enabled", 'expected true or false, got "yes"'),
    (_set("lines[0].samples_per_cell", -1), "lines[0].samples_per_cell", "expected a positive number, got -1"),
    (_set("lines[3].id", 1), "lines[3].id", "the id 1 is already used by lines[0]"),
    (_set("points[0].id", 4), "points[0].id", "the id 4 is already used by lines[3]"),
    (_set("points", "none"), "points", "expected a list [...]"),
    (_set("points[0].reference", DELETE), "points[0].reference", "missing"),
    (_set("points[0].moving", [1]), "points[0].moving", "expected two numbers, got [1]"),
    (_set("method", []), "method", "expected an object {...}"),
    (_set("method.border", "elastic"), "method.border", 'expected one of free, fixed, sliding, got "elastic"'),
    (_set("method.beta", 0), "method.beta", "expected a positive number, got 0"),
    (_set("method.alpha", "big"), "method.alpha", 'expected a positive number, got "big"'),
    (_set("method.cells", 0), "method.cells", "expected a whole number from 1 to 300, got 0"),
    (_set("method.cells", 60.5), "method.cells", "expected a whole number from 1 to 300, got 60.5"),
    (_set("method.cells", 5000), "method.cells", "expected a whole number from 1 to 300, got 5000"),
    (_set("method.samples_per_cell", None), "method.samples_per_cell", "expected a positive number, got null"),
    (_set("method.name", 7), "method.name", "expected a text, got 7"),
    (lambda d: {**d, "method": {"name": "my-own"}}, "method.alpha", "missing, and 'my-own' is not a preset"),
    (_set("view", [1, 2]), "view", "expected an object {...}, got [1, 2]"),
]


@pytest.mark.parametrize("mutate, json_path, message", REFUSALS, ids=[r[1] or "top" for r in REFUSALS])
def test_refusals_name_the_json_path(tmp_path, photos, mutate, json_path, message):
    data = mutate(copy.deepcopy(minimal_dict()))
    path = write_json(tmp_path / "bad.rephoto", data)
    with pytest.raises(SessionError) as info:
        load(path)
    exc = info.value
    assert exc.json_path == json_path
    where = f"{json_path}: " if json_path else ""
    assert str(exc).startswith(f"Cannot open the session 'bad.rephoto': {where}{message}")
    assert "\n" not in str(exc) and str(exc).endswith(".")
    assert exc.path == path
    assert isinstance(exc, RephotoError)


def test_not_a_number_is_refused(tmp_path, photos):
    text = json.dumps(minimal_dict()).replace("[30, 4]", "[NaN, 4]", 1)
    (tmp_path / "nan.rephoto").write_text(text)
    with pytest.raises(SessionError) as info:
        load(tmp_path / "nan.rephoto")
    assert info.value.json_path == "lines[0].moving[1]"


def test_the_first_problem_is_the_one_reported(tmp_path, photos):
    data = minimal_dict()
    data["lines"][1]["moving"] = "x"
    data["lines"][3]["moving"] = "y"
    data["method"]["border"] = "nope"
    with pytest.raises(SessionError) as info:
        load(write_json(tmp_path / "two.rephoto", data))
    assert info.value.json_path == "lines[1].moving"


def test_broken_json_gives_line_and_column(tmp_path):
    text = '{\n  "format": "rephoto-session",\n  "version": 1,,\n}\n'
    (tmp_path / "broken.rephoto").write_text(text)
    with pytest.raises(SessionError) as info:
        load(tmp_path / "broken.rephoto")
    assert (info.value.line, info.value.column) == (3, 16)
    assert "line 3, column 16" in str(info.value) and "'broken.rephoto'" in str(info.value)


@pytest.mark.parametrize(
    "content, message",
    [
        (b"", "it is not valid JSON (Expecting value at line 1, column 1)"),
        (b"\xff\xfe{}", "it is not UTF-8 text"),
        (b"[" * 100000 + b"]" * 100000, "nested too deeply"),
    ],
)
def test_unreadable_files(tmp_path, content, message):
    (tmp_path / "x.rephoto").write_bytes(content)
    with pytest.raises(SessionError, match=message.replace("(", r"\(").replace(")", r"\)")):
        load(tmp_path / "x.rephoto")


def test_missing_session_file_folder_and_huge_file(tmp_path, monkeypatch):
    with pytest.raises(SessionError, match=rf"'nope\.rephoto': there is no such file in {tmp_path}"):
        load(tmp_path / "nope.rephoto")
    (tmp_path / "dir.rephoto").mkdir()
    with pytest.raises(SessionError, match="it is a folder"):
        load(tmp_path / "dir.rephoto")
    monkeypatch.setattr(sm, "MAX_FILE_BYTES", 100)
    (tmp_path / "big.rephoto").write_text(" " * 2_000_000 + "{}")
    with pytest.raises(SessionError, match="too large to be a session file"):
        load(tmp_path / "big.rephoto")


# --- building sessions in code ---------------------------------------------------------------------


def test_new_session_defaults(photos):
    s = Session.new(*photos)
    assert s.method == Method() and s.method.name == "auto"  # issue 10: the per-session choice
    assert (s.method.alpha, s.method.beta, s.method.cells, s.method.border) == (1.0, 1e-3, 60, "free")
    assert s.line_pairs == () and s.point_pairs == () and s.version == 2 and s.mode == "rephoto"


def test_new_sessions_are_auto_but_files_without_a_method_stay_aaap(photos, tmp_path):
    """A missing method (or method name) meant AAAP before ``auto`` existed, and still does; a new
    session is saved naming ``auto``, and a file naming a method keeps it."""
    ref, mov = photos
    base = {"format": "rephoto-session", "version": 1, "reference": {"path": str(ref)}, "moving": {"path": str(mov)}}
    for method in (None, {}, {"cells": 40}):
        data = dict(base) if method is None else {**base, "method": method}
        path = tmp_path / f"old{len(str(method))}.rephoto.json"
        path.write_text(json.dumps(data))
        assert load(path).method.name == "aaap"
        assert load(path).method == Method.from_preset("aaap", cells=(method or {}).get("cells", 60))
    new = tmp_path / "new.rephoto.json"
    save(Session.new(ref, mov), new)
    assert json.loads(new.read_text())["method"]["name"] == "auto" and load(new).method == Method()
    named = tmp_path / "named.rephoto.json"
    named.write_text(json.dumps({**base, "method": {"name": "homography"}}))
    assert load(named).method.name == "homography"


def test_method_values_are_checked_with_their_json_path():
    with pytest.raises(SessionError) as info:
        Method(beta=-1.0)
    assert info.value.json_path == "method.beta"
    with pytest.raises(SessionError) as info:
        Method(border="rubber")
    assert info.value.json_path == "method.border"
    with pytest.raises(SessionError) as info:
        Method.from_preset("nonsense")
    assert info.value.json_path == "method.name"
    mv = Method.from_preset("mean-value", cells=30)
    assert (mv.alpha, mv.beta, mv.cells) == (pytest.approx(preset("mean-value").alpha), 0.25, 30)


def test_ids_are_unique_among_lines_and_points(photos):
    line = LinePair(((0, 0), (5, 5)), ((0, 0), (5, 5)), id=7)
    with pytest.raises(SessionError) as info:
        Session(*photos, line_pairs=(line,), point_pairs=(PointPair((1, 1), (1, 1), id=7),))
    assert info.value.json_path == "points[0].id"
    # 7 and "7" are different ids, as they are in JSON
    Session(*photos, line_pairs=(line,), point_pairs=(PointPair((1, 1), (1, 1), id="7"),))


def test_pairs_must_be_pairs(photos):
    with pytest.raises(SessionError, match=r"lines\[0\]: expected a LinePair, got PointPair"):
        Session(*photos, line_pairs=(PointPair((1, 1), (1, 1), id=1),))


def test_edit_helpers(photos):
    """The app's one edit API (app.model.edits) on core sessions; Session has no shorthands."""
    a = LinePair(((0, 0), (5, 5)), ((0, 0), (5, 5)), id="a")
    b = LinePair(((1, 0), (5, 9)), ((1, 0), (5, 9)), id="b")
    s = edits.put_pair(edits.put_pair(Session.new(*photos), a), b)
    a2 = replace(a, reference=((1, 1), (6, 6)))
    assert edits.put_pair(s, a2).line_pairs == (a2, b)  # replaced in place
    assert edits.remove_pair(s, "a").line_pairs == (b,)
    assert edits.remove_pair(s, "zz") == s  # nothing of that id: nothing changes
    p = PointPair((2, 2), (3, 3), id=5)
    s = edits.put_pair(s, p)
    assert s.find(5) == p and s.find("b") == b and s.find("nothing") is None
    assert edits.put_pair(s, replace(p, enabled=False)).enabled_pairs() == (a, b)
    assert edits.remove_pair(s, 5).point_pairs == ()
    assert edits.set_method(s, beta=1e-2, cells=30).method == Method(beta=1e-2, cells=30)
    assert dict(edits.set_view(s, {"zoom": 2}).view) == {"zoom": 2}
    assert s.pairs == (a, b, p)


def test_sessions_are_values(photos):
    view = {"zoom": 1, "inner": {"x": 1}}
    s = edits.set_view(Session.new(*photos), view)
    view["zoom"] = 99
    view["inner"]["x"] = 99
    assert dict(s.view) == {"zoom": 1, "inner": {"x": 1}}  # copied, not shared
    with pytest.raises(TypeError):
        s.view["zoom"] = 3
    with pytest.raises(AttributeError):
        s.method = Method()  # frozen
    assert replace(s, view={}) == replace(Session.new(*photos), view={})


def test_warnings_do_not_count_for_equality(photos):
    s = Session.new(*photos)
    assert replace(s, warnings=("from a newer version",)) == s


# --- saving ----------------------------------------------------------------------------------------------


@pytest.fixture
def saved(tmp_path, photos):
    path = tmp_path / "job.rephoto"
    save(rich_session(*photos), path)
    return path, path.read_bytes()


def test_failed_rename_keeps_the_old_file_and_leaves_no_temp(tmp_path, photos, saved, monkeypatch):
    path, before = saved

    def fail(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(SessionError, match=r"Cannot save the session 'job\.rephoto': No space left on device\."):
        save(Session.new(*photos), path)
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def test_write_failing_midway_keeps_the_old_file_and_leaves_no_temp(tmp_path, photos, saved, monkeypatch):
    path, before = saved
    real_open = open
    written = []

    class HalfDisk:
        """A file that accepts half of what it is given, then reports a full disk."""

        def __init__(self, f):
            self.f = f

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            written.append(len(data) // 2)
            raise OSError(28, "No space left on device")

        def __getattr__(self, name):
            return getattr(self.f, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    monkeypatch.setattr(atomic, "open", lambda *a, **k: HalfDisk(real_open(*a, **k)), raising=False)
    with pytest.raises(SessionError, match="No space left on device"):
        save(Session.new(*photos), path)
    assert written and written[0] > 0  # the temporary file really was half written
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def test_interrupted_sync_keeps_the_old_file(tmp_path, photos, saved, monkeypatch):
    path, before = saved

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save(Session.new(*photos), path)
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def test_json_failure_keeps_the_old_file(tmp_path, photos, saved, monkeypatch):
    path, before = saved

    def broken(*args, **kwargs):
        raise ValueError("encoder broke")

    monkeypatch.setattr(sm.json, "dumps", broken)
    with pytest.raises(SessionError, match="encoder broke"):
        save(Session.new(*photos), path)
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def test_values_json_cannot_store_are_refused_before_writing(tmp_path, photos, saved):
    path, before = saved
    for view in ({"when": {1, 2}}, {"zoom": float("nan")}):
        with pytest.raises(SessionError, match="JSON cannot store"):
            save(edits.set_view(Session.new(*photos), view), path)
    assert path.read_bytes() == before and leftovers(tmp_path) == []


def test_ids_json_cannot_store_are_refused(tmp_path, photos):
    s = edits.put_pair(Session.new(*photos), LinePair(((0, 0), (5, 5)), ((0, 0), (5, 5)), id=(1, 2)))
    with pytest.raises(SessionError) as info:
        save(s, tmp_path / "t.rephoto")
    assert info.value.json_path == "lines[0].id"
    assert not (tmp_path / "t.rephoto").exists()


def test_a_read_only_session_is_not_replaced(tmp_path, photos, saved):
    path, before = saved
    os.chmod(path, 0o444)
    with pytest.raises(SessionError, match=r"'job\.rephoto': the file is read-only\."):
        save(Session.new(*photos), path)
    assert path.read_bytes() == before


def test_save_into_a_missing_folder(tmp_path, photos):
    with pytest.raises(SessionError, match="does not exist"):
        save(Session.new(*photos), tmp_path / "no" / "where.rephoto")


def test_saving_through_a_symlink_keeps_the_link_and_the_paths(tmp_path, photos):
    (tmp_path / "real").mkdir()
    target = tmp_path / "real" / "job.rephoto"
    save(Session.new(*photos), target)
    link = tmp_path / "link.rephoto"
    link.symlink_to(target)
    save(rich_session(*photos), link)
    assert link.is_symlink()
    assert load(link) == rich_session(*photos) == load(target)


# --- solving ----------------------------------------------------------------------------------------------


def test_grid_uses_the_header_only(tmp_path, photos, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("decoded a photo")

    monkeypatch.setattr(cv2, "imdecode", boom)
    s = edits.set_method(Session.new(*photos), cells=20)
    assert s.grid() == Grid.for_image(80, 60, cells=20)


def test_solve_needs_the_moving_photo(tmp_path, photos):
    s = Session.new(*photos)
    photos[1].unlink()
    with pytest.raises(PhotoError, match=r"'now\.png'"):
        solve_session(s)


def test_warper_is_reused_only_when_it_fits(photos):
    s = Session.new(*photos)
    w = s.warper()
    assert (w.alpha, w.beta, w.border, w.samples_per_cell) == (1.0, 1e-3, "free", 1.0)
    assert s.warper(reuse=w) is w
    for changed in (edits.set_method(s, beta=1e-2), edits.set_method(s, cells=30), edits.set_method(s, border="fixed"),
                    edits.set_method(s, samples_per_cell=2.0), edits.relink(s, "moving", photos[0])):
        other = changed.warper(reuse=w)
        assert other is not w
        assert other.grid == changed.grid() and other.beta == changed.method.beta


@pytest.mark.skipif(not DOGMAN.is_dir(), reason=f"HPatches dogman photos not found at {DOGMAN}")
def test_solve_on_a_real_pair_meets_every_pair(tmp_path):
    """Pairs built from the ground-truth homography: the warp must meet them all."""
    h12 = np.loadtxt(DOGMAN / "H_1_2")  # maps photo 1 (reference) to photo 2 (moving)
    to_ref = np.linalg.inv(h12)

    def ref(p):
        q = to_ref @ np.array([p[0], p[1], 1.0])
        return float(q[0] / q[2]), float(q[1] / q[2])

    s = Session.new(DOGMAN / "1.ppm", DOGMAN / "2.ppm")
    segments = [((100, 80), (600, 90)), ((120, 450), (650, 430)), ((80, 100), (90, 480)), ((700, 60), (710, 500))]
    for k, (a, b) in enumerate(segments):
        s = edits.put_pair(s, LinePair((a, b), (ref(a), ref(b)), "flexible", id=k + 1))
    s = edits.put_pair(s, LinePair(((300, 200), (500, 260)), (ref((300, 200)), ref((500, 260))), "linear", id="lin"))
    s = edits.put_pair(s, LinePair(((400, 100), (402, 400)), None, "vertical", id="off", enabled=False))
    for k, p in enumerate([(200, 200), (600, 350), (400, 300)]):
        s = edits.put_pair(s, PointPair(p, ref(p), id=f"p{k}"))
    save(s, tmp_path / "dogman.rephoto")
    s = load(tmp_path / "dogman.rephoto")
    s = replace(s, method=Method.from_preset("aaap"))  # the grid solve, compared with a Warper by hand

    warp = solve_session(s).grid_warp
    assert warp is not None
    assert warp.grid == Grid.for_image(788, 522, cells=60)
    assert set(warp.residuals) == {1, 2, 3, 4, "lin", "p0", "p1", "p2"}  # the disabled line is not used
    assert max(warp.residuals.values()) < 1e-5
    # independent of the solver's own bookkeeping: map the pairs with the warp
    moving = np.array([p.moving for p in s.point_pairs])
    np.testing.assert_allclose(warp(moving), [p.reference for p in s.point_pairs], atol=1e-5)
    ends = np.array([pt for p in s.line_pairs if p.enabled for pt in p.moving])
    refs = np.array([pt for p in s.line_pairs if p.enabled for pt in p.reference])
    np.testing.assert_allclose(warp(ends), refs, atol=1e-5)
    # the same as building everything by hand
    by_hand = Warper(Grid.for_image(788, 522, cells=60), 1.0, 1e-3).solve(s.enabled_pairs())
    np.testing.assert_allclose(warp.vertices, by_hand.vertices, atol=1e-9)
    # and a kept warper gives the same answer
    w = s.warper()
    np.testing.assert_allclose(w.solve(s.enabled_pairs()).vertices, warp.vertices, atol=1e-9)


def test_on_line_kind_round_trips(tmp_path):
    from asapcore import LinePair
    from asapcore.io.session import load, save

    src = Path(__file__).resolve().parents[1] / "resources" / "demo" / "demo.rephoto.json"
    s = load(src)
    first = s.line_pairs[0]
    s = edits.put_pair(s, LinePair(first.moving, first.reference, kind="on-line", id=first.id))
    out = tmp_path / "s.rephoto.json"
    save(s, out)
    again = load(out)
    assert again.find(first.id).kind == "on-line"
    assert '"kind": "on-line"' in out.read_text()
