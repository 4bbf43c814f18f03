"""Threads outlive the references their owners keep: Qt aborts the process when a QThread is
deleted while it runs, so no owner's bookkeeping may be what keeps a running thread alive."""
from __future__ import annotations

import gc
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, open_new_session, wait_for_state
from PySide6.QtCore import Qt

from app.qt.worker import running_threads
from asapcore import LinePair

pytestmark = pytest.mark.gui
ROOT = Path(__file__).resolve().parents[2]


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)),
                                        ((20, 345), (460, 345)), ((380, 80), (380, 306))], 1)]


def _names():
    return sorted(t.objectName() for t in running_threads())


def test_a_job_whose_owner_drops_it_while_it_runs_finishes_without_aborting():
    # in a child process: without the fix this aborts ("QThread: Destroyed while thread is still
    # running"), which would take the whole test session down with it
    script = textwrap.dedent("""
        import gc, threading, time, weakref
        from PySide6.QtWidgets import QApplication
        app = QApplication([])
        from app.qt.worker import Job, running_threads
        go, done = threading.Event(), []
        job = Job(lambda progress, cancelled: (go.wait(120), done.append(1)), name="dropped")
        job.start()
        seen = weakref.ref(job)
        del job  # the owner's only reference, as the compare view dropped it on its result
        gc.collect()
        assert seen() is not None, "the running thread was collected"
        go.set()
        t0 = time.time()
        while running_threads() and time.time() - t0 < 120:
            app.processEvents()
            time.sleep(0.01)
        assert done == [1] and not running_threads()
        print("finished cleanly")
    """)
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen")
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "finished cleanly" in out.stdout


def test_the_compare_view_closed_while_its_worker_runs_stops_it(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    wait_for_state(qtbot, window)
    window.act_compare.trigger()
    dialog = window.compare_dialog
    assert dialog.running and "rephoto-compare" in _names()  # the conftest's check sees it
    dialog.close()
    assert not dialog.running and "rephoto-compare" not in _names()
    # opened again, rendered to the end, and rendered again straight away: the finished job is
    # let go on its result signal, while its thread may still be ending
    window.act_compare.trigger()
    for _ in range(2):
        qtbot.waitUntil(lambda: not dialog.running, timeout=120000)
        gc.collect()
        qtbot.mouseClick(dialog.render_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not dialog.running and len(dialog.results) == len(dialog.chosen_names()),
                    timeout=120000)
    assert all(r.ok for r in dialog.results.values())
    window.close()  # the window closes the view, which stops its job
    assert _names() == []


def test_no_garbage_collection_runs_on_a_worker_thread_while_the_window_solves(qtbot, window, photos):
    # a closed window's widgets are cyclic garbage; a collection on a worker thread destroyed
    # them there, and Qt crashed at random places (a "CHOLMOD solve", the canvas)
    import threading

    from app.model import edits

    off_thread = []

    def watch(phase, info):
        if phase == "start" and threading.current_thread() is not threading.main_thread():
            off_thread.append(threading.current_thread().name)

    assert not gc.isenabled()  # the window installed the GUI-thread collector
    gc.callbacks.append(watch)
    try:
        open_new_session(qtbot, window, *photos, line_pairs=_pairs())
        model, start = window.model, window.model.session
        p = start.find(1).reference[1]
        for k in range(60):  # a drag: the worker solves and renders while the GUI makes garbage
            model.set_session(edits.move_parts(start, [(1, "reference", 1, (p[0] - k, p[1] + k))]), "changing")
            [object() for _ in range(50)]
            cycle = []
            cycle.append(cycle)
            qtbot.wait(5)
        model.set_session(model.session, "changed")
        wait_for_state(qtbot, window)
        qtbot.waitUntil(lambda: gc.get_count()[0] < 2 * gc.get_threshold()[0], timeout=SLOW_MS)  # collected
    finally:
        gc.callbacks.remove(watch)
    assert off_thread == []


def test_a_perspective_window_s_worker_is_seen_and_stopped_with_it(qtbot, window, photos):
    # the conftest's "no thread left running" check must see this window's own solver thread
    from PySide6.QtTest import QTest

    window.ask_path = lambda *a, **k: photos[1]
    button = window.welcome.new_perspective_button
    QTest.mouseClick(button, Qt.MouseButton.LeftButton, pos=button.rect().center())
    qtbot.waitUntil(lambda: len(window.perspective_windows) == 1, timeout=SLOW_MS)
    win = window.perspective_windows[0]
    assert "rephoto-perspective-solver" in _names()
    win.saved_state = win.state  # nothing to ask about on closing
    win.close()
    qtbot.waitUntil(lambda: "rephoto-perspective-solver" not in _names(), timeout=SLOW_MS)
