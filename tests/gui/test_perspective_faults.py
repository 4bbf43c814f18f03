"""Two faults of the perspective window found by the audit, through what a person uses.

- "Reject all" pressed while the opening line detection still runs: the suggestions came back when
  the detection landed.  They stay rejected now; an explicit Suggest Segments looks again.
- Closing the main window stopped its perspective windows' threads but left those windows open
  (dead: no solve would ever come back).  Closing now asks about unsaved perspective work (Save /
  Discard / Cancel; Cancel keeps everything open) and closes them.
"""
from __future__ import annotations

import threading

import cv2
import pytest
from gui_helpers import SLOW_MS, open_from_welcome
from journey_helpers import on_next_modal, press_button
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from app.model import core
from app.qt import perspective_edits
from asapcore.perspective.keystone import facade, keystone

pytestmark = pytest.mark.gui

LEFT = Qt.MouseButton.LeftButton


@pytest.fixture
def photo_path(tmp_path):
    p = tmp_path / "leaning.png"
    cv2.imwrite(str(p), keystone(facade(1280, 960), (640, 480), pitch=-15).photo[:, :, ::-1])
    return str(p)


def _open(qtbot, window, photo_path):
    """A perspective window opened from the welcome page's button; its unsaved-work question
    is left to the real dialog (these tests press its buttons)."""
    return open_from_welcome(qtbot, window, photo_path, discard_unsaved=False)


def _click(button) -> None:
    QTest.mouseClick(button, LEFT, pos=button.rect().center())


def test_reject_all_before_detection_lands_keeps_the_suggestions_rejected(qtbot, window, photo_path, monkeypatch):
    gate, found = threading.Event(), []
    real = perspective_edits.propose

    def held(display):  # the opening detection waits until the test has pressed "Reject all"
        assert gate.wait(SLOW_MS / 1000)
        out = real(display)
        found.append(len(out))
        return out

    monkeypatch.setattr(perspective_edits, "propose", held)
    win = _open(qtbot, window, photo_path)
    win.ask_unsaved = lambda: "discard"
    detecting = win.jobs.running("detect")
    assert len(detecting) == 1 and win.state.suggestions == ()
    landed = []
    # queued after the window's own slot (connected first): when this runs, the window has seen it
    detecting[0].finished.connect(lambda: landed.append(True), Qt.ConnectionType.QueuedConnection)
    _click(win.reject_all_button)
    gate.set()
    qtbot.waitUntil(lambda: bool(landed), timeout=SLOW_MS)
    assert found and found[0] > 3  # the detection did find segments...
    assert win.state.suggestions == ()  # ...and they stay rejected
    assert win.suggestion_list.count() == 0
    assert win.errors == []
    # asking again is a new decision: Suggest Segments offers them, one undo step
    win.act_suggest.trigger()
    assert len(win.state.suggestions) > 3
    win.act_undo.trigger()
    assert win.state.suggestions == ()
    win.close()


def _corrected(qtbot, win) -> None:
    """Unsaved perspective work: the detected verticals made vertical (one undo step)."""
    qtbot.waitUntil(lambda: len(win.state.suggestions) > 3, timeout=SLOW_MS)
    win.act_verticals.trigger()
    assert win.state.session.line_pairs and win.dirty


def _answer(text: str, seen: list):
    def handler(dlg):
        seen.append((dlg.windowTitle(), dlg.text() if hasattr(dlg, "text") else ""))
        press_button(dlg, text)
    return handler


def test_quitting_the_main_window_asks_about_perspective_work_and_closes_its_windows(
        qtbot, window, photo_path, tmp_path):
    win = _open(qtbot, window, photo_path)
    _corrected(qtbot, win)
    quit_action = window.act_quit
    # Cancel: everything stays open and alive
    seen: list = []
    asked = on_next_modal(_answer("Cancel", seen))
    quit_action.trigger()
    if asked["error"]:
        raise asked["error"]
    assert asked["seen"] is not None, "quitting did not ask about the unsaved perspective correction"
    assert "perspective" in seen[0][1]
    assert window.isVisible() and win.isVisible() and window.perspective_windows == [win]
    assert win.worker.isRunning()  # the window still solves
    before = win.last_request_id
    win.act_undo.trigger()
    qtbot.waitUntil(lambda: win.result is not None and win.shown_id == win.last_request_id > before, timeout=SLOW_MS)
    win.act_redo.trigger()
    # Save: the correction is written, then both windows close
    target = tmp_path / "corrected.rephoto.json"
    win.ask_path = lambda *a, **k: str(target)
    seen.clear()
    asked = on_next_modal(_answer("Save", seen))
    quit_action.trigger()
    if asked["error"]:
        raise asked["error"]
    assert asked["seen"] is not None
    assert target.exists()
    assert core.load_session(target).line_pairs == win.state.session.line_pairs
    assert not win.isVisible() and not window.isVisible()
    assert window.perspective_windows == []
    assert not win.worker.isRunning() and not win.jobs_running()


def test_quitting_with_two_perspective_windows_discard_one_cancel_the_other_keeps_both(
        qtbot, window, photo_path, tmp_path):
    first = _open(qtbot, window, photo_path)
    _corrected(qtbot, first)
    window.ask_path = lambda *a, **k: photo_path
    QTest.mouseClick(window.welcome.new_perspective_button, LEFT,
                     pos=window.welcome.new_perspective_button.rect().center())
    qtbot.waitUntil(lambda: len(window.perspective_windows) == 2, timeout=SLOW_MS)
    second = window.perspective_windows[1]
    qtbot.waitExposed(second, timeout=SLOW_MS)
    _corrected(qtbot, second)
    answers = iter(["discard", "cancel"])
    for w in (first, second):
        w.ask_unsaved = lambda: next(answers)
    window.close()
    assert first.isVisible() and second.isVisible() and window.isVisible()  # a Cancel keeps all of it
    assert first.dirty and second.dirty
    for w in (first, second):
        w.ask_unsaved = lambda: "discard"
    window.close()
    assert not first.isVisible() and not second.isVisible() and not window.isVisible()
    assert window.perspective_windows == []
