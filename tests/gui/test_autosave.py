"""Autosave and recovery through the user's path: real drags and keys, a real crash (SIGKILL of a
child app), and the restore dialog answered through its buttons."""
from __future__ import annotations

import hashlib
import json
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, crash_child, drag, key, line, mouse, wait_for_state
from PySide6.QtCore import Qt, QTimer
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication, QMessageBox, QPushButton

from app.model import core
from app.model.recovery import RecoveryStore, alive, app_data_folder, process_start
from asapcore import LinePair

pytestmark = pytest.mark.gui

CTRL = Qt.KeyboardModifier.ControlModifier


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _pairs():
    return tuple(LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
                 for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1))


@pytest.fixture
def saved_session(tmp_path, photos):
    path = tmp_path / "work" / "mural.rephoto.json"
    path.parent.mkdir()
    core.save_session(core.Session(photos[0], photos[1], line_pairs=_pairs()), path)
    return path


def open_and_wait(qtbot, window, path):
    assert window.open_session(str(path))
    wait_for_state(qtbot, window)
    window.autosave.idle_s = 0.2  # the test need not wait the full second
    window.autosave.max_wait_s = 0.5


def drag_endpoint(qtbot, window, pair_id=1, dx=25, dy=15):
    view = window.reference_view
    end = window.model.session.find(pair_id).reference[1]
    drag(view, line(end, (end[0] + dx, end[1] + dy), steps=6))
    return (end[0] + dx, end[1] + dy)


def test_a_drag_writes_a_recovery_file_beside_the_session_never_over_it(qtbot, window, saved_session):
    before = sha(saved_session)
    open_and_wait(qtbot, window, saved_session)
    moved_to = drag_endpoint(qtbot, window)
    store = window.autosave.store
    recovery = store.recovery_path
    assert recovery.parent == saved_session.parent and recovery != saved_session
    qtbot.waitUntil(recovery.exists, timeout=SLOW_MS)
    assert sha(saved_session) == before  # the session itself is untouched until the user saves
    data = json.loads(recovery.read_text())
    assert data["format"] == "rephoto-recovery" and data["edits"] == 1
    assert data["session_path"] == str(saved_session)
    recovered = core.Session  # the recovered session holds the drag
    orphan_like = type("O", (), {"recovery": recovery})
    session = RecoveryStore.read(orphan_like)
    assert isinstance(session, recovered)
    assert session.find(1).reference[1] == pytest.approx(moved_to)
    # Ctrl+S: the work is in the session now, so the recovery file goes
    key(window.moving_view, Qt.Key.Key_S, CTRL)
    assert not window.model.dirty
    assert not recovery.exists()
    assert core.load_session(saved_session).find(1).reference[1] == pytest.approx(moved_to)


def test_untitled_work_goes_to_the_app_data_folder(qtbot, window, photos, app_data):
    from gui_helpers import open_new_session

    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    window.autosave.idle_s = 0.1
    moved_to = drag_endpoint(qtbot, window)
    recovery = window.autosave.store.recovery_path
    assert recovery.parent == app_data / "recovery"

    def holds_the_drag():  # a new session is unsaved work at once: an earlier write may be there
        assert recovery.exists()
        s = RecoveryStore.read(type("O", (), {"recovery": recovery}))
        assert s.find(1).reference[1] == pytest.approx(moved_to)

    qtbot.waitUntil(holds_the_drag, timeout=SLOW_MS)
    assert [p.name for p in Path(photos[0]).parent.iterdir() if "recovery" in p.name] == []  # nothing beside the photos


def test_a_clean_close_removes_recovery_and_lock(qtbot, window, saved_session):
    open_and_wait(qtbot, window, saved_session)
    drag_endpoint(qtbot, window)
    store = window.autosave.store
    qtbot.waitUntil(store.recovery_path.exists, timeout=SLOW_MS)
    assert store.lock_path.exists()
    window.ask_unsaved = lambda: "discard"
    window.close()
    assert not store.recovery_path.exists() and not store.lock_path.exists()


def test_continuous_edits_are_written_within_max_wait(qtbot, window, saved_session):
    """Edits that never pause still reach the recovery file: the idle timer alone would starve."""
    open_and_wait(qtbot, window, saved_session)
    # the idle timer can never fire here (an hour), so only the max-wait rule can write: no
    # measured time decides the test, however slow the machine (a timed bound once did)
    window.autosave.idle_s = 3600.0
    window.autosave.max_wait_s = 0.6
    recovery = window.autosave.store.recovery_path
    start = time.monotonic()
    view = window.reference_view
    edits = 0
    while not recovery.exists() and time.monotonic() - start < SLOW_MS / 1000:
        end = window.model.session.find(2).reference[1]
        mouse(view, "press", end)
        mouse(view, "move", (end[0] + 1, end[1]))
        mouse(view, "release", (end[0] + 1, end[1]))
        edits += 1
        qtbot.wait(100)  # an edit every 0.1 s: each restarts the timer, none may push the write back
    assert recovery.exists(), f"no recovery file after {edits} edits"
    assert window.autosave.writes >= 1
    assert json.loads(recovery.read_text())["edits"] >= 1


CHILD = textwrap.dedent("""
    import os, signal, sys, time
    os.environ["QT_QPA_PLATFORM"] = "offscreen"
    from PySide6.QtCore import QSettings
    from PySide6.QtWidgets import QApplication
    app = QApplication([])
    from app.qt.main_window import MainWindow
    from app.model.model import Selection
    win = MainWindow(settings=QSettings(sys.argv[2], QSettings.Format.IniFormat))
    win.show()
    assert win.open_session(sys.argv[1])
    win.autosave.idle_s = 0.1
    win.model.select(Selection(2, "moving"))
    win.act_delete.trigger()            # the menu action Edit > Delete Pair
    deadline = time.monotonic() + 150
    while not (win.autosave.writes and os.path.exists(win.autosave.store.recovery_path)):
        app.processEvents()
        time.sleep(0.01)
        assert time.monotonic() < deadline
    print("written", flush=True)
    os.kill(os.getpid(), signal.SIGKILL)  # a crash: no clean-up runs
""")


def answer_dialog(qtbot, button_name: str, seen: list):
    """Click ``button_name`` of the restore dialog as soon as it shows (it runs its own loop)."""
    deadline = time.monotonic() + SLOW_MS / 1000  # never left polling into a later test

    def click():
        box = QApplication.activeModalWidget()
        if not isinstance(box, QMessageBox):
            if time.monotonic() < deadline:
                QTimer.singleShot(50, click)
            return
        seen.append(box.text())
        button = box.findChild(QPushButton, button_name)
        QTest.mouseClick(button, Qt.MouseButton.LeftButton)

    QTimer.singleShot(50, click)


def test_after_a_crash_the_work_is_offered_and_restored(qtbot, window, saved_session, tmp_path, app_data):
    before = sha(saved_session)
    crash_child(CHILD, saved_session, tmp_path, app_data)
    assert sha(saved_session) == before  # the crash wrote nothing over the session
    orphans = window.autosave.store.orphans()
    assert len(orphans) == 1 and orphans[0].edits == 1
    seen = []
    answer_dialog(qtbot, "restore_button", seen)
    assert window.autosave.offer_restore()
    assert "mural.rephoto.json" in seen[0] and "1 edit," in seen[0]
    assert time.strftime("%H:%M", time.localtime(orphans[0].saved_at)) in seen[0]
    wait_for_state(qtbot, window)
    assert window.model.path == str(saved_session)
    assert window.model.session.find(2) is None  # the deleted pair stays deleted
    assert window.model.dirty and window.windowTitle().startswith("*")
    assert not orphans[0].lock.exists()  # the crashed instance's lock is gone; ours holds the file
    assert window.autosave.store.orphans() == []
    assert window.autosave.store.recovery_path.exists()
    assert sha(saved_session) == before


def test_discard_button_forgets_the_crashed_work(qtbot, window, saved_session, tmp_path, app_data):
    crash_child(CHILD, saved_session, tmp_path, app_data)
    orphan = window.autosave.store.orphans()[0]
    seen = []
    answer_dialog(qtbot, "discard_button", seen)
    assert not window.autosave.offer_restore()
    assert seen and not orphan.recovery.exists() and not orphan.lock.exists()
    assert window.model.session is None


def test_a_second_instance_is_not_mistaken_for_a_crash(qtbot, window, saved_session, app_data):
    """A lock held by a live process is another window's: no restore offer, a warning on open."""
    other = subprocess.Popen(["sleep", "60"])
    try:
        store = RecoveryStore(app_data)
        store.instance = f"{other.pid}-feedbeef"
        store.lock_path = app_data / "locks" / f"{store.instance}.lock"
        store.attach(str(saved_session))
        lock = json.loads(store.lock_path.read_text())
        lock.update(pid=other.pid, start=process_start(other.pid))
        store.lock_path.write_text(json.dumps(lock))
        store.write(core.load_session(saved_session), 3)
        assert alive(other.pid, process_start(other.pid))
        assert window.autosave.store.orphans() == []
        assert window.open_session(str(saved_session))
        assert "also open in another Rephoto window" in window.statusBar().currentMessage()
        # ours does not share its recovery file
        assert window.autosave.store.recovery_path != store.recovery_path
    finally:
        other.kill()
        other.wait()
    assert [o.edits for o in window.autosave.store.orphans()] == [3]  # now it is a crash


def test_app_data_folder_has_one_rephoto_level(monkeypatch, tmp_path):
    monkeypatch.delenv("REPHOTO_DATA_DIR", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    if sys.platform.startswith("linux"):
        assert app_data_folder() == tmp_path / "Rephoto"


def test_an_endpoint_dragged_onto_its_other_end_stays_a_line(qtbot, window, saved_session):
    """The app refuses what the file format refuses: a segment under MIN_SEGMENT_PX never enters the
    session (it would make the session, and its recovery file, unreadable)."""
    from asapcore.limits import MIN_SEGMENT_PX

    open_and_wait(qtbot, window, saved_session)
    view = window.reference_view
    a, b = window.model.session.find(1).reference
    drag(view, line(b, a, steps=10))
    a2, b2 = window.model.session.find(1).reference
    assert a2 == pytest.approx(a)
    assert ((b2[0] - a2[0]) ** 2 + (b2[1] - a2[1]) ** 2) ** 0.5 >= MIN_SEGMENT_PX
    assert window.model.dirty
    window.autosave.write_now()
    s = RecoveryStore.read(type("O", (), {"recovery": window.autosave.store.recovery_path}))
    assert s.find(1).reference[1] == pytest.approx(b2)


def test_the_app_start_offers_the_crashed_work(qtbot, qapp, saved_session, tmp_path, app_data, monkeypatch):
    """``rephoto`` as started from the menu: after a kill, the start-up dialog restores the work
    (answered through its Restore button), then closing it asks about the unsaved work."""
    from app.qt import gui

    crash_child(CHILD, saved_session, tmp_path, app_data)
    monkeypatch.setattr(sys, "excepthook", sys.excepthook)
    monkeypatch.setattr(signal, "signal", lambda *a: None)  # keep pytest's Ctrl+C
    seen, state = [], {}

    def windows():
        return [w for w in QApplication.topLevelWidgets() if w.objectName() == "main_window" and w.isVisible()]

    def step():
        # the next look is booked first: a click below may open a dialog with its own loop
        if time.monotonic() < state.setdefault("deadline", time.monotonic() + 150):
            QTimer.singleShot(100, step)
        else:
            qapp.quit()
        box = QApplication.activeModalWidget()
        if isinstance(box, QMessageBox) and box.findChild(QPushButton, "restore_button") is not None:
            seen.append(box.text())
            QTest.mouseClick(box.findChild(QPushButton, "restore_button"), Qt.MouseButton.LeftButton)
        elif isinstance(box, QMessageBox):  # "Save the changes ...?" on close
            seen.append(box.text())
            QTest.mouseClick(box.button(QMessageBox.StandardButton.Discard), Qt.MouseButton.LeftButton)
        elif windows() and seen and "session" not in state:
            win = windows()[0]
            state.update(session=win.model.session, path=win.model.path, dirty=win.model.dirty)
            win.close()
        elif "session" in state and not windows():
            state["deadline"] = 0  # closed: let the loop end

    QTimer.singleShot(100, step)
    code = gui.main([])
    assert code == 0
    assert seen and "Rephoto did not close properly" in seen[0] and "mural.rephoto.json" in seen[0]
    assert state["path"] == str(saved_session) and state["dirty"]
    assert state["session"].find(2) is None  # the edit made before the kill is back
    assert any("Save the changes" in text for text in seen[1:])
