"""The Qt-free half of the app: session model, pure edits, and canvas logic fed with Pointer values."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from app.model import core, edits
from app.model.interaction import CanvasController, Pointer, nearest_on_segments, snap_point
from app.model.model import LoadedPhoto, Selection, SessionModel, ViewOptions
from asapcore import LinePair, PointPair


def _session(lines=(), points=()):
    s = core.Session.new("/nowhere/ref.png", "/nowhere/mov.png")
    from dataclasses import replace

    return replace(s, line_pairs=tuple(lines), point_pairs=tuple(points))


def _photo(w, h):
    return LoadedPhoto("x.png", None, np.zeros((h, w, 3), np.uint8))


def _model(session, w=400, h=300):
    m = SessionModel()
    m.open(session, "/tmp/x.rephoto.json")
    m.set_photo("reference", _photo(w, h))
    m.set_photo("moving", _photo(w, h))
    return m


def _pair(i, a, b, ra=None, rb=None, kind="flexible"):
    return LinePair(moving=(a, b), reference=(ra or a, rb or b), id=i, kind=kind)


def test_model_does_not_import_qt():
    import subprocess

    code = ("import sys; import app.model.model, app.model.edits, app.model.interaction, app.model.solving, app.model.events, app.launcher; "
            "print(any(m.startswith('PySide6') for m in sys.modules))")
    root = Path(__file__).resolve().parents[2]  # `app` is the checkout's folder: import it from there, wherever pytest runs
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=root, timeout=300)
    assert out.stdout.strip() == "False"


def test_events_announce_session_and_dirty():
    s0 = _session()
    m = SessionModel()
    seen, dirty = [], []
    m.events.session.connect(lambda s, phase: seen.append(phase))
    m.events.dirty.connect(dirty.append)
    m.open(s0, "/tmp/a.rephoto.json")
    assert not m.dirty
    s1 = edits.add_pair(s0, _pair(1, (0, 0), (10, 0)))
    m.set_session(s1, "changing")
    m.set_session(s1, "changed")
    assert seen == ["changed", "changing", "changed"]
    assert m.dirty and dirty == [True]
    m.set_session(s0)  # back to what is saved
    assert not m.dirty and dirty == [True, False]
    from dataclasses import replace

    m.set_session(replace(s0, view={"zoom": 3}))  # the view is not user work
    assert not m.dirty


def test_selection_dropped_when_pair_goes():
    s = edits.add_pair(_session(), _pair(1, (0, 0), (10, 0)))
    m = _model(s)
    m.select(Selection(1, "moving", 0))
    m.set_session(edits.remove_pair(s, 1))
    assert m.selection is None


def test_edits_are_pure_and_ids_shared():
    s0 = _session([_pair(1, (0, 0), (10, 0))], [PointPair((5, 5), (6, 6), id=4)])
    assert edits.next_id(s0) == 5
    s1 = edits.move_parts(s0, [(1, "reference", 1, (12.0, 3.0))])
    assert s0.line_pairs[0].reference[1] == (10.0, 0.0)
    assert s1.line_pairs[0].reference[1] == (12.0, 3.0)
    s2 = edits.translate_pair(s1, 4, "moving", (1, 2))
    assert s2.point_pairs[0].moving == (6.0, 7.0)
    s3 = edits.set_kind(s2, 1, "angle")
    assert s3.line_pairs[0].kind == "angle"
    assert s3.line_pairs[0].angle == pytest.approx(edits.segment_angle(s3.line_pairs[0].reference))
    with pytest.raises(ValueError):
        edits.add_pair(s3, _pair(4, (0, 0), (1, 1)))


def test_view_options_validate_and_announce():
    o = ViewOptions()
    seen = []
    o.events.changed.connect(lambda n, v: seen.append((n, v)))
    o.mode = "swipe"
    o.mode = "swipe"
    assert seen == [("mode", "swipe")]
    with pytest.raises(ValueError):
        o.mode = "sideways"
    with pytest.raises(AttributeError):
        o.colour = 1


def test_snap_to_endpoint_and_detected_line():
    s = _session([_pair(1, (100, 100), (200, 100))])
    (p, what) = snap_point(s, "moving", (103, 98), tol=6)
    assert what == "endpoint" and p == (100.0, 100.0)
    (p, what) = snap_point(s, "moving", (103, 98), tol=6, exclude={(1, 0)})
    assert what is None
    segs = np.array([[0.0, 50.0, 300.0, 50.0]])
    assert nearest_on_segments((150, 53), segs, 5) == (150.0, 50.0)
    assert nearest_on_segments((2, 52), segs, 5) == (0.0, 50.0)
    (p, what) = snap_point(s, "moving", (150, 53), tol=5, detected=segs)
    assert what == "line" and p == (150.0, 50.0)


class _Stack:
    def __init__(self, model):
        self.model = model
        self.commands = []

    def __call__(self, before, after, text, key):
        self.commands.append((before, after, text, key))
        self.model.set_session(after, "changed")


def test_controller_draw_drag_nudge_with_small_events():
    m = _model(_session())
    stack = _Stack(m)
    phases = []
    m.events.session.connect(lambda s, ph: phases.append(ph))
    c = CanvasController(m, ViewOptions(), "moving", stack)
    # draw: press, moves, release -> one command; the counterpart is proposed (identity scale here)
    c.press(Pointer(50, 60))
    for x in (60, 90, 150):
        c.move(Pointer(x, 62))
    c.release(Pointer(150, 62))
    assert len(stack.commands) == 1 and stack.commands[0][2] == "Add line pair 1"
    pair = m.session.line_pairs[0]
    assert pair.moving == ((50.0, 60.0), (150.0, 62.0))
    assert pair.reference == pair.moving
    assert "changing" in phases and phases[-1] == "changed"
    # drag the second endpoint: live updates, one command with the handle as merge key
    c.press(Pointer(150, 62))
    c.move(Pointer(170, 80))
    c.move(Pointer(180, 90))
    c.release(Pointer(180, 90))
    assert m.session.line_pairs[0].moving[1] == (180.0, 90.0)
    assert stack.commands[-1][3] == ("move", 1, "moving", 1)
    # nudge the selected endpoint
    c.nudge(0.1, 0)
    assert m.session.line_pairs[0].moving[1] == pytest.approx((180.1, 90.0))
    # a click on empty canvas clears the selection, adds nothing
    c.press(Pointer(300, 250))
    c.release(Pointer(300, 250))
    assert m.selection is None and len(m.session.line_pairs) == 1


def test_controller_common_vertex_moves_together_and_alt_detaches():
    s = _session([_pair(1, (10, 10), (100, 10)), _pair(2, (10, 10), (10, 100))])
    m = _model(s)
    stack = _Stack(m)
    c = CanvasController(m, ViewOptions(), "moving", stack)
    c.press(Pointer(10, 10))
    c.move(Pointer(20, 25))
    c.release(Pointer(20, 25))
    a, b = m.session.line_pairs
    assert a.moving[0] == b.moving[0] == (20.0, 25.0)
    assert len(stack.commands) == 1
    c.press(Pointer(20, 25, alt=True))
    c.move(Pointer(40, 25, alt=True))
    c.release(Pointer(40, 25, alt=True))
    a, b = m.session.line_pairs
    assert {a.moving[0], b.moving[0]} == {(40.0, 25.0), (20.0, 25.0)}


def test_controller_snaps_new_endpoint_and_clamps_to_photo():
    s = _session([_pair(1, (10, 10), (100, 10))])
    m = _model(s, 400, 300)
    stack = _Stack(m)
    c = CanvasController(m, ViewOptions(), "moving", stack)
    c.press(Pointer(103, 13))  # near the endpoint of pair 1 -> it starts a drag of that endpoint
    c.release(Pointer(103, 13))
    assert m.selection == Selection(1, "moving", 1)
    c.press(Pointer(200, 200))
    c.move(Pointer(350, 250))
    c.move(Pointer(102, 12))  # ends near pair 1's endpoint: snapped exactly
    c.release(Pointer(102, 12))
    assert m.session.line_pairs[1].moving == ((200.0, 200.0), (100.0, 10.0))
    c.press(Pointer(50, 200))
    c.move(Pointer(900, 900))
    c.release(Pointer(900, 900))
    assert m.session.line_pairs[2].moving[1] == (399.5, 299.5)


def test_escape_cancels_a_drag():
    s = _session([_pair(1, (10, 10), (100, 10))])
    m = _model(s)
    stack = _Stack(m)
    c = CanvasController(m, ViewOptions(), "reference", stack)
    c.press(Pointer(100, 10))
    c.move(Pointer(150, 50))
    assert m.session.line_pairs[0].reference[1] == (150.0, 50.0)
    assert c.cancel()
    assert m.session is s and stack.commands == []


def test_direction_kinds_have_nothing_to_edit_on_the_reference_side():
    s = _session([_pair(1, (10, 10), (10, 100), (12, 11), (14, 99))])
    v = edits.set_kind(s, 1, "vertical")
    assert edits.pair_points(v.line_pairs[0], "reference") is None
    assert edits.pair_points(v.line_pairs[0], "moving") == [(10.0, 10.0), (10.0, 100.0)]
    back = edits.set_kind(v, 1, "flexible")
    assert back.line_pairs[0].reference == ((12.0, 11.0), (14.0, 99.0))  # kept while vertical
    a = edits.set_kind(s, 1, "angle")
    assert edits.pair_points(a.line_pairs[0], "reference") is not None
    moved = edits.move_parts(a, [(1, "reference", 1, (100.0, 11.0))])
    assert moved.line_pairs[0].angle == pytest.approx(0.0, abs=1e-9)  # dragging it sets the angle
