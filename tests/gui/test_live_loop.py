"""The live loop of issue 9: a mouse release shows the drag's last result without a second solve,
and the app hands the GIL over often enough for the GUI thread."""
from __future__ import annotations

import sys
from dataclasses import replace

import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, line, mouse, open_new_session, wait_for_state

from app.qt.worker import LIVE_PATHS, live_path
from asapcore import LinePair

pytestmark = pytest.mark.gui


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]


def _drag_endpoint_and_hold(qtbot, window):
    """Drag pair 1's second reference endpoint with real mouse events, keep the button down and
    wait for the overlay of the last move; returns that result and the release point."""
    view = window.reference_view
    start = window.model.session.find(1).reference[1]
    points = line(start, (start[0] - 30, start[1] + 25), steps=10)
    mouse(view, "press", points[0])
    for p in points[1:]:
        mouse(view, "move", p)
    moved_to = window.model.session.find(1).reference[1]
    assert moved_to != start  # the drag moved the endpoint
    # only the answer to the latest request (the last move) satisfies this
    qtbot.waitUntil(lambda: window.model.result is not None
                    and window.model.result.request_id == window.last_request_id, timeout=SLOW_MS)
    assert window.model.phase == "changing"
    return window.model.result, points[-1]


@pytest.mark.parametrize("method", ["aaap", "auto"])
def test_a_release_shows_the_drags_last_result_without_solving_it_again(qtbot, window, photos, method):
    session = open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    window.model.set_session(replace(session, method=replace(session.method, name=method)), "changed")
    wait_for_state(qtbot, window, timeout=SLOW_MS)
    drag_result, end = _drag_endpoint_and_hold(qtbot, window)
    solver = window.worker.solver
    solves0, renders0 = solver.solves, solver.renders
    agreements = []
    window.model.events.agreement.connect(agreements.append)

    mouse(window.reference_view, "release", end)
    assert window.model.phase == "changed"
    assert window.last_request_id > drag_result.request_id  # the release asked again, settled
    wait_for_state(qtbot, window, timeout=SLOW_MS)
    final = window.model.result
    assert final.request_id == window.last_request_id and final.session is window.model.session
    if method == "auto":
        # a settled edit is where auto chooses its candidate: that choice is solved once more
        assert solver.solves == solves0 + 1
        assert final.warp is not drag_result.warp
    else:
        assert solver.solves == solves0 and solver.renders == renders0 and final.reused
        assert final.warp is drag_result.warp and final.overlay is drag_result.overlay
        assert window.reference_view.overlay_item.drawn_request_id == final.request_id
    # the settled-only work still runs for the settled state: its edge offsets arrive
    qtbot.waitUntil(lambda: bool(agreements), timeout=SLOW_MS)
    assert set(agreements[-1]) == {p.id for p in window.model.session.line_pairs}


def test_an_edit_after_the_release_is_solved(qtbot, window, photos):
    session = open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    window.model.set_session(replace(session, method=replace(session.method, name="aaap")), "changed")
    wait_for_state(qtbot, window, timeout=SLOW_MS)
    drag_result, end = _drag_endpoint_and_hold(qtbot, window)
    mouse(window.reference_view, "release", end)
    wait_for_state(qtbot, window, timeout=SLOW_MS)
    solves0 = window.worker.solver.solves
    window.undo_stack.undo()  # a settled state other than the one shown: solved, not reused
    wait_for_state(qtbot, window, timeout=SLOW_MS)
    assert window.worker.solver.solves == solves0 + 1 and not window.model.result.reused
    assert window.model.result.warp is not drag_result.warp
    assert window.model.session.find(1).reference[1] != drag_result.session.find(1).reference[1]


def test_the_app_runs_the_after_path(window):
    assert live_path() == "after" and window.worker.solver.reuse_settled
    assert sys.getswitchinterval() == pytest.approx(LIVE_PATHS["after"].switch_interval)
    from asapcore.rendering import preview

    assert preview.lattice() == LIVE_PATHS["after"].lattice


def test_the_bench_compares_both_paths_in_one_run_and_restores_the_app_s(qapp, window):
    from app.qt import bench

    if not bench.Path(bench.__file__).parents[2].joinpath("resources", "demo").exists():
        pytest.skip("no demo session in this checkout")
    f = bench.run(moves=20, interval_ms=8, app=qapp, paths=("before", "after"), rounds=1)
    assert [d["path"] for d in f["drags"]] == ["before", "after"]
    for name in ("before", "after"):
        figures = f["paths"][name]
        assert figures["moves"] == 20 and figures["latency_median_ms"] > 0 and figures["results_shown"] >= 1
        assert figures["frame_latency_median_ms"] > 0
    # each drawn frame's stamps: the mean stages add up to the whole path (event -> paint done)
    stages = f["drags"][-1]["stages"]
    parts = [stages[f"{name} (mean)"] for name, _, _ in bench.STAGES[:-1]]
    assert all(p >= 0 for p in parts[1:])  # (the event itself is stamped before the handler runs)
    assert sum(parts) == pytest.approx(stages["event -> paint done (mean)"], abs=1e-6)
    assert f["errors"] == []
    assert live_path() == "after" and sys.getswitchinterval() == pytest.approx(0.0005)
    steps = bench.worker_steps(frames=3, rounds=1)
    assert set(steps) == {"before", "last-stop", "after"}
    assert all(v["solve_ms"] > 0 and v["render_ms"] > 0 for v in steps.values())
    assert live_path() == "after"
