"""The default method ``auto`` in the GUI (issue 10): a new session uses it, the method panel
shows the candidate it chose, a drag keeps that choice and the release chooses again."""
from __future__ import annotations

import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, drag, line, mouse, open_new_session, wait_for_state

from asapcore import LinePair

pytestmark = pytest.mark.gui


def _pair(i, ref_a, ref_b):
    return LinePair(moving=(moving_point(ref_a), moving_point(ref_b)), reference=(ref_a, ref_b), id=i)


def test_new_session_is_auto_and_the_panel_shows_the_choice(qtbot, window, photos):
    win = window
    pairs = [_pair(1, (40, 60), (440, 60)), _pair(2, (60, 80), (60, 306)), _pair(3, (20, 345), (460, 345)),
             _pair(4, (440, 70), (430, 320))]
    open_new_session(qtbot, win, *photos, line_pairs=pairs)
    panel = win.method_panel
    assert win.model.session.method.name == "auto"
    assert panel.method.currentData() == "auto"
    assert panel.auto_choice.text() == "aaap-h soft 4 px"  # four lines: too few to choose by
    assert "fewer than 5 lines" in panel.auto_choice.toolTip()
    # two more lines drawn with the mouse in the moving view (the counterparts are proposed by
    # the current warp, so all six lines are those of one plane): leave-one-out now takes the
    # homography
    for a, b in (((124, 80), (124, 300)), ((170, 240), (400, 250))):
        drag(win.moving_view, line(moving_point(a), moving_point(b)))
        wait_for_state(qtbot, win)
    assert len(win.model.session.line_pairs) == 6
    qtbot.waitUntil(lambda: panel.auto_choice.text() == "homography", timeout=SLOW_MS)
    assert "leave-one-line-out (6 lines)" in panel.auto_choice.toolTip()
    assert win.model.result.warp.info["auto"]["reason"] == "leave-one-line-out"

    # a drag keeps the settled choice (no leave-one-out on drag frames) ...
    view = win.reference_view
    end = win.model.session.find(2).reference[1]
    path = line(end, (end[0] + 60, end[1] - 40), steps=10)
    drag(view, path, release=False)
    assert win.model.phase == "changing"

    def solved_while_dragging():
        r = win.model.result
        assert r is not None and r.session is win.model.session and r.ok

    qtbot.waitUntil(solved_while_dragging, timeout=SLOW_MS)
    report = win.model.result.warp.info["auto"]
    assert report["reason"] == "kept from the last settled edit" and report["choice"] == "homography"
    assert report["loo_rms_px"] == {}
    # ... and the release chooses again, on the worker, for the settled session
    mouse(view, "release", path[-1])
    # the release hands the same session value on, settled: wait for that request's own result
    qtbot.waitUntil(lambda: win.model.result is not None and win.model.result.request_id == win.last_request_id,
                    timeout=SLOW_MS)
    assert win.model.phase == "changed"
    report = win.model.result.warp.info["auto"]
    assert report["reason"] == "leave-one-line-out" and len(report["loo_rms_px"]) == 4
    assert panel.auto_choice.text() == report["choice"]
