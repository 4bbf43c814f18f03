"""The fold rule in the app (issue 8): lines with hand noise whose exact warp folds are shown
unfolded, the status bar says why the pairs miss; a drag leaves the rule to its release."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from gui_helpers import SLOW_MS, line, mouse, open_new_session, wait_for_state

from asapcore.experiments.robustness import noisy_facade

pytestmark = pytest.mark.gui


def test_noisy_lines_are_shown_unfolded_and_a_drag_defers_the_rule_to_its_release(qtbot, window, photos):
    # a facade placed with 1 px of hand noise on the 500 x 370 moving photo: its exact AAAP warp
    # folds 346 cells, the same lines at the hand's precision fold none
    sc = noisy_facade(np.random.default_rng(0), width=500, height=370)
    session = open_new_session(qtbot, window, *photos, line_pairs=sc.pairs)
    window.model.set_session(replace(session, method=replace(session.method, name="aaap")), "changed")
    wait_for_state(qtbot, window)
    result = window.model.result
    assert result.ok and result.warp.info["fold_rule"]["acted"] and result.warp.info["fold_rule"]["folded_before"] > 0
    assert len(result.warp.folded_cells) == 0 and not window.fold_label.isVisible()
    assert "to avoid folding the photo" in window.error_label.text()
    named = set(result.warp.conflicts)
    assert named and result.conflict_ids >= named
    row = window.pair_table.row_of(min(named))
    assert window.pair_table.item(row, 2).text().startswith("conflict ")
    assert "fold the photo" in window.pair_table.item(row, 2).toolTip()

    # drag a reference endpoint with real mouse events: the frames come without the rule (the
    # exact warp, folded, marked deferred) ...
    view = window.reference_view
    pid = sc.pairs[3].id
    start = window.model.session.find(pid).reference[1]
    points = line(start, (start[0] + 6, start[1] - 4), steps=6)
    mouse(view, "press", points[0])
    for p in points[1:]:
        mouse(view, "move", p)
    assert window.model.session.find(pid).reference[1] != start
    qtbot.waitUntil(lambda: window.model.result is not None
                    and window.model.result.request_id == window.last_request_id, timeout=SLOW_MS)
    frame = window.model.result
    assert window.model.phase == "changing"
    assert frame.ok and frame.warp.info["fold_rule"]["deferred"] and len(frame.warp.folded_cells) > 0
    # ... and the release solves the same state again, settled, with the rule
    mouse(view, "release", points[-1])
    wait_for_state(qtbot, window)
    final = window.model.result
    assert final.session is window.model.session and final.request_id > frame.request_id
    assert final.warp.info["fold_rule"]["acted"] and len(final.warp.folded_cells) == 0
    assert "to avoid folding the photo" in window.error_label.text()
