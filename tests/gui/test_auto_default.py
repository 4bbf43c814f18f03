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


def test_auto_marks_pairs_that_contradict_and_says_it_is_choosing(qtbot, window, photos):
    """Under auto (whose soft lines absorb a contradiction) two pairs that disagree are still
    marked, with their miss in px, in the pair table and the status line; a drag that makes them
    agree clears the marks, and while that settled edit's choice is made the panel says so."""
    from PySide6.QtWidgets import QTableWidget

    win = window
    refs = [((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345)), ((440, 70), (430, 320)),
            ((124, 80), (124, 300)), ((170, 240), (400, 250))]
    pairs = [_pair(i, a, b) for i, (a, b) in enumerate(refs, 1)]
    pairs.append(_pair(7, (250, 120), (250, 290)))
    # the same moving line again, its reference end 30 px to the right: the two cannot both hold
    eight = _pair(8, (250, 120), (250, 290))
    pairs.append(LinePair(moving=eight.moving, reference=((250, 120), (280, 290)), id=8))
    open_new_session(qtbot, win, *photos, line_pairs=pairs)
    assert win.model.session.method.name == "auto"
    result = win.model.result
    assert result.warp.info["auto"]["choice"] != "aaap"  # soft lines or least squares: nothing refused
    c = dict(result.warp.conflicts)
    # and pair 6, which crosses them: as flexible lines, 7 and 8 pin each shared sample at the
    # crossing of their two reference lines, and holding 6 exactly beside that needed vertices
    # 11,861 px away; the exact solve gives up its row there (the reach rule, issue 8), and in
    # the warp shown 6 misses by ~3.9 px
    assert set(c) == {6, 7, 8} and result.conflict_ids == {6, 7, 8}
    assert all(v > 1.0 for v in c.values())  # each a visible share of the 30 px
    status = win.error_label.text()
    assert "Pairs" in status and "contradict" in status and "px" in status
    table = win.findChild(QTableWidget)

    def marked():
        return [table.item(r, 2).text() for r in range(table.rowCount()) if table.item(r, 2).text().startswith("conflict")]

    assert len(marked()) == 3 and all(t.endswith(" px") for t in marked())
    # drag pair 8's reference end onto pair 7's with the mouse: they agree again
    view = win.reference_view
    drag(view, line((280, 290), (250, 290), steps=8), release=False)
    mouse(view, "release", (250, 290))
    assert win.method_panel.auto_choice.text() == "choosing\u2026"  # set by the release, before any result
    qtbot.waitUntil(lambda: win.model.result is not None and win.model.result.request_id == win.last_request_id,
                    timeout=SLOW_MS)
    result = win.model.result
    assert win.model.session.find(8).reference[1] == pytest.approx((250, 290), abs=1.0)
    assert result.warp.info["auto"]["reason"] == "leave-one-line-out"
    assert win.method_panel.auto_choice.text() == result.warp.info["auto"]["choice"]
    assert dict(result.warp.conflicts) == {} and marked() == [] and win.error_label.text() == ""
