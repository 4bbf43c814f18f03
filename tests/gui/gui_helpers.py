"""Helpers of the GUI tests: real mouse and key events on a view's viewport, waiting for solves."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
from PySide6.QtGui import QMouseEvent, QWheelEvent
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QApplication

NO_MODS = Qt.KeyboardModifier.NoModifier
LEFT = Qt.MouseButton.LeftButton


def to_viewport(view, scene_xy) -> QPointF:
    """Viewport position (float) of a scene (image pixel) point."""
    return view.viewportTransform().map(QPointF(float(scene_xy[0]), float(scene_xy[1])))


def mouse(view, kind: str, scene_xy, button=LEFT, modifiers=NO_MODS, at=None) -> None:
    """Send one real QMouseEvent ('press', 'move', 'release') to ``view``'s viewport.

    The position is the scene point ``scene_xy``, or the viewport point ``at`` when given.
    """
    vp = view.viewport()
    pos = QPointF(at) if at is not None else to_viewport(view, scene_xy)
    glob = QPointF(vp.mapToGlobal(pos.toPoint()))
    etype = {"press": QEvent.Type.MouseButtonPress, "move": QEvent.Type.MouseMove,
             "release": QEvent.Type.MouseButtonRelease}[kind]
    buttons = Qt.MouseButton.NoButton if kind == "release" else button
    ev_button = Qt.MouseButton.NoButton if kind == "move" else button
    ev = QMouseEvent(etype, pos, glob, ev_button, buttons, modifiers)
    QApplication.sendEvent(vp, ev)


def wheel(view, scene_xy, delta: int = 120) -> None:
    """A real wheel event over the scene point ``scene_xy``."""
    vp = view.viewport()
    pos = to_viewport(view, scene_xy)
    ev = QWheelEvent(pos, QPointF(vp.mapToGlobal(pos.toPoint())), QPoint(0, 0), QPoint(0, delta),
                     Qt.MouseButton.NoButton, NO_MODS, Qt.ScrollPhase.NoScrollPhase, False)
    QApplication.sendEvent(vp, ev)


def drag(view, points, button=LEFT, modifiers=NO_MODS, release=True) -> None:
    """Press at points[0], move through the rest, release at the last (scene coordinates)."""
    mouse(view, "press", points[0], button, modifiers)
    for p in points[1:]:
        mouse(view, "move", p, button, modifiers)
    if release:
        mouse(view, "release", points[-1], button, modifiers)


def line(a, b, steps=8):
    return [(a[0] + (b[0] - a[0]) * k / steps, a[1] + (b[1] - a[1]) * k / steps) for k in range(steps + 1)]


def key(widget, k, modifiers=NO_MODS) -> None:
    QTest.keyClick(widget, k, modifiers)


def open_new_session(qtbot, win, reference, moving, line_pairs=(), point_pairs=()):
    """Start a session on two photos and wait until its first warp is on screen."""
    from app.model import core

    session = core.Session.new(reference, moving)
    if line_pairs or point_pairs:
        session = replace(session, line_pairs=tuple(line_pairs), point_pairs=tuple(point_pairs))
    win.start_session(session, None)
    wait_for_state(qtbot, win)
    return win.model.session


def open_focused_session(qtbot, win, reference, moving, line_pairs=()):
    """:func:`open_new_session`, then the window made active: key presses and shortcuts reach it."""
    open_new_session(qtbot, win, reference, moving, line_pairs=line_pairs)
    win.activateWindow()
    qtbot.waitUntil(lambda: win.isActiveWindow(), timeout=SLOW_MS)
    return win


#: the longest any GUI wait may take (ms): a generous bound for a CI machine 2-3x slower than
#: a developer's, shared with other jobs; a wait on a condition returns as soon as it holds, so a
#: long bound costs nothing when things work
SLOW_MS = 60000


def open_from_welcome(qtbot, window, photo_path, *, discard_unsaved: bool = True):
    """A perspective window opened from the welcome page's button, its errors collected;
    its "Save changes?" question answered "discard" unless ``discard_unsaved`` is false
    (for tests of that question's real dialog)."""
    window.ask_path = lambda *a, **k: photo_path
    button = window.welcome.new_perspective_button
    QTest.mouseClick(button, LEFT, pos=button.rect().center())
    qtbot.waitUntil(lambda: len(window.perspective_windows) == 1, timeout=SLOW_MS)
    win = window.perspective_windows[0]
    win.errors = []
    win.show_error = lambda title, text: win.errors.append((title, text))
    if discard_unsaved:
        win.ask_unsaved = lambda: "discard"
    qtbot.waitExposed(win, timeout=SLOW_MS)
    return win


def wait_for_state(qtbot, win, timeout=SLOW_MS):
    """Wait until the overlay on screen was solved from the model's current session.

    The result must answer the window's latest request: a release hands the drag's last session
    value on again, settled, so a result of the same session value can still be the drag frame's.
    No photo may still be loading: a replaced photo is solved again once it arrives."""

    def done():
        r = win.model.result
        assert win.model.ready
        assert not win.document.loading(), f"photos still loading: {win.document.loading()}"
        assert r is not None and r.session is win.model.session
        assert r.request_id == win.last_request_id
        assert not r.ok or win.reference_view.overlay_item.drawn_request_id == win.model.good_result.request_id

    qtbot.waitUntil(done, timeout=timeout)


def repainted(qtbot, view, action, timeout=SLOW_MS) -> None:
    """Run ``action()``, then wait until ``view``'s viewport has painted after it.

    A paint always draws the current state, so the first paint after ``action`` returned shows
    its effect; a fixed ``qtbot.wait`` may end before the event loop got to it on a loaded
    machine, and the screen would still hold the old picture.  An action that asks for no
    repaint fails here (after ``timeout``)."""
    paints = []

    def seen(request_id):
        paints.append(request_id)

    view.painted.connect(seen)
    try:
        action()
        qtbot.waitUntil(lambda: bool(paints), timeout=timeout)
    finally:
        view.painted.disconnect(seen)


def drag_endpoint_to_rest(qtbot, win, view, pause_ms: int = 0, steps: int = 30):
    """Drag pair 1's reference endpoint 50 px with real mouse events (press, ``steps`` moves,
    release), then wait until the released state is solved, the worker idle and the view
    repainted after it: nothing queued or running can come after it.

    ``pause_ms`` lets the event loop deliver results between moves, as a real mouse does (0: a
    burst the worker supersedes).  Returns ``(first_drag, released, final)``: the result one move
    into the drag, the released session and the result shown for it."""
    start = win.model.session.find(1).reference[1]
    points = line(start, (start[0] - 40, start[1] + 30), steps=steps)
    mouse(view, "press", points[0])
    first_drag = None
    for k, p in enumerate(points[1:]):
        mouse(view, "move", p)
        if k == 0:
            qtbot.waitUntil(lambda: win.model.result is not None and win.model.result.request_id == win.last_request_id,
                            timeout=SLOW_MS)
            first_drag = win.model.result  # the state one move into the drag
        elif pause_ms:
            qtbot.wait(pause_ms)
    mouse(view, "release", points[-1])
    released = win.model.session
    assert released.find(1).reference[1] != start and win.model.phase == "changed"
    wait_for_state(qtbot, win)
    qtbot.waitUntil(lambda: not win.worker.busy, timeout=SLOW_MS)
    repainted(qtbot, view, view.viewport().update)
    return first_drag, released, win.model.good_result


def assert_shows_released_state(win, first_drag, released, final) -> None:
    """The picture on screen is the released state's: a fresh in-thread solve of it, rendered
    into the same frame, agrees within 1 level; a drag frame's picture would not (the first one
    is more than 5 px off)."""
    import numpy as np

    from app.model.solving import Solver, SolveRequest

    mov, ref = win.model.photos["moving"], win.model.photos["reference"]
    fresh = Solver().run(SolveRequest(0, 0, released, (mov.width, mov.height), (ref.width, ref.height), mov.bgra,
                                      win.preview_pixels, moving_factor=mov.bgra_factor, frame=final.frame))
    # (the drag's incremental solve and a fresh one agree far below a pixel; a stale frame is px off)
    np.testing.assert_allclose(final.warp.vertices, fresh.warp.vertices, atol=1e-3)
    assert final.overlay is not None and fresh.overlay is not None
    assert np.abs(final.overlay.astype(int) - fresh.overlay.astype(int)).max() <= 1
    assert first_drag is not None and first_drag.session is not released
    assert np.abs(first_drag.warp.vertices - final.warp.vertices).max() > 5


def wait_for_window(proc, data_dir: Path, timeout_s: float = 240.0) -> None:
    """Wait until the app started by ``proc`` has its window open on a session: its autosave lock
    (``locks/<pid>-*.lock``), written when the session opens, after Ctrl+C is handled.

    A fixed sleep could end before Python and Qt have even started on a loaded machine."""
    deadline = time.monotonic() + timeout_s
    while not list((data_dir / "locks").glob(f"{proc.pid}-*.lock")):
        assert proc.poll() is None, f"the app quit by itself: {proc.communicate()[1]}"
        assert time.monotonic() < deadline, f"no window after {timeout_s:g} s"
        time.sleep(0.05)


ROOT = Path(__file__).resolve().parents[2]


def crash_child(child_code: str, session_path, tmp_path: Path, app_data: Path) -> None:
    """Run ``child_code`` (it opens ``session_path``, edits until its recovery file is written,
    prints "written" and kills itself) in a fresh interpreter with its own app-data folder."""
    env = dict(os.environ, REPHOTO_DATA_DIR=str(app_data), PYTHONPATH=str(ROOT), QT_QPA_PLATFORM="offscreen")
    done = subprocess.run([sys.executable, "-c", child_code, str(session_path), str(tmp_path / "child.ini")],
                          capture_output=True, text=True, timeout=180, env=env, cwd=str(ROOT))
    assert done.returncode == -signal.SIGKILL, done.stderr[-2000:]
    assert "written" in done.stdout
