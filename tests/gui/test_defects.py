"""Defects found by driving the app as a photographer (issue 7), each through the user's path."""
from __future__ import annotations

import os

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, drag, line, mouse, open_focused_session, repainted, wait_for_state, wheel
from journey_helpers import (
    menu_action,
    on_next_modal,
    press_button,
    screen_pixels,
    toolbar_button,
)
from PySide6.QtCore import QPointF, Qt
from PySide6.QtTest import QTest

from asapcore import LinePair
from asapcore.io.photos import read_image

pytestmark = pytest.mark.gui

CTRL = Qt.KeyboardModifier.ControlModifier
SHIFT = Qt.KeyboardModifier.ShiftModifier
MIDDLE = Qt.MouseButton.MiddleButton


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345)),
                                        ((440, 80), (440, 320))], 1)]


@pytest.fixture
def aligned(qtbot, window, photos):
    return open_focused_session(qtbot, window, *photos, line_pairs=_pairs())


def _export_through_dialog(qtbot, win, trigger, out):
    """Open the export dialog with ``trigger()``, type ``out`` in its File field, press Export."""
    from PySide6.QtWidgets import QLineEdit

    def fill(dlg):
        fields = [e for e in dlg.findChildren(QLineEdit) if e.isVisible()]
        path_field = [e for e in fields if e.text().endswith((".png", ".tif", ".jpg"))][0]
        path_field.setText(out)
        press_button(dlg, "Export")

    state = on_next_modal(fill)
    trigger()
    qtbot.waitUntil(lambda: state["seen"] is not None, timeout=SLOW_MS)
    if state["error"]:
        raise state["error"]
    qtbot.waitUntil(lambda: getattr(win, "export_relay", None) is not None
                    and win.export_relay.outcome is not None, timeout=SLOW_MS)
    return win.export_relay.outcome


# --- 1. export from the menu and the shortcuts ------------------------------------------------------
def test_export_warped_from_the_file_menu(qtbot, aligned, tmp_path):
    win = aligned
    out = str(tmp_path / "menu_warped.png")
    outcome = _export_through_dialog(qtbot, win, menu_action(win, "File", "Export Warped Photo").trigger, out)
    assert outcome == ("ok", out), (outcome, win.errors)
    assert read_image(out).width == read_image(win.model.session.reference_path).width


@pytest.mark.parametrize("mods,name", [(CTRL, "warped"), (CTRL | SHIFT, "composite")])
def test_export_shortcuts(qtbot, aligned, tmp_path, mods, name):
    win = aligned
    out = str(tmp_path / f"key_{name}.png")
    outcome = _export_through_dialog(qtbot, win, lambda: QTest.keyClick(win, Qt.Key.Key_E, mods), out)
    assert outcome == ("ok", out), (outcome, win.errors)
    assert not win.errors
    assert os.path.getsize(out) > 0


def test_export_over_an_existing_file_asks_first(qtbot, aligned, tmp_path):
    win = aligned
    out = tmp_path / "there.png"
    out.write_bytes(b"keep me")
    asked = []
    win.ask_overwrite = lambda path: asked.append(path) or False
    def fill(dlg):
        from PySide6.QtWidgets import QLineEdit

        [e for e in dlg.findChildren(QLineEdit) if e.text().endswith(".png")][0].setText(str(out))
        press_button(dlg, "Export")

    state = on_next_modal(fill)
    menu_action(win, "File", "Export Composite").trigger()
    qtbot.waitUntil(lambda: state["seen"] is not None, timeout=SLOW_MS)
    assert asked == [str(out)]
    assert out.read_bytes() == b"keep me"


# --- 2. panning redraws ------------------------------------------------------------------------------
@pytest.mark.parametrize("how", ["middle", "space"])
def test_panning_changes_what_the_screen_shows(qtbot, aligned, how):
    win = aligned
    view = win.reference_view
    # zoom in, so that there is somewhere to pan to; the screen shows the zoomed view once painted
    repainted(qtbot, view, lambda: wheel(view, (240, 180), 480))
    before = screen_pixels(view.viewport())
    vp = view.viewport()
    start = QPointF(vp.width() / 2, vp.height() / 2)
    points = [start + QPointF(-15 * k, -8 * k) for k in range(11)]
    if how == "space":
        view.setFocus()
        QTest.keyPress(view, Qt.Key.Key_Space)
        button = Qt.MouseButton.LeftButton
    else:
        button = MIDDLE

    def pan():
        mouse(view, "press", None, button, at=points[0])
        for p in points[1:]:
            mouse(view, "move", None, button, at=p)
        mouse(view, "release", None, button, at=points[-1])
        if how == "space":
            QTest.keyRelease(view, Qt.Key.Key_Space)

    # the event loop runs until the view repaints (a pan that never repaints times out here)
    repainted(qtbot, view, pan)
    after = screen_pixels(view.viewport())
    changed = np.mean(np.any(before != after, axis=2))
    assert changed > 0.2, f"only {changed:.1%} of the viewport changed after a 150 px pan"
    assert len(win.model.session.line_pairs) == 4  # nothing drawn by the pan


# --- 3. clicks and drags outside the photo ----------------------------------------------------------
def test_a_click_in_the_margin_creates_nothing_and_says_so(qtbot, aligned):
    win = aligned
    toolbar_button(win, win.act_tool_point).click()
    assert win.options.tool == "point"
    for view in (win.reference_view, win.moving_view):
        wheel(view, (240, 180), -480)  # zoom out: grey margin all around
        qtbot.wait(50)
        before = win.model.session
        for xy in [(-40.0, 100.0), (100.0, -35.0), (view.photo_rect().right() + 30, 50.0)]:
            drag(view, [xy, xy])
        assert win.model.session == before
        assert "outside" in win.statusBar().currentMessage()
    # a click on the photo still places a pair
    drag(win.reference_view, [(100.0, 100.0), (100.0, 100.0)])
    assert len(win.model.session.point_pairs) == 1
    p = win.model.session.point_pairs[0]
    for side, (x, y) in (("reference", p.reference), ("moving", p.moving)):
        photo = win.model.photos[side]
        assert -0.5 <= x <= photo.width - 0.5 and -0.5 <= y <= photo.height - 0.5


def test_an_endpoint_dragged_off_the_photo_stays_on_its_edge(qtbot, aligned):
    win = aligned
    view = win.reference_view
    wheel(view, (240, 180), -480)
    qtbot.wait(50)
    start = (440.0, 320.0)  # pair 4's lower end on the reference side
    drag(view, line(start, (520.0, 420.0)))
    wait_for_state(qtbot, win)
    pair = [p for p in win.model.session.line_pairs if p.id == 4][0]
    photo = win.model.photos["reference"]
    end = pair.reference[1]
    assert end == pytest.approx((photo.width - 0.5, photo.height - 0.5))
