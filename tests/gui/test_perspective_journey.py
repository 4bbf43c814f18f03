"""The perspective mode as a person uses it: welcome button, quick action or drawn verticals,
the crop, export through the File menu, undo, save and reopen; real mouse and key events."""
from __future__ import annotations

import json
from pathlib import Path

import cv2
import gui_helpers
import numpy as np
import pytest
from gui_helpers import SLOW_MS
from PySide6.QtCore import QPoint, Qt
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication

from app.model import edits
from asapcore.io.photos import read_image
from asapcore.perspective.keystone import facade, facade_lines, keystone
from asapcore.perspective.upright import apply_homography

W, H = 640, 480
LEFT = Qt.MouseButton.LeftButton


@pytest.fixture(scope="module")
def leaning_photo():
    return keystone(facade(1280, 960), (W, H), pitch=-15)


@pytest.fixture
def photo_path(tmp_path, leaning_photo):
    p = tmp_path / "leaning.png"
    cv2.imwrite(str(p), leaning_photo.photo[:, :, ::-1])
    return str(p)


def true_verticals(ks):
    vert, _ = facade_lines(1280, 960)
    a = apply_homography(ks.to_photo, vert[:, :2])
    b = apply_homography(ks.to_photo, vert[:, 2:])
    seg = np.c_[a, b]
    inside = (seg[:, 0::2].min(1) > 2) & (seg[:, 0::2].max(1) < W - 3) & (seg[:, 1::2].min(1) > 2) & (seg[:, 1::2].max(1) < H - 3)
    return seg[inside]


def lean_deg(transform, seg):
    p, q = transform(seg[:, :2]), transform(seg[:, 2:])
    d = q - p
    return np.degrees(np.arctan2(d[:, 0], d[:, 1]))


def wait_solved(qtbot, win, timeout=SLOW_MS):
    """The result on screen answers the window's latest request (an error result leaves the old
    ``win.result`` in place while it moves ``shown_id`` on, so both are checked)."""
    qtbot.waitUntil(lambda: win.result is not None and win.result.request_id == win.shown_id == win.last_request_id,
                    timeout=timeout)


def reject_all(qtbot, win):
    """Reject the suggestions once they are there: detection runs in the background, and a
    result arriving after "Reject all" would offer them again."""
    qtbot.waitUntil(lambda: len(win.state.suggestions) > 3, timeout=SLOW_MS)
    QTest.mouseClick(win.reject_all_button, LEFT, pos=win.reject_all_button.rect().center())
    assert win.state.suggestions == ()


def open_from_welcome(qtbot, window, photo_path):
    win = gui_helpers.open_from_welcome(qtbot, window, photo_path)
    activate(qtbot, win)  # the new window has the keyboard, as a window manager would give it
    return win


def activate(qtbot, win):
    qtbot.waitUntil(lambda: QApplication.activePopupWidget() is None, timeout=SLOW_MS)
    win.windowHandle().requestActivate()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is win, timeout=SLOW_MS)


def drag_on_canvas(win, a, b, steps=8):
    c = win.canvas
    pa, pb = c.widget_point(*a), c.widget_point(*b)
    QTest.mousePress(c, LEFT, Qt.KeyboardModifier.NoModifier, pa.toPoint())
    for k in range(1, steps + 1):
        t = k / steps
        p = QPoint(round(pa.x() + t * (pb.x() - pa.x())), round(pa.y() + t * (pb.y() - pa.y())))
        QTest.mouseMove(c, p)
    QTest.mouseRelease(c, LEFT, Qt.KeyboardModifier.NoModifier, pb.toPoint())


def export_through_menu(qtbot, win, out_path):
    win.ask_path = lambda *a, **k: str(out_path)
    bar = win.menuBar()
    file_action = next(a for a in bar.actions() if a.text().replace("&", "") == "File")
    QTest.mouseClick(bar, LEFT, pos=bar.actionGeometry(file_action).center())
    menu = file_action.menu()
    qtbot.waitUntil(menu.isVisible, timeout=SLOW_MS)
    QTest.mouseClick(menu, LEFT, pos=menu.actionGeometry(win.act_export).center())
    qtbot.waitUntil(lambda: out_path.exists() and not win.jobs_running(), timeout=SLOW_MS)
    qtbot.waitUntil(lambda: not menu.isVisible(), timeout=SLOW_MS)
    activate(qtbot, win)  # no window manager here: after a popup the keyboard goes nowhere until then


def test_quick_action_crop_export_undo(qtbot, window, photo_path, leaning_photo, tmp_path):
    win = open_from_welcome(qtbot, window, photo_path)
    qtbot.waitUntil(lambda: len(win.state.suggestions) > 5, timeout=SLOW_MS)
    assert win.state.session.line_pairs == ()
    QTest.mouseClick(win.verticals_button, LEFT, pos=win.verticals_button.rect().center())
    wait_solved(qtbot, win)
    lines = win.state.session.line_pairs
    assert len(lines) >= 4 and {ln.kind for ln in lines} == {"vertical"}
    held_out = true_verticals(leaning_photo)
    before = np.abs(lean_deg(lambda p: p, held_out))
    after = np.abs(lean_deg(win.result.transform, held_out))
    assert np.sqrt(np.mean(after**2)) < 0.3 * np.sqrt(np.mean(before**2))
    crop = win.result.crop
    assert 0.6 * W * H < crop.area < W * H  # the crop is shown: smaller than the frame, most of it kept
    assert str(crop.width) in win.statusBar().currentMessage()

    out = tmp_path / "corrected.png"
    export_through_menu(qtbot, win, out)
    assert win.errors == []
    img = read_image(out).pixels
    assert img.shape[2] == 4 and (img[:, :, 3] == 255).all()  # cropped: no empty pixel
    # the exported crop is the exact one; the live one lies inside it
    assert img.shape[0] >= crop.height and img.shape[1] >= crop.width
    assert img.shape[0] < H + 40 and img.shape[1] < W + 40

    QTest.keyClick(win.canvas, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)  # undo the quick action
    assert win.state.session.line_pairs == ()
    assert len(win.state.suggestions) > 5  # the suggestions come back with it
    QTest.keyClick(win.canvas, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier | Qt.KeyboardModifier.ShiftModifier)
    assert len(win.state.session.line_pairs) == len(lines)


def test_draw_three_verticals_then_save_and_reopen(qtbot, window, photo_path, leaning_photo, tmp_path):
    win = open_from_welcome(qtbot, window, photo_path)
    reject_all(qtbot, win)
    activate(qtbot, win)
    win.canvas.setFocus()
    QTest.keyClick(win.canvas, Qt.Key.Key_V)  # the vertical-line tool
    assert win.canvas.tool == "vertical"
    segs = true_verticals(leaning_photo)
    picks = [segs[np.argmin(segs[:, 0])], segs[np.argmax(segs[:, 0])], segs[np.argmin(np.abs(segs[:, 0] - W / 2))]]
    for s in picks:
        drag_on_canvas(win, s[:2], s[2:])
    assert len(win.state.session.line_pairs) == 3
    assert all(ln.kind == "vertical" for ln in win.state.session.line_pairs)
    wait_solved(qtbot, win)
    # the drawn lines are vertical to the solver's precision; the photo did not collapse
    drawn = np.array([[*ln.moving[0], *ln.moving[1]] for ln in win.state.session.line_pairs])
    assert np.abs(lean_deg(win.result.transform, drawn)).max() < 0.01
    assert win.result.crop.area > 0.5 * W * H
    # the drawn ends were aimed at true edges: where the mouse let go is where they are (within a screen pixel)
    scale = win.canvas.panes()[0].scale
    assert np.abs(drawn - np.array(picks)).max() < 1.5 / scale
    # move one end with the select tool: one undo step
    QTest.keyClick(win.canvas, Qt.Key.Key_S)
    line = win.state.session.line_pairs[0]
    n_undo = win.undo_stack.count()
    drag_on_canvas(win, line.moving[1], (line.moving[1][0] + 20, line.moving[1][1]))
    assert win.undo_stack.count() == n_undo + 1
    assert win.state.session.line_pairs[0].moving[1][0] == pytest.approx(line.moving[1][0] + 20, abs=1.5 / scale)
    QTest.keyClick(win.canvas, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert win.state.session.line_pairs[0] == line
    # framing: keep the aspect ratio (an undoable edit), then save and reopen through the main window
    QTest.mouseClick(win.aspect_box, LEFT, pos=QPoint(8, win.aspect_box.height() // 2))
    assert win.state.session.framing.keep_aspect
    wait_solved(qtbot, win)
    c = win.result.crop
    assert abs(c.width / c.height - W / H) < 0.02
    session_path = tmp_path / "leaning-perspective.rephoto.json"
    win.ask_path = lambda *a, **k: str(session_path)
    QTest.keyClick(win.canvas, Qt.Key.Key_S, Qt.KeyboardModifier.ControlModifier)
    data = json.loads(session_path.read_text())
    assert data["mode"] == "perspective" and data["framing"]["keep_aspect"] is True and len(data["lines"]) == 3
    assert not win.dirty
    win.close()
    qtbot.waitUntil(lambda: window.perspective_windows == [], timeout=SLOW_MS)
    assert window.open_session(str(session_path))
    again = window.perspective_windows[0]
    again.ask_unsaved = lambda: "discard"
    assert again.state.session == win.state.session
    again.close()


def test_accept_and_reject_one_by_one(qtbot, window, photo_path):
    win = open_from_welcome(qtbot, window, photo_path)
    qtbot.waitUntil(lambda: len(win.state.suggestions) > 3, timeout=SLOW_MS)
    n = len(win.state.suggestions)
    first = win.state.suggestions[0]
    # click the first suggestion on the canvas, then accept it with Return
    a, b = np.array(first.segment)
    mid = (a + b) / 2
    QTest.mouseClick(win.canvas, LEFT, pos=win.canvas.widget_point(*mid).toPoint())
    assert win.selected == ("suggestion", 0)
    QTest.keyClick(win.canvas, Qt.Key.Key_Return)
    assert len(win.state.suggestions) == n - 1
    assert win.state.session.line_pairs[0].moving == first.segment and win.state.session.line_pairs[0].kind == first.kind
    # pick the next from the list and reject it with the button
    win.suggestion_list.setCurrentRow(0)
    second = win.state.suggestions[0]
    QTest.mouseClick(win.reject_button, LEFT, pos=win.reject_button.rect().center())
    assert second not in win.state.suggestions and len(win.state.session.line_pairs) == 1
    QTest.mouseClick(win.accept_all_button, LEFT, pos=win.accept_all_button.rect().center())
    assert win.state.suggestions == () and len(win.state.session.line_pairs) == n - 1
    for _ in range(3):
        QTest.keyClick(win.canvas, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert len(win.state.suggestions) == n and win.state.session.line_pairs == ()
    # the homography as the comparison method, from the same segments
    QTest.mouseClick(win.accept_all_button, LEFT, pos=win.accept_all_button.rect().center())
    win.method_box.setCurrentText("Global homography")
    win.method_box.activated.emit(win.method_box.currentIndex())
    wait_solved(qtbot, win)
    assert type(win.result.transform).__name__ == "HomographyTransform"
    # the comparison view: AAAP and the homography beside the photo (G)
    win.method_box.setCurrentText("AAAP (grid)")
    win.method_box.activated.emit(win.method_box.currentIndex())
    win.canvas.setFocus()
    QTest.keyClick(win.canvas, Qt.Key.Key_G)
    assert win.canvas.compare
    wait_solved(qtbot, win)
    assert type(win.result.transform).__name__ == "Warp"
    assert type(win.result.compare.transform).__name__ == "HomographyTransform"
    third = win.canvas.compare_pane()
    assert third is not None and third.target.left() > win.canvas.panes()[1].target.right()
    img = win.canvas.grab().toImage()
    c = third.target.center().toPoint()
    assert img.pixelColor(c).name() != "#303034"  # the homography's picture is drawn there
    win.close()


def test_perspective_demo_from_the_welcome_page(qtbot, window):
    button = window.welcome.perspective_demo_button
    assert button.isEnabled()
    QTest.mouseClick(button, LEFT, pos=button.rect().center())
    qtbot.waitUntil(lambda: len(window.perspective_windows) == 1, timeout=SLOW_MS)
    win = window.perspective_windows[0]
    win.ask_unsaved = lambda: "discard"
    assert win.path is None  # opened as a template: Save asks where, the shipped file stays as it is
    assert len(win.state.session.line_pairs) >= 6
    wait_solved(qtbot, win)
    # the demo's truth: the flat mural's verticals are vertical after the correction
    truth = json.loads((Path(win.state.session.moving_path).parent / "dogman_leaning.truth.json").read_text())
    to_photo = np.linalg.inv(np.array(truth["to_front"]))
    w, h = truth["size"]
    xs = np.linspace(0.1 * w, 0.9 * w, 7)
    flat_a = apply_homography(np.array(truth["to_front"]), np.c_[xs, np.full(7, 0.3 * h)])
    seg = np.c_[apply_homography(to_photo, flat_a), apply_homography(to_photo, flat_a + [0, 60])]
    before = np.abs(lean_deg(lambda p: p, seg))
    after = np.abs(lean_deg(win.result.transform, seg))
    # only ~10 edges qualify on this mural, most low and right: the lean halves, it does not vanish
    assert before.mean() > 2 and after.mean() < 0.6 * before.mean()
    win.close()


def test_angle_move_line_and_pin_tools(qtbot, window, photo_path):
    win = open_from_welcome(qtbot, window, photo_path)
    reject_all(qtbot, win)
    activate(qtbot, win)
    win.canvas.setFocus()
    # a line at an angle: drawn at about 30 degrees, rounded to a whole degree, then typed
    QTest.keyClick(win.canvas, Qt.Key.Key_A)
    drag_on_canvas(win, (100, 300), (100 + 173.2, 200))
    line = win.state.session.line_pairs[-1]
    assert line.kind == "angle" and line.angle == pytest.approx(30.0, abs=1.0)
    win.angle_box.setValue(25.0)
    win.angle_box.editingFinished.emit()
    assert win.state.session.line_pairs[-1].angle == 25.0
    # a line to move: drawn, then its target end dragged 30 px right with the select tool
    QTest.keyClick(win.canvas, Qt.Key.Key_M)
    drag_on_canvas(win, (500, 100), (500, 400))
    moved = win.state.session.line_pairs[-1]
    assert moved.kind == "flexible" and moved.reference == moved.moving
    QTest.keyClick(win.canvas, Qt.Key.Key_S)
    drag_on_canvas(win, moved.reference[0], (moved.reference[0][0] + 30, moved.reference[0][1]))
    after = win.state.session.line_pairs[-1]
    assert after.moving == moved.moving and after.reference[0][0] == pytest.approx(moved.reference[0][0] + 30, abs=2)
    # a pin
    QTest.keyClick(win.canvas, Qt.Key.Key_P)
    pin_at = win.canvas.widget_point(320, 240).toPoint()
    QTest.mouseClick(win.canvas, LEFT, pos=pin_at)
    pin = win.state.session.point_pairs[-1]
    assert pin.moving == pin.reference and abs(pin.moving[0] - 320) < 2 and abs(pin.moving[1] - 240) < 2
    wait_solved(qtbot, win)
    t = win.result.transform
    np.testing.assert_allclose(t(np.array([pin.moving])), [pin.reference], atol=1e-4)
    ra = np.asarray(t(np.array(after.moving, dtype=float)))
    np.testing.assert_allclose(ra, np.array(after.reference), atol=1e-4)  # the moved line went where dragged
    d = np.asarray(t(np.array(win.state.session.line_pairs[0].moving, dtype=float)))
    assert np.degrees(np.arctan2(-(d[1, 1] - d[0, 1]), d[1, 0] - d[0, 0])) == pytest.approx(25.0, abs=0.01)
    # Delete removes the selected pin, one undo step brings it back
    QTest.keyClick(win.canvas, Qt.Key.Key_S)
    QTest.mouseClick(win.canvas, LEFT, pos=pin_at)
    QTest.keyClick(win.canvas, Qt.Key.Key_Delete)
    assert win.state.session.point_pairs == ()
    QTest.keyClick(win.canvas, Qt.Key.Key_Z, Qt.KeyboardModifier.ControlModifier)
    assert win.state.session.point_pairs == (pin,)
    # the corrected photo over the original, one pane
    QTest.keyClick(win.canvas, Qt.Key.Key_B)
    QTest.keyClick(win.canvas, Qt.Key.Key_O)
    assert not win.canvas.beside and win.canvas.over
    assert win.canvas.panes()[1] is None
    win.close()


def test_a_moved_photo_is_asked_for_and_relinked(qtbot, window, photo_path, tmp_path):
    from asapcore.io.session import save
    from asapcore.perspective import correct as P

    s = edits.put_pair(P.new_session(photo_path),
        __import__("asapcore").LinePair(((100, 100), (104, 300)), kind="vertical", id=1))
    session_path = tmp_path / "p.rephoto.json"
    save(s, session_path)
    moved = tmp_path / "elsewhere.png"
    Path(photo_path).rename(moved)
    window.errors = []
    asked = []
    from app.qt import perspective_window as pw

    original = pw.PerspectiveWindow.ask_path

    def ask(self, kind, caption, start="", flt=""):
        asked.append(caption)
        return str(moved)

    pw.PerspectiveWindow.ask_path = ask
    try:
        assert window.open_session(str(session_path))
    finally:
        pw.PerspectiveWindow.ask_path = original
    win = window.perspective_windows[0]
    win.ask_unsaved = lambda: "discard"
    assert asked and "Locate the photo" in asked[0]
    assert win.state.session.moving_path == moved and win.state.session.line_pairs == s.line_pairs
    assert win.dirty  # the new place is saved when the person saves
    wait_solved(qtbot, win)
    win.close()


def test_screenshot_of_a_perspective_session_from_the_command_line(tmp_path):
    import os
    import subprocess
    import sys

    repo = Path(__file__).resolve().parents[2]
    shot = tmp_path / "shot.png"
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "HOME": str(tmp_path)}
    r = subprocess.run([sys.executable, "-m", "app.launcher", "gui", str(repo / "resources/demo/dogman-perspective.rephoto.json"),
                        "--screenshot", str(shot)], cwd=repo, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[1] >= 1000
    # the corrected pane (right half of the canvas) is drawn: not the empty background colour
    right = img[200:500, 480:860]
    assert right.std() > 20
