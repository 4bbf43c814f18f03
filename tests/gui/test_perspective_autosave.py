"""Autosave and recovery of the perspective-correction windows, through the user's path: lines
drawn with the mouse, Ctrl+S and Ctrl+Z, a real crash (SIGKILL of a child app with a perspective
window open), and the restore dialog answered through its buttons."""
from __future__ import annotations

import hashlib
import json
import textwrap
from dataclasses import replace
from pathlib import Path

import cv2
import pytest
from gui_helpers import crash_child
from PySide6.QtCore import QPoint, Qt, QTimer
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QMessageBox, QPushButton

from app.model import core
from app.model.recovery import RecoveryStore
from asapcore import LinePair
from asapcore.perspective import correct as P
from asapcore.perspective.keystone import facade, keystone

pytestmark = pytest.mark.gui

LEFT = Qt.MouseButton.LeftButton
CTRL = Qt.KeyboardModifier.ControlModifier
W, H = 640, 480
VERTICALS = [((120.0, 80.0), (112.0, 400.0)), ((520.0, 90.0), (530.0, 390.0)), ((320.0, 60.0), (321.0, 420.0))]


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_recovery(path):
    return RecoveryStore.read(type("Orphan", (), {"recovery": Path(path)}))


@pytest.fixture(scope="module")
def leaning():
    return keystone(facade(1280, 960), (W, H), pitch=-15).photo


@pytest.fixture
def photo_path(tmp_path, leaning):
    p = tmp_path / "work" / "leaning.png"
    p.parent.mkdir()
    cv2.imwrite(str(p), leaning[:, :, ::-1])
    return p


@pytest.fixture
def saved_session(photo_path):
    s = replace(P.new_session(str(photo_path)),
                line_pairs=tuple(LinePair(seg, kind="vertical", id=k) for k, seg in enumerate(VERTICALS, 1)))
    path = photo_path.parent / "leaning-perspective.rephoto.json"
    core.save_session(s, path)
    return path


def activate(qtbot, win):
    qtbot.waitUntil(lambda: QApplication.activePopupWidget() is None, timeout=3000)
    win.windowHandle().requestActivate()
    qtbot.waitUntil(lambda: QApplication.activeWindow() is win, timeout=3000)


def open_perspective(qtbot, window, path):
    assert window.open_session(str(path))
    win = window.perspective_windows[-1]
    prepare(qtbot, win)
    return win


def prepare(qtbot, win):
    win.errors = []
    win.show_error = lambda title, text: win.errors.append((title, text))
    win.ask_unsaved = lambda: "discard"
    win.autosave.idle_s = 0.2  # the test need not wait the full second
    win.autosave.max_wait_s = 0.5
    qtbot.waitExposed(win)
    activate(qtbot, win)
    win.canvas.setFocus()


def draw(win, a, b, steps=8):
    c = win.canvas
    pa, pb = c.widget_point(*a), c.widget_point(*b)
    QTest.mousePress(c, LEFT, Qt.KeyboardModifier.NoModifier, pa.toPoint())
    for k in range(1, steps + 1):
        t = k / steps
        QTest.mouseMove(c, QPoint(round(pa.x() + t * (pb.x() - pa.x())), round(pa.y() + t * (pb.y() - pa.y()))))
    QTest.mouseRelease(c, LEFT, Qt.KeyboardModifier.NoModifier, pb.toPoint())


def test_a_drawn_line_is_autosaved_beside_the_session_and_saving_removes_it(qtbot, window, saved_session):
    before = sha(saved_session)
    win = open_perspective(qtbot, window, saved_session)
    recovery = win.autosave.store.recovery_path
    assert recovery.parent == saved_session.parent and recovery != saved_session
    assert not recovery.exists()  # opening is not an edit
    QTest.keyClick(win.canvas, Qt.Key.Key_H)  # the horizontal-line tool
    draw(win, (150, 300), (480, 296))
    assert len(win.state.session.line_pairs) == 4

    def holds_the_line():  # only the file written after the drawn line has four lines
        assert recovery.exists()
        s = read_recovery(recovery)
        assert s.mode == "perspective" and [ln.kind for ln in s.line_pairs][-1] == "horizontal"
        assert len(s.line_pairs) == 4

    qtbot.waitUntil(holds_the_line, timeout=10000)
    data = json.loads(recovery.read_text())
    assert data["edits"] == 1 and data["mode"] == "perspective" and data["session_path"] == str(saved_session)
    assert sha(saved_session) == before  # the session itself is untouched until the user saves
    # Ctrl+Z back to the saved state: nothing left to recover
    QTest.keyClick(win.canvas, Qt.Key.Key_Z, CTRL)
    assert not win.dirty and not recovery.exists()
    # Ctrl+Shift+Z, written again; then Ctrl+S: the work is in the session, the recovery file goes
    QTest.keyClick(win.canvas, Qt.Key.Key_Z, CTRL | Qt.KeyboardModifier.ShiftModifier)
    qtbot.waitUntil(holds_the_line, timeout=10000)
    QTest.keyClick(win.canvas, Qt.Key.Key_S, CTRL)
    assert not win.dirty and not recovery.exists()
    assert len(core.load_session(saved_session).line_pairs) == 4
    win.close()


def test_untitled_perspective_work_goes_to_the_app_data_folder(qtbot, window, photo_path, app_data):
    window.ask_path = lambda *a, **k: str(photo_path)
    button = window.welcome.new_perspective_button
    QTest.mouseClick(button, LEFT, pos=button.rect().center())
    qtbot.waitUntil(lambda: len(window.perspective_windows) == 1, timeout=5000)
    win = window.perspective_windows[0]
    prepare(qtbot, win)
    recovery = win.autosave.store.recovery_path
    assert recovery.parent == app_data / "recovery"
    QTest.keyClick(win.canvas, Qt.Key.Key_V)
    draw(win, *VERTICALS[0])

    def holds_the_line():
        assert recovery.exists()
        assert [ln.kind for ln in read_recovery(recovery).line_pairs] == ["vertical"]

    qtbot.waitUntil(holds_the_line, timeout=10000)
    assert [p.name for p in photo_path.parent.iterdir() if "recovery" in p.name] == []  # nothing beside the photo
    store = win.autosave.store
    win.close()  # discarded on purpose (ask_unsaved answers "discard"): file and lock go
    assert not recovery.exists() and not store.lock_path.exists()


CHILD = textwrap.dedent("""
    import os, signal, sys, time
    os.environ["QT_QPA_PLATFORM"] = "offscreen"
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication
    app = QApplication([])
    from app.qt.main_window import MainWindow
    win = MainWindow(settings=QSettings(sys.argv[2], QSettings.Format.IniFormat))
    win.show()
    assert win.open_session(sys.argv[1])  # a perspective session: it opens its own window
    pw = win.perspective_windows[0]
    pw.autosave.idle_s = 0.1
    pw.select(("line", 2))
    pw.act_delete.trigger()             # the menu action Edit > Delete
    pw.framing_box.setCurrentIndex(pw.framing_box.findData("fit"))
    pw.framing_box.activated.emit(pw.framing_box.currentIndex())  # Output: fit the whole photo
    deadline = time.monotonic() + 30
    while not (pw.autosave.writes and os.path.exists(pw.autosave.store.recovery_path)
               and '"fit"' in open(pw.autosave.store.recovery_path).read()):
        app.processEvents()
        time.sleep(0.01)
        assert time.monotonic() < deadline
    print("written", flush=True)
    os.kill(os.getpid(), signal.SIGKILL)  # a crash: no clean-up runs
""")


def answer_dialog(button_name: str, seen: list):
    """Click ``button_name`` of the restore dialog as soon as it shows (it runs its own loop)."""

    def click():
        box = QApplication.activeModalWidget()
        if not isinstance(box, QMessageBox) or box.findChild(QPushButton, button_name) is None:
            QTimer.singleShot(50, click)
            return
        seen.append(box.text())
        QTest.mouseClick(box.findChild(QPushButton, button_name), LEFT)

    QTimer.singleShot(50, click)


def test_after_a_crash_the_perspective_work_is_offered_and_restored(qtbot, window, saved_session, tmp_path,
                                                                     app_data):
    before, photo_before = sha(saved_session), sha(saved_session.parent / "leaning.png")
    crash_child(CHILD, saved_session, tmp_path, app_data)
    assert sha(saved_session) == before  # the crash wrote nothing over the session or the photo
    assert sha(saved_session.parent / "leaning.png") == photo_before
    orphans = window.autosave.store.orphans()
    assert [(o.mode, o.edits) for o in orphans] == [("perspective", 2)]
    seen = []
    answer_dialog("restore_button", seen)
    assert window.autosave.offer_restore()
    assert "leaning-perspective.rephoto.json" in seen[0] and "2 edits," in seen[0]
    assert window.model.session is None  # the main window stays on its welcome page
    assert len(window.perspective_windows) == 1
    win = window.perspective_windows[0]
    prepare(qtbot, win)
    assert win.path == str(saved_session)
    assert [ln.id for ln in win.state.session.line_pairs] == [1, 3]  # the deleted line stays deleted
    assert win.state.session.framing.mode == "fit"
    assert win.dirty and win.isWindowModified()
    assert not orphans[0].lock.exists()  # the crashed instance's lock is gone; this window holds the file
    assert window.autosave.store.orphans() == []
    assert win.autosave.store.recovery_path.exists()
    assert sha(saved_session) == before
    # Ctrl+S writes the restored work into the session; the recovery file goes
    QTest.keyClick(win.canvas, Qt.Key.Key_S, CTRL)
    assert not win.dirty and not win.autosave.store.recovery_path.exists()
    saved = core.load_session(saved_session)
    assert [ln.id for ln in saved.line_pairs] == [1, 3] and saved.framing.mode == "fit"
    win.close()


def test_discard_button_forgets_the_crashed_perspective_work(qtbot, window, saved_session, tmp_path, app_data):
    crash_child(CHILD, saved_session, tmp_path, app_data)
    orphan = window.autosave.store.orphans()[0]
    seen = []
    answer_dialog("discard_button", seen)
    assert not window.autosave.offer_restore()
    assert seen and not orphan.recovery.exists() and not orphan.lock.exists()
    assert window.perspective_windows == [] and window.model.session is None
