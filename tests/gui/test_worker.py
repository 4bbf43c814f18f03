"""The live solver: one worker thread fed snapshots, newer ones superseding, stale results dropped."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, open_new_session, wait_for_state

from app.model import core, edits
from app.model.photos import load_photo
from app.model.solving import Solver, SolveRequest
from asapcore import LinePair

pytestmark = pytest.mark.gui


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]


def test_a_burst_of_200_edits_ends_with_the_overlay_of_the_last_state(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    model = window.model
    start = model.session
    shown = []
    window.resultShown.connect(shown.append)  # a GUI-thread relay: results arrive here, queued
    superseded0 = window.worker.superseded_total
    first_id = window.last_request_id
    p = start.find(1).reference[1]
    state = start
    for k in range(200):
        state = edits.move_parts(start, [(1, "reference", 1, (p[0] - 0.2 * k, p[1] + 0.15 * k))])
        model.set_session(state, "changing")
    model.set_session(state, "changed")
    last_id = window.last_request_id
    assert last_id - first_id == 201
    qtbot.waitUntil(lambda: bool(shown) and shown[-1].request_id == last_id, timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    final = shown[-1]
    assert final.session is state
    assert model.good_result is final
    # coalesced: far fewer solves than edits, the rest superseded while pending
    assert len(shown) < 60
    assert window.worker.superseded_total - superseded0 >= 200 - len(shown)
    ids = [r.request_id for r in shown]
    assert ids == sorted(ids)  # never an older result after a newer one
    # the overlay on screen is exactly the render of the last state (same solve, same render)
    mov = load_photo(photos[1])
    ref = model.photos["reference"]
    direct = Solver().run(SolveRequest(0, 0, state, (mov.width, mov.height), (ref.width, ref.height), mov.bgra,
                                       window.preview_pixels))
    np.testing.assert_array_equal(final.overlay, direct.overlay)
    assert window.reference_view.overlay_item.drawn_request_id == last_id


def test_stale_results_are_dropped(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    good = window.model.good_result
    from dataclasses import replace

    from PySide6.QtCore import QCoreApplication

    # through the worker's own signal (queued to the GUI thread, as the worker's results come)
    older = replace(good, request_id=good.request_id - 1)
    window.worker.result_ready.emit(older)
    QCoreApplication.processEvents()  # delivers the queued call posted just now
    assert window.model.good_result is good
    other_session = replace(good, request_id=good.request_id + 50, generation=good.generation - 1)
    window.worker.result_ready.emit(other_session)
    QCoreApplication.processEvents()
    assert window.model.good_result is good
    newer = replace(good, request_id=good.request_id + 50)  # the rule lets a newer one through
    window.worker.result_ready.emit(newer)
    QCoreApplication.processEvents()
    assert window.model.good_result is newer


def test_the_warper_is_rebuilt_only_when_grid_or_energy_change(photos):
    ref, mov = photos
    # the engine's own path (AAAP, exact lines): new sessions default to auto, which softens them
    session = edits.put_pair(edits.put_pair(core.Session.new(ref, mov, core.Method.from_preset("aaap")), _pairs()[0]), _pairs()[1])
    from PIL import Image

    size = Image.open(mov).size
    solver = Solver()
    r1 = solver.run(SolveRequest(1, 0, session, size, size))
    moved = edits.move_parts(session, [(1, "reference", 0, (45.0, 62.0))])
    r2 = solver.run(SolveRequest(2, 0, moved, size, size))
    assert (r1.rebuilt, r2.rebuilt, solver.rebuilds) == (True, False, 1)
    assert r1.ok and r2.ok and not np.allclose(r1.warp.vertices, r2.warp.vertices)
    for change in ({"beta": 1e-2}, {"cells": 30}, {"border": "fixed"}, {"samples_per_cell": 2.0}):
        solver.run(SolveRequest(3, 0, edits.set_method(moved, **change), size, size))
    assert solver.rebuilds == 5
    bad = edits.set_method(moved, border="fixed")
    r = solver.run(SolveRequest(4, 0, edits.put_pair(bad, LinePair(moving=((0, 0), (100, 0)), reference=((10, 10), (110, 10)),
                                                              id=9)), size, size))
    # a line on the fixed border asked to move: no longer an error (issue 8), the warp holds the
    # border and names the pair that misses
    assert r.ok and 9 in r.warp.conflicts and 9 in r.conflict_ids


def test_method_panel_edits_are_commands_and_rebuild(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    panel = window.method_panel
    i = panel.method.findData("asap")
    panel.method.setCurrentIndex(i)
    assert window.model.session.method.name == "asap"
    assert window.model.session.method.beta == pytest.approx(3.0)
    panel.cells.setValue(40)
    panel.cells.setValue(41)  # consecutive steps of one spin box merge
    panel.border.setCurrentText("sliding")
    assert window.undo_stack.count() == 3
    wait_for_state(qtbot, window)
    assert window.model.good_result.warp.grid.nx == 41 or window.model.good_result.warp.grid.ny == 41
    # the beta slider: live while dragging, one command on release
    panel.method.setCurrentIndex(panel.method.findData("aaap"))
    n = window.undo_stack.count()
    panel.beta.setSliderDown(True)
    panel.beta.setValue(-200)
    panel.beta.setValue(-250)
    assert window.model.phase == "changing"
    assert window.undo_stack.count() == n
    panel.beta.setSliderDown(False)
    assert window.undo_stack.count() == n + 1
    assert window.model.session.method.beta == pytest.approx(10 ** -2.5)
    wait_for_state(qtbot, window)
    window.undo()
    assert window.model.session.method.beta == pytest.approx(1e-3)
    wait_for_state(qtbot, window)


def test_a_shrunk_preview_source_renders_the_same_picture(photos):
    import cv2

    from app.model.solving import scaled_warp

    ref, mov = photos
    session = core.Session.new(ref, mov)
    for p in _pairs():
        session = edits.put_pair(session, p)
    warp = session.warper().solve(session.enabled_pairs())  # the grid Warp scaled_warp resizes
    full = load_photo(mov)
    h, w = full.display.shape[:2]
    factor = 0.5
    small = cv2.resize(full.display, (round(w * factor), round(h * factor)), interpolation=cv2.INTER_AREA)
    out = (360, 480)
    a, ma = core.render(full.display, warp, out, quality="preview")
    b, mb = core.render(small, scaled_warp(warp, factor), out, quality="preview")
    assert np.mean(ma != mb) < 0.01
    both = ma & mb
    a_blur = cv2.GaussianBlur(a, (5, 5), 1.0).astype(float)
    assert np.abs(a_blur[both] - b.astype(float)[both]).mean() < 6.0
