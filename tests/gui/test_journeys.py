"""Journeys through the app using only what a person uses: menu entries found by their text,
shortcuts typed on the window, toolbar buttons, dialogs filled through their widgets, and real
mouse presses, moves and releases on the photo views (issue 7, journey tests)."""
from __future__ import annotations

import io
import os
import sys
import time

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, drag, line, mouse, repainted, wait_for_state, wheel
from journey_helpers import (
    all_menu_actions,
    dialog_ok,
    fill_file_dialog,
    menu_action,
    on_next_modal,
    press_button,
    screen_pixels,
    toolbar_button,
)
from PySide6.QtCore import QPointF, Qt, QTimer
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QCheckBox, QComboBox, QDoubleSpinBox, QLineEdit, QPushButton

from asapcore import cli
from asapcore.io.photos import read_image

pytestmark = pytest.mark.gui

CTRL = Qt.KeyboardModifier.ControlModifier

#: six reference segments on the generated facade: roof line, ground line, window edges
SEGMENTS = [((60.0, 62.0), (420.0, 62.0)), ((40.0, 100.0), (40.0, 300.0)), ((60.0, 345.0), (420.0, 345.0)),
            ((440.0, 90.0), (440.0, 310.0)), ((124.0, 80.0), (124.0, 300.0)), ((188.0, 204.0), (352.0, 204.0))]


def _shortcut(qtbot, win, key, mods=Qt.KeyboardModifier.NoModifier):
    """A shortcut typed on the window (which has to be the active one, as on a desktop)."""
    win.activateWindow()
    qtbot.waitUntil(win.isActiveWindow, timeout=SLOW_MS)
    QTest.keyClick(win, key, mods)


def _wait_modal(qtbot, state, timeout=SLOW_MS):
    qtbot.waitUntil(lambda: state["seen"] is not None, timeout=timeout)
    if state["error"]:
        raise state["error"]


def _new_session_from_the_menu(qtbot, win, photos):
    """File > New Session: the reference chosen with Browse (the file dialog), the moving one typed."""

    def fill(dlg):
        browse = [b for b in dlg.reference.findChildren(QPushButton) if "Browse" in b.text()][0]
        inner = on_next_modal(lambda fd: fill_file_dialog(fd, photos[0]), besides=dlg)
        QTimer.singleShot(0, browse.click)  # opens the (nested, modal) file dialog
        deadline = time.monotonic() + SLOW_MS / 1000

        def after():
            if inner["seen"] is None or dlg.reference.path() != photos[0]:
                if time.monotonic() < deadline:
                    QTimer.singleShot(25, after)
                return
            dlg.moving.edit.setText(photos[1])
            dialog_ok(dlg)

        QTimer.singleShot(25, after)

    state = on_next_modal(fill)
    menu_action(win, "File", "New Session").trigger()
    _wait_modal(qtbot, state)
    qtbot.waitUntil(lambda: win.model.ready, timeout=SLOW_MS)
    wait_for_state(qtbot, win)


def _draw_pair(qtbot, win, k, a, b):
    """Draw pair k in one view, then drag its proposed counterpart endpoints onto the truth."""
    draw_side = "moving" if k % 2 == 0 else "reference"
    other = "reference" if draw_side == "moving" else "moving"
    truth = {"reference": (a, b), "moving": (moving_point(a), moving_point(b))}
    before = {p.id for p in win.model.session.line_pairs}
    drag(win.views[draw_side], line(*truth[draw_side], steps=10))
    wait_for_state(qtbot, win)
    new = [p for p in win.model.session.line_pairs if p.id not in before]
    assert len(new) == 1, "one drag on empty canvas draws one pair"
    pid = new[0].id
    for part in (0, 1):
        pair = win.model.session.find(pid)
        start = getattr(pair, other)[part]
        drag(win.views[other], line(start, truth[other][part], steps=6), modifiers=Qt.KeyboardModifier.AltModifier)
        wait_for_state(qtbot, win)
    return pid, truth


def _export_from_the_menu(qtbot, win, entry, out, setup=None):
    def fill(dlg):
        if setup is not None:
            setup(dlg)
        [e for e in dlg.findChildren(QLineEdit) if e.isVisible() and e.text().endswith(".png")][0].setText(out)
        press_button(dlg, "Export")

    win.export_relay = None
    state = on_next_modal(fill)
    menu_action(win, "File", entry).trigger()
    _wait_modal(qtbot, state)
    qtbot.waitUntil(lambda: win.export_relay is not None and win.export_relay.outcome is not None, timeout=60000)
    return win.export_relay.outcome


def test_journey_new_draw_save_reopen_export(qtbot, window, photos, tmp_path):
    win = window
    _new_session_from_the_menu(qtbot, win, photos)
    assert str(win.model.session.reference_path) == os.path.abspath(photos[0])

    # draw six pairs, alternating views, and drag every proposed endpoint onto its place
    truths = {}
    for k, (a, b) in enumerate(SEGMENTS):
        pid, truth = _draw_pair(qtbot, win, k, a, b)
        truths[pid] = truth
    assert len(win.model.session.line_pairs) == 6
    for pid, truth in truths.items():
        pair = win.model.session.find(pid)
        for side in ("reference", "moving"):
            assert np.allclose(getattr(pair, side), truth[side], atol=0.75), (pid, side)
    assert win.undo_stack.count() == 6 * 3  # each drawing and each endpoint drag: one undo command

    # save with Ctrl+S: a new session asks where, through the app's (non-native) file dialog
    target = str(tmp_path / "journey.rephoto.json")
    state = on_next_modal(lambda dlg: fill_file_dialog(dlg, target))
    _shortcut(qtbot, win, Qt.Key.Key_S, CTRL)
    _wait_modal(qtbot, state)
    qtbot.waitUntil(lambda: os.path.exists(target) and not win.model.dirty, timeout=SLOW_MS)
    saved = win.model.session

    # close, then reopen from File > Open Recent
    menu_action(win, "File", "Close Session").trigger()
    assert win.model.session is None and win.stack.currentWidget() is win.welcome
    menu_action(win, "File", "Open Recent", "journey.rephoto.json").trigger()
    qtbot.waitUntil(lambda: win.model.ready, timeout=SLOW_MS)
    wait_for_state(qtbot, win)
    assert win.model.session.line_pairs == saved.line_pairs
    assert win.model.session.method == saved.method
    assert not win.model.dirty and win.model.path == os.path.abspath(target)

    # export the warped photo (transparent outside) and a blend composite through the menu ...
    warped_gui = str(tmp_path / "gui_warped.png")
    outcome = _export_from_the_menu(qtbot, win, "Export Warped Photo", warped_gui,
                                    lambda dlg: dlg.findChild(QCheckBox).setChecked(True))
    assert outcome == ("ok", warped_gui), (outcome, win.errors)

    def blend(dlg):
        dlg.findChildren(QComboBox)[0].setCurrentText("blend")
        dlg.findChild(QDoubleSpinBox).setValue(0.5)

    comp_gui = str(tmp_path / "gui_blend.png")
    outcome = _export_from_the_menu(qtbot, win, "Export Composite", comp_gui, blend)
    assert outcome == ("ok", comp_gui), (outcome, win.errors)
    assert not win.errors

    # ... and they are what the command line writes for the same session
    warped_cli, comp_cli = str(tmp_path / "cli_warped.png"), str(tmp_path / "cli_blend.png")
    err = io.StringIO()
    assert cli.main(["warp", target, "-o", warped_cli], io.StringIO(), err) == 0, err.getvalue()
    assert cli.main(["composite", target, "-o", comp_cli, "--mode", "blend", "--opacity", "0.5"],
                    io.StringIO(), err) == 0, err.getvalue()
    # (one export path, asapcore.io.export: the same pixels, not merely close ones)
    g, c = read_image(warped_gui).pixels, read_image(warped_cli).pixels
    assert g.shape == c.shape and g.shape[2] == 4 and np.array_equal(g, c)
    g, c = read_image(comp_gui).pixels, read_image(comp_cli).pixels
    assert g.shape == c.shape and np.array_equal(g, c)
    # and the warp really lines the photos up: the warped wall agrees with the vintage one
    ref = read_image(photos[0]).pixels.astype(float)
    warped = read_image(warped_gui).pixels.astype(float)
    inside = warped[..., 3] > 0
    inside[:70, :] = False
    assert np.abs(warped[..., :3] - ref)[inside].mean() < 12


def test_journey_pan_and_zoom_change_what_the_screen_shows(qtbot, window, photos):
    from gui_helpers import open_new_session

    open_new_session(qtbot, window, *photos)
    view = window.reference_view
    vp = view.viewport()
    shots = [screen_pixels(vp)]
    # each step waits for the view's next paint: what the screen holds after it is that step's picture
    repainted(qtbot, view, menu_action(window, "View", "Zoom In").trigger)
    shots.append(screen_pixels(vp))
    repainted(qtbot, view, lambda: wheel(view, (240, 180), 360))
    shots.append(screen_pixels(vp))
    start = QPointF(vp.width() / 2, vp.height() / 2)

    def pan():
        mouse(view, "press", None, Qt.MouseButton.MiddleButton, at=start)
        for k in range(1, 9):
            mouse(view, "move", None, Qt.MouseButton.MiddleButton, at=start + QPointF(12 * k, 6 * k))
        mouse(view, "release", None, Qt.MouseButton.MiddleButton, at=start + QPointF(96, 48))

    repainted(qtbot, view, pan)
    shots.append(screen_pixels(vp))
    repainted(qtbot, view, toolbar_button(window, window.act_fit).click)
    shots.append(screen_pixels(vp))
    def change(a, b):  # mean grey-level difference
        return float(np.abs(a.astype(int) - b.astype(int)).mean())

    for k, (before, after) in enumerate(zip(shots, shots[1:])):
        assert change(before, after) > 5, k
    if os.environ.get("REPHOTO_DUMP"):
        from PIL import Image

        for k, shot in enumerate(shots):
            Image.fromarray(shot).save(os.path.join(os.environ["REPHOTO_DUMP"], f"pan{k}.png"))
    assert change(shots[0], shots[-1]) < 2  # Fit shows the whole photo again (up to resampling)


def test_every_menu_and_toolbar_action_once(qtbot, window, photos, tmp_path, monkeypatch, request):
    """With a session open, every enabled action of every menu and toolbar is triggered once;
    any exception anywhere (slots included) fails the test.  Dialogs that open are dismissed."""
    from gui_helpers import open_new_session
    from PySide6.QtWidgets import QToolBar, QToolButton

    errors = []
    monkeypatch.setattr(sys, "excepthook", lambda *exc: errors.append(exc))

    def ours():
        """Our session, ready, with pair 1's endpoint selected by a click (every action enabled)."""
        s = window.model.session
        if s is None or str(s.reference_path) != os.path.abspath(photos[0]):
            window.ask_unsaved = lambda: "discard"
            open_new_session(qtbot, window, *photos, line_pairs=[])
            drag(window.moving_view, line(moving_point((60.0, 100.0)), moving_point((60.0, 300.0))))
            drag(window.moving_view, line(moving_point((100.0, 62.0)), moving_point((400.0, 62.0))))
        if not window.model.session.line_pairs:
            drag(window.moving_view, line(moving_point((60.0, 100.0)), moving_point((60.0, 300.0))))
        # solved (the overlay itself may be switched off by now)
        qtbot.waitUntil(lambda: window.model.ready and window.model.result is not None
                        and window.model.result.session is window.model.session, timeout=SLOW_MS)
        if window.model.selection is None:
            end = window.model.session.line_pairs[0].moving[0]
            mouse(window.moving_view, "press", end)
            mouse(window.moving_view, "release", end)

    ours()
    dismissed = []
    # the dismisser ends with this test: left polling, it would close a later test's dialogs
    dismissing = [True]
    request.addfinalizer(lambda: dismissing.clear())

    def dismiss():
        if not dismissing:
            return
        dlg = QApplication.activeModalWidget()
        if dlg is not None and dlg.isVisible():
            dismissed.append(dlg.windowTitle())
            dlg.close() if not hasattr(dlg, "reject") else dlg.reject()
        QTimer.singleShot(30, dismiss)

    QTimer.singleShot(30, dismiss)
    last = {"Quit", "Close Session"}
    entries = [(p, a) for p, a in all_menu_actions(window) if p[-1] not in last]
    toolbar = [a for tb in window.findChildren(QToolBar) for a in tb.actions()
               if isinstance(tb.widgetForAction(a), QToolButton)]
    triggered = []
    for path, action in entries + [((" toolbar",), a) for a in toolbar]:
        ours()
        if not action.isEnabled() or not action.isVisible():
            continue
        if path == (" toolbar",):
            toolbar_button(window, action).click()
        else:
            action.trigger()
        triggered.append(path[-1] if path != (" toolbar",) else action.text())
        qtbot.wait(20)
        qtbot.waitUntil(lambda: not window.jobs.running("export"), timeout=60000)
    for name in ("Close Session", "Quit"):
        menu_action(window, "File", name).trigger()
        triggered.append(name)
        qtbot.wait(50)
    window.export_relay = getattr(window, "export_relay", None)
    qtbot.waitUntil(lambda: not window.jobs.running(), timeout=SLOW_MS)
    assert not errors, [str(e[1]) for e in errors]
    assert not window.errors, window.errors
    assert len(triggered) >= 35, triggered
    for name in ("Export Warped Photo", "Export Composite", "About Rephoto", "Undo", "Delete Pair", "Vertical",
                 "Open the Demo Session", "Normalised", "Deformed Mesh", "Relink Moving Photo"):
        assert any(t.startswith(name) for t in triggered), (name, triggered)
    assert {"Export warped photo", "Export composite", "About Rephoto"} <= set(dismissed), dismissed


def test_journey_with_vertical_lines(qtbot, window, photos):
    """Two photos; the kind box set to vertical; two converging building edges drawn in the modern
    photo straighten to vertical in the warp, the flexible pairs pinning the rest."""
    from gui_helpers import open_new_session

    open_new_session(qtbot, window, *photos)
    for _k, (a, b) in enumerate(SEGMENTS[:1] + SEGMENTS[2:3]):  # roof and ground line, drawn as flexible pairs
        _draw_pair(qtbot, window, 0, a, b)
    combo = window.findChild(QComboBox, "new_kind_combo")
    combo.setCurrentIndex(combo.findText("vertical"))
    edges = [(moving_point((40.0, 90.0)), moving_point((40.0, 320.0))),
             (moving_point((440.0, 90.0)), moving_point((440.0, 320.0)))]
    for a, b in edges:
        drag(window.moving_view, line(a, b, steps=10))
        wait_for_state(qtbot, window)
    verticals = [p for p in window.model.session.line_pairs if p.kind == "vertical"]
    assert len(verticals) == 2
    warp = window.model.warp
    for p in verticals:
        (x0, _), (x1, _) = warp(np.asarray(p.moving, dtype=float))
        assert abs(x0 - x1) < 0.5, "a vertical line is vertical after the warp"
    assert window.findChild(type(window.error_label), "status_error").text() == ""
    # without the flexible pairs nothing pins size and position: the app says so, export refuses
    for p in [p for p in window.model.session.line_pairs if p.kind != "vertical"]:
        window.model.select(None)
        mid = np.mean(np.asarray(p.moving), axis=0)
        mouse(window.moving_view, "press", tuple(mid))
        mouse(window.moving_view, "release", tuple(mid))
        _shortcut(qtbot, window, Qt.Key.Key_Delete)
        wait_for_state(qtbot, window)
    assert [p.kind for p in window.model.session.line_pairs] == ["vertical", "vertical"]
    status = window.error_label.text()
    from asapcore.transforms.degenerate import collapse_reason

    if collapse_reason(window.model.warp) is None:
        return  # the engine's no-collapse rule is in: nothing degenerate to report
    assert "collapses" in status and "pin the border" in status  # the window says what and what to do
    out = os.path.join(os.path.dirname(photos[0]), "never.png")
    outcome = _export_from_the_menu(qtbot, window, "Export Warped Photo", out)
    assert outcome[0] == "error" and not os.path.exists(out)
    assert window.errors and "collapses" in window.errors[-1][1]
