"""What a photographer's trial of the app under Xvfb found confusing, through the widgets used."""
from __future__ import annotations

import pytest
from conftest import moving_point
from gui_helpers import open_new_session, wait_for_state

from asapcore import LinePair

pytestmark = pytest.mark.gui


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]


def test_the_chosen_row_shows_only_while_the_method_is_auto(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    panel = window.method_panel
    assert panel.method.currentData() == "auto" and panel.auto_choice.isVisible()
    assert panel.auto_choice.text()  # what auto chose
    panel.method.setCurrentIndex(panel.method.findData("aaap"))  # the person picks AAAP in the list
    wait_for_state(qtbot, window)
    assert window.model.session.method.name == "aaap"
    assert not panel.auto_choice.isVisible()  # no empty "Chosen" row under AAAP
    window.act_undo.trigger()  # back to auto: the row and its choice are back
    wait_for_state(qtbot, window)
    assert panel.method.currentData() == "auto" and panel.auto_choice.isVisible()
    qtbot.waitUntil(lambda: panel.auto_choice.text() not in ("", "choosing\u2026"), timeout=60000)


def test_the_perspective_toolbar_stays_put_as_edits_are_made(qtbot, window, tmp_path):
    import cv2
    from PySide6.QtCore import Qt
    from PySide6.QtTest import QTest
    from PySide6.QtWidgets import QToolBar

    from asapcore.perspective.keystone import facade, keystone

    photo = tmp_path / "leaning.png"
    cv2.imwrite(str(photo), keystone(facade(1280, 960), (640, 480), pitch=-15).photo[:, :, ::-1])
    window.ask_path = lambda *a, **k: str(photo)
    left = Qt.MouseButton.LeftButton
    QTest.mouseClick(window.welcome.new_perspective_button, left,
                     pos=window.welcome.new_perspective_button.rect().center())
    qtbot.waitUntil(lambda: len(window.perspective_windows) == 1, timeout=60000)
    win = window.perspective_windows[0]
    win.ask_unsaved = lambda: "discard"
    qtbot.waitExposed(win, timeout=60000)
    qtbot.waitUntil(lambda: len(win.state.suggestions) > 3, timeout=60000)
    tb = win.findChild(QToolBar, "perspective_toolbar")
    undo = tb.widgetForAction(tb.actions()[0])  # the toolbar starts with Undo
    export = tb.widgetForAction(win.act_export)
    before = (undo.text(), undo.geometry(), export.geometry(), export.isVisible())
    assert not undo.isEnabled()
    button = tb.widgetForAction(win.act_verticals)
    QTest.mouseClick(button, left, pos=button.rect().center())  # "Make Verticals Vertical" on the toolbar
    assert win.state.session.line_pairs  # the edit was made...
    assert undo.isEnabled() and "Make verticals vertical" in undo.toolTip()  # ...the button offers it back
    assert (undo.text(), undo.geometry(), export.geometry(), export.isVisible()) == before  # nothing moved
    QTest.mouseClick(undo, left, pos=undo.rect().center())
    assert win.state.session.line_pairs == ()
    win.close()
