"""The live solve (issue 9): solves per drag counted through real mouse events, a release of a
solved drag frame adds no solve and no render, and the worker never reads a photo header."""
from __future__ import annotations

from dataclasses import replace

import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, line, mouse, wait_for_state

from app.model import core
from app.model.photos import load_photo
from app.model.solving import Solver, SolveRequest
from asapcore import LinePair

pytestmark = pytest.mark.gui


def _session(photos, method="aaap"):
    """Three line pairs of one plane; ``method`` "auto" is the default of new sessions."""
    pairs = [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
             for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]
    chosen = core.Method() if method == "auto" else core.Method.from_preset(method)
    return replace(core.Session.new(*photos, chosen), line_pairs=tuple(pairs))


def _answered(win):
    """The result on screen answers the window's latest request, for the model's session."""
    r = win.model.result
    return r is not None and r.request_id == win.last_request_id and r.session is win.model.session


def test_a_drag_solves_once_per_frame_at_most_and_its_release_adds_no_solve(qtbot, window, photos):
    win = window
    win.start_session(_session(photos), None)
    wait_for_state(qtbot, win)
    solver = win.worker.solver
    agreements = []
    win.model.events.agreement.connect(agreements.append)
    view = win.reference_view
    end = win.model.session.find(2).reference[1]
    path = line(end, (end[0] + 40, end[1] - 30), steps=6)
    solves0, renders0 = solver.solves, solver.renders
    mouse(view, "press", path[0])
    for p in path[1:]:
        mouse(view, "move", p)
    assert win.model.phase == "changing"
    qtbot.waitUntil(lambda: _answered(win), timeout=SLOW_MS)  # the last frame is solved and drawn
    frames = solver.solves - solves0
    assert 1 <= frames <= len(path) - 1  # never more solves than frames (superseded ones: fewer)
    assert solver.renders - renders0 == frames
    drawn = win.model.result
    solves, renders = solver.solves, solver.renders
    agreements.clear()

    mouse(view, "release", path[-1])
    assert win.model.phase == "changed"
    wait_for_state(qtbot, win)
    settled = win.model.result
    assert settled.request_id > drawn.request_id and settled.session == drawn.session
    assert (solver.solves, solver.renders) == (solves, renders)  # no second solve, no second render
    assert settled.warp is drawn.warp and settled.overlay is drawn.overlay
    # the settled extras still come: the edge-agreement figures of the released state
    qtbot.waitUntil(lambda: bool(agreements), timeout=SLOW_MS)
    assert set(agreements[-1]) == {p.id for p in win.model.session.line_pairs}
    assert win.undo_stack.count() >= 1 and win.undo_stack.canUndo()


def _request(rid, session, ref, mov, settled):
    return SolveRequest(rid, 0, session, (mov.width, mov.height), (ref.width, ref.height), mov.bgra, 300_000,
                        reference_display=ref.display, moving_full=mov.display, settled=settled)


def test_the_solver_reuses_only_the_same_state(photos):
    ref, mov = load_photo(photos[0]), load_photo(photos[1])
    session = _session(photos)
    solver = Solver()
    frame = solver.run(_request(1, session, ref, mov, settled=False))
    again = solver.run(_request(2, session, ref, mov, settled=True))
    assert (solver.solves, solver.renders) == (1, 1)
    assert again.warp is frame.warp and again.overlay is frame.overlay
    moved = replace(session, line_pairs=(replace(session.line_pairs[0], reference=((40, 62), (440, 58))),
                                         *session.line_pairs[1:]))
    other = solver.run(_request(3, moved, ref, mov, settled=True))
    assert (solver.solves, solver.renders) == (2, 2) and other.warp is not frame.warp
    # a request that is not settled (a drag frame) is always solved, even for a known state
    solver.run(_request(4, moved, ref, mov, settled=False))
    assert solver.solves == 3
    solver.reuse_settled = False  # the loop as before issue 9 (a benchmark's "before")
    solver.run(_request(5, moved, ref, mov, settled=True))
    assert (solver.solves, solver.renders) == (4, 4)


def test_auto_makes_its_settled_choice_on_release_without_a_second_render(photos):
    ref, mov = load_photo(photos[0]), load_photo(photos[1])
    session = _session(photos, "auto")
    solver = Solver()
    solver.run(_request(1, session, ref, mov, settled=True))  # chooses
    frame = solver.run(_request(2, session, ref, mov, settled=False))  # a drag frame keeps the choice
    assert frame.warp.info["auto"]["reason"] == "kept from the last settled edit"
    renders = solver.renders
    settled = solver.run(_request(3, session, ref, mov, settled=True))
    assert settled.warp.info["auto"]["reason"] != "kept from the last settled edit"
    assert settled.warp.info["auto"]["index"] == frame.warp.info["auto"]["index"]
    assert solver.renders == renders and settled.overlay is frame.overlay


def test_the_worker_reads_no_photo_header(photos, monkeypatch):
    """The snapshot knows the photo sizes: solving, even preparing a new Warper, reads no file."""
    import asapcore.limits

    ref, mov = load_photo(photos[0]), load_photo(photos[1])
    reads = []
    real = asapcore.limits.photo_size
    monkeypatch.setattr(asapcore.limits, "photo_size", lambda *a, **k: reads.append(a) or real(*a, **k))
    solver = Solver()
    session = _session(photos)
    for k, cells in enumerate((60, 60, 30)):  # the third prepares the Warper anew
        s = replace(session, method=replace(session.method, cells=cells))
        assert solver.run(_request(k, s, ref, mov, settled=False)).ok
    assert solver.rebuilds == 2 and reads == []


def test_a_ctrl_c_while_the_window_is_built_leaves_no_thread_running(qtbot, settings, monkeypatch):
    """Under load the window can take seconds to build; Ctrl+C then raises inside the constructor
    and the launcher exits: no thread may be running by then (Qt aborts the process otherwise)."""
    import app.qt.main_window as mw
    from app.qt.worker import running_threads

    def interrupted(window):
        raise KeyboardInterrupt

    monkeypatch.setattr(mw, "Autosaver", interrupted)  # a late step of the construction
    with pytest.raises(KeyboardInterrupt):
        mw.MainWindow(settings=settings)
    assert running_threads() == []


def test_the_perspective_window_runs_on_the_shared_live_solve(qtbot, window, photos):
    """One worker and one stale-result rule for both modes (issue 9)."""
    from app.model.live import LiveSolve
    from app.qt.perspective_entry import open_window
    from app.qt.worker import SolverWorker
    from asapcore.perspective import correct as P

    win = open_window(window, P.new_session(photos[1]), None)
    win.ask_unsaved = lambda: "discard"
    assert isinstance(win.worker, SolverWorker) and isinstance(win.live, LiveSolve)
    first = win.request_solve()
    for _ in range(20):
        last = win.request_solve()
    assert last == first + 20
    # the newest request is shown (the first segment detection may still add one of its own)
    qtbot.waitUntil(lambda: win.shown_id == win.last_request_id >= last, timeout=SLOW_MS)
    assert win.result.request_id == win.last_request_id
    win.close()
