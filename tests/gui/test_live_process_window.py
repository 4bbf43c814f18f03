"""The live solve's child process in the window (issue 9): a drag with real mouse events is
solved and drawn by the child and, after the release, the overlay on screen is the released
state's; File > Quit ends the child, even one that no longer answers."""
from __future__ import annotations

import os
import signal
from dataclasses import replace
from multiprocessing import shared_memory

import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, assert_shows_released_state, drag_endpoint_to_rest, line, mouse, wait_for_state
from journey_helpers import menu_action

from app.model import core
from app.model.live_process import ProcessSolver
from app.qt.worker import LIVE_PATHS, live_path
from asapcore import LinePair

pytestmark = pytest.mark.gui
#: the child imports numpy, scipy and OpenCV before it answers: slow on a loaded machine
START_MS = 120_000


def _session(photos):
    pairs = [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
             for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]
    return replace(core.Session.new(*photos, core.Method.from_preset("aaap")), line_pairs=tuple(pairs))


def _serving(qtbot, win) -> ProcessSolver:
    """Open the session and wait until the child answers the window's requests."""
    solver = win.worker.solver
    assert isinstance(solver, ProcessSolver) and solver.use_process
    win.start_session(_session(win.test_photos), None)
    wait_for_state(qtbot, win)

    def answered_by_the_child():
        if solver.remote_runs == 0:
            win.request_solve()  # the child started with the first request; ask until it answers
            return False
        return True

    qtbot.waitUntil(answered_by_the_child, timeout=START_MS)
    wait_for_state(qtbot, win)
    return solver


@pytest.fixture
def win(window, photos):
    window.test_photos = photos
    return window


def test_the_app_drags_in_the_child_process(win):
    assert live_path() == "after" and LIVE_PATHS["after"].live_process
    assert isinstance(win.worker.solver, ProcessSolver) and win.worker.solver.use_process


def test_a_drag_is_drawn_by_the_child_and_the_release_shows_the_released_state(qtbot, win):
    view = win.reference_view
    solver = _serving(qtbot, win)
    shown = []
    win.resultShown.connect(shown.append)
    runs0, local0 = solver.remote_runs, solver.local.solves
    first_drag, released, final = drag_endpoint_to_rest(qtbot, win, view, pause_ms=3)
    # every frame of the drag came from the child, none from the thread
    drag_frames = [r for r in shown if r.session is not released]
    assert drag_frames and solver.remote_runs >= runs0 + len(drag_frames) and solver.local.solves == local0
    assert final.session is released and view.overlay_item.drawn_request_id == final.request_id
    ids = [r.request_id for r in shown]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)  # never an older result after a newer one
    assert_shows_released_state(win, first_drag, released, final)


def test_dragging_an_endpoint_two_lines_share_keeps_the_other_lines_factor_in_the_child(qtbot, win):
    # the canvas carries every endpoint at the pointer: pairs 1 and 2 meet at (40, 60), and a
    # drag of that corner edits both on every frame; the child's solver keeps the factor of the
    # other rows for the two of them (asapcore.solve.drag), as it does for one line
    view = win.reference_view
    solver = _serving(qtbot, win)
    corner = (40.0, 60.0)
    session = win.model.session
    pairs = [replace(p, reference=(corner, p.reference[1])) if p.id == 2 else p for p in session.line_pairs]
    pairs = [replace(p, moving=(moving_point(corner), p.moving[1])) if p.id == 2 else p for p in pairs]
    win.start_session(replace(session, line_pairs=tuple(pairs)), None)
    qtbot.waitUntil(lambda: solver.remote_runs > 0 and not win.worker.busy, timeout=START_MS)
    wait_for_state(qtbot, win)
    shown = []
    win.resultShown.connect(shown.append)
    runs0 = solver.remote_runs
    points = line(corner, (corner[0] + 30, corner[1] + 24), steps=16)
    mouse(view, "press", points[0])
    layers = []
    for p in points[1:]:
        mouse(view, "move", p)
        qtbot.wait(25)  # as a hand moves: the frames come back between the moves
        layers.append(view.pairs_item._layer)
    mouse(view, "release", points[-1])
    # the other pairs' layer is drawn once for the drag: the carried pair is drawn live, as the
    # dragged one is, instead of invalidating the layer on every paint
    assert all(layer is layers[0] for layer in layers)
    wait_for_state(qtbot, win)
    released = win.model.session
    end = released.find(1).reference[0]
    assert end == released.find(2).reference[0] and end == pytest.approx(points[-1], abs=1e-6)  # both moved
    frames = [r for r in shown if r.session is not released and r.warp is not None]
    assert len(frames) >= 3 and solver.remote_runs > runs0
    dragged = [r.warp.info["dragged"] for r in frames]
    assert dragged.count(2) >= len(frames) - 2, dragged  # all but the drag's first frames


@pytest.mark.parametrize("answering", [True, False])
def test_file_quit_ends_the_child_even_one_that_does_not_answer(qtbot, win, answering):
    solver = _serving(qtbot, win)
    pid = solver.process.pid
    names = [solver._image[1].name, solver._output.name]
    if not answering:
        os.kill(pid, signal.SIGSTOP)  # hung: it reads no "stop" and takes no SIGTERM
    menu_action(win, "File", "Quit").trigger()
    qtbot.waitUntil(lambda: not win.isVisible(), timeout=SLOW_MS)
    assert solver.process is None and not win.worker.isRunning()
    assert solver.exitcode == (0 if answering else -signal.SIGKILL)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # gone and reaped: no zombie
    for name in names:
        with pytest.raises(FileNotFoundError):
            shared_memory.SharedMemory(name=name)
