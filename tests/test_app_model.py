"""The app's Qt-free controller objects (issue 9): the document, the live solve's stale-result
rule, and which view option is saved where.  No Qt here: background work runs inline."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from app.model import core, edits
from app.model.document import Document
from app.model.live import LiveSolve
from app.model.model import SessionModel, ViewOptions
from app.model.view_state import read_preferences, session_options, session_view, write_preferences
from asapcore import LinePair


@pytest.fixture
def photos(tmp_path):
    core.write_image(tmp_path / "then.png", np.full((30, 40), 90, np.uint8))
    core.write_image(tmp_path / "now.png", np.full((60, 80, 3), 160, np.uint8))
    return str(tmp_path / "then.png"), str(tmp_path / "now.png")


def inline(fn, name, tag, on_ok, on_fail):
    """Runs a job at once (the Qt layer runs it on a thread and calls back on the GUI thread)."""
    try:
        value = fn(lambda f: None, lambda: False)
    except Exception as exc:
        if on_fail is not None:
            on_fail(tag, str(exc))
        return
    if on_ok is not None:
        on_ok(tag, value)


def test_the_document_loads_saves_and_relinks(photos, tmp_path):
    model = SessionModel()
    doc = Document(model, inline)
    failed = []
    doc.events.photo_failed.connect(lambda side, message: failed.append(side))
    line = LinePair(((5, 5), (30, 40)), ((2, 2), (20, 25)), id=1)
    missing = doc.start(edits.put_pair(doc.new_session(*photos), line), None)
    assert missing == {} and model.ready and failed == []
    assert model.photos["moving"].width == 80 and model.photos["reference"].height == 30
    assert doc.detected("moving") is not None  # (n, 4) segments, none in a flat photo
    assert model.dirty  # a new session holds unsaved work
    path = tmp_path / "s.rephoto.json"
    doc.save(str(path), {"mode": "difference"})
    assert not model.dirty and model.path == str(path)
    again = doc.read(str(path))
    assert again.find(1) == line and again.view["mode"] == "difference"
    # relinking the moving photo to a broken file keeps the pairs and says which photo failed
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not a png")
    model.set_session(doc.relinked("moving", str(broken)))
    assert failed == ["moving"] and model.session.find(1) == line
    assert str(model.session.moving_path) == str(broken)


def test_a_missing_photo_is_reported_not_loaded(photos, tmp_path):
    model = SessionModel()
    doc = Document(model, inline)
    session = doc.new_session(photos[0], str(tmp_path / "gone.png"))
    assert doc.start(session, None) == {"moving": tmp_path / "gone.png"}
    assert model.photos["moving"] is None and model.photos["reference"] is not None and not model.ready


@dataclass(frozen=True)
class _Result:
    request_id: int
    generation: int


def test_live_solve_shows_only_the_newest_result_of_the_open_session():
    sent = []
    live = LiveSolve(sent.append)
    first = live.submit(lambda rid, gen: _Result(rid, gen))
    second = live.submit(lambda rid, gen: _Result(rid, gen))
    assert (first, second) == (1, 2) and [r.request_id for r in sent] == [1, 2]
    assert live.accept(sent[1]) and not live.accept(sent[0])  # an older one after a newer: dropped
    assert live.is_shown(2, 0) and not live.is_shown(1, 0)
    live.new_generation()  # another session opened
    assert not live.accept(_Result(3, 0))  # a late result of the previous session
    assert live.accept(_Result(3, 1))
    live.close()
    assert live.submit(lambda rid, gen: _Result(rid, gen)) is None and len(sent) == 2


def test_each_view_option_has_one_owner() -> None:
    options = ViewOptions(mode="checker", opacity=0.3, show_mesh=True, linked=True)
    view = session_view(options, {"moving": (2.0, (10.0, 20.0))})
    assert view == {"mode": "checker", "opacity": 0.3, "swipe": 0.5, "checker_px": 64,
                    "moving_view": {"zoom": 2.0, "centre": [10.0, 20.0]}}
    stored: dict = {}
    write_preferences(options, stored.__setitem__)
    assert set(stored) == {"prefs/flicker_hz", "prefs/show_mesh", "prefs/show_residuals", "prefs/linked",
                           "prefs/snap", "prefs/loupe"}
    # an old settings file's comparison keys are not read back (the session owns them)
    stored.update({"prefs/mode": "difference", "prefs/opacity": 0.9, "prefs/show_mesh": "true"})
    back = read_preferences(stored.get)
    assert "mode" not in back and "opacity" not in back and back["show_mesh"] is True
    # old sessions: "checkerboard" is "checker"; unusable values fall back to the defaults
    assert session_options({"mode": "checkerboard", "opacity": "x", "show_mesh": True}) == {
        "mode": "checker", "opacity": 0.5, "swipe": 0.5, "checker_px": 64}
