"""Editing with real mouse and key events on the views' viewports (pytest-qt, offscreen)."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, drag, key, line, mouse, open_new_session, to_viewport, wait_for_state, wheel
from PySide6.QtCore import QPointF, Qt
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QTableWidget

from app.model import edits
from asapcore import LinePair, PointPair

pytestmark = pytest.mark.gui

CTRL = Qt.KeyboardModifier.ControlModifier
SHIFT = Qt.KeyboardModifier.ShiftModifier
ALT = Qt.KeyboardModifier.AltModifier


def _pair(i, ref_a, ref_b, kind="flexible"):
    """A line pair on the generated facade, exact through the known homography."""
    return LinePair(moving=(moving_point(ref_a), moving_point(ref_b)), reference=(ref_a, ref_b), id=i, kind=kind)


@pytest.fixture
def aligned(qtbot, window, photos):
    """A session with three exact pairs (top edge, a window column, the bottom line)."""
    pairs = [_pair(1, (40, 60), (440, 60)), _pair(2, (60, 80), (60, 306)), _pair(3, (20, 345), (460, 345))]
    open_new_session(qtbot, window, *photos, line_pairs=pairs)
    return window


def test_draw_a_pair_in_the_moving_view_proposes_the_counterpart(qtbot, aligned):
    win = aligned
    warp = win.model.warp
    a, b = moving_point((124, 80)), moving_point((124, 120))
    drag(win.moving_view, line(a, b))
    assert win.undo_stack.count() == 1 and win.undo_stack.text(0) == "Add line pair 4"
    new = win.model.session.find(4)
    assert new.moving == (pytest.approx(a), pytest.approx(b))
    expected = warp(np.array([a, b]))
    np.testing.assert_allclose(np.array(new.reference), expected, atol=1e-6)
    wait_for_state(qtbot, win)
    assert win.pair_table.rowCount() == 4
    assert win.model.selection.pair_id == 4


def test_draw_in_the_reference_view_uses_the_inverse_warp(qtbot, aligned):
    win = aligned
    warp = win.model.warp
    a, b = (188.0, 142.0), (228.0, 142.0)
    drag(win.reference_view, line(a, b))
    new = win.model.session.find(4)
    assert new.reference == (pytest.approx(a), pytest.approx(b))
    np.testing.assert_allclose(np.array(new.moving), warp.inverse(np.array([a, b])), atol=1e-6)
    # and the proposal is where the photo really is (the pairs are exact): within a pixel or two
    np.testing.assert_allclose(np.array(new.moving), [moving_point(a), moving_point(b)], atol=2.0)


def test_drag_an_endpoint_changes_the_overlay_and_is_one_command(qtbot, aligned):
    win = aligned
    before = np.array(win.model.good_result.overlay, copy=True)
    stack_before = win.undo_stack.count()
    view = win.reference_view
    end = win.model.session.find(1).reference[1]
    path = line(end, (end[0] - 30, end[1] + 40), steps=12)
    drag(view, path, release=False)
    assert win.model.phase == "changing"
    assert win.undo_stack.count() == stack_before  # nothing pushed while dragging
    assert view.loupe.isVisible()
    mouse(view, "release", path[-1])
    assert not view.loupe.isVisible()
    assert win.undo_stack.count() == stack_before + 1
    assert win.model.session.find(1).reference[1] == pytest.approx(path[-1])
    wait_for_state(qtbot, win)
    after = win.model.good_result.overlay
    assert after.shape == before.shape
    assert np.mean(np.any(after != before, axis=2)) > 0.05  # a visible part of the overlay moved


def test_drag_a_whole_segment(qtbot, aligned):
    win = aligned
    ref = win.model.session.find(2).reference
    mid = ((ref[0][0] + ref[1][0]) / 2, (ref[0][1] + ref[1][1]) / 2)
    drag(win.reference_view, line(mid, (mid[0] + 12, mid[1] - 5)))
    moved = win.model.session.find(2).reference
    np.testing.assert_allclose(np.subtract(moved, ref), [[12, -5], [12, -5]], atol=1e-9)
    assert win.undo_stack.text(win.undo_stack.index() - 1) == "Move pair 2"


def test_delete_undo_redo_with_keys(qtbot, aligned):
    win = aligned
    view = win.moving_view
    end = win.model.session.find(3).moving[0]
    mouse(view, "press", end)
    mouse(view, "release", end)
    assert win.model.selection.pair_id == 3
    key(view, Qt.Key.Key_Delete)
    assert win.model.session.find(3) is None
    wait_for_state(qtbot, win)
    key(view, Qt.Key.Key_Z, CTRL)
    assert win.model.session.find(3) is not None
    wait_for_state(qtbot, win)
    key(view, Qt.Key.Key_Z, CTRL | SHIFT)
    assert win.model.session.find(3) is None
    wait_for_state(qtbot, win)
    assert win.undo_view.model().rowCount() >= 2  # the history view lists the edits


def test_snap_to_a_nearby_endpoint_makes_a_common_vertex(qtbot, aligned):
    win = aligned
    view = win.moving_view
    corner = win.model.session.find(1).moving[0]
    start = (corner[0] + 60, corner[1] + 90)
    near = (corner[0] + 2.0, corner[1] - 1.5)  # a few screen pixels away
    drag(view, line(start, near))
    new = win.model.session.find(4)
    assert new.moving[1] == corner  # exactly the same point
    # dragging that vertex now moves both pairs together, in one command
    n = win.undo_stack.count()
    drag(view, line(corner, (corner[0] + 5, corner[1] + 7)))
    assert win.model.session.find(1).moving[0] == win.model.session.find(4).moving[1]
    assert win.undo_stack.count() == n + 1


def test_ctrl_snaps_to_a_detected_line_segment(qtbot, aligned):
    win = aligned
    qtbot.waitUntil(lambda: win.document.detected("moving") is not None, timeout=SLOW_MS)
    segs = win.document.detected("moving")
    assert len(segs) > 5
    lengths = np.hypot(segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1])
    x0, y0, x1, y1 = segs[int(np.argmax(lengths))]
    t = 0.4
    on = (x0 + t * (x1 - x0), y0 + t * (y1 - y0))
    d = np.array([x1 - x0, y1 - y0]) / lengths.max()
    normal = np.array([-d[1], d[0]])
    off = (on[0] + 2.5 * normal[0], on[1] + 2.5 * normal[1])
    start = (on[0] + 40 * normal[0] + 5, on[1] + 40 * normal[1] + 5)
    if not win.moving_view.controller.on_photo(start):  # a drag cannot start off the photo
        start = (on[0] - 40 * normal[0] + 5, on[1] - 40 * normal[1] + 5)
    drag(win.moving_view, line(start, off), modifiers=CTRL)
    end = np.array(win.model.session.find(4).moving[1])
    # the end lies on a detected segment (distance ~0), not where the mouse was (2.5 px off)
    a, b = segs[:, :2], segs[:, 2:]
    t = np.clip(np.einsum("ij,ij->i", end - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
    dist = np.hypot(*(a + t[:, None] * (b - a) - end).T).min()
    assert dist < 1e-6
    assert np.hypot(*(end - np.array(off))) > 0.5



def test_arrow_keys_nudge_and_merge_into_one_command(qtbot, aligned):
    win = aligned
    view = win.reference_view
    p = win.model.session.find(1).reference[0]
    mouse(view, "press", p)
    mouse(view, "release", p)
    n = win.undo_stack.count()
    key(view, Qt.Key.Key_Right)
    key(view, Qt.Key.Key_Down, SHIFT)
    key(view, Qt.Key.Key_Left, ALT)
    moved = win.model.session.find(1).reference[0]
    assert moved == pytest.approx((p[0] + 1 - 0.1, p[1] + 10))
    assert win.undo_stack.count() == n + 1  # merged (same handle)
    key(view, Qt.Key.Key_Z, CTRL)
    assert win.model.session.find(1).reference[0] == pytest.approx(p)


def test_kind_and_enabled_from_the_list_and_from_the_menu(qtbot, aligned):
    win = aligned
    combo = win.pair_table.cellWidget(win.pair_table.row_of(2), 1)
    combo.setCurrentText("vertical")
    assert win.model.session.find(2).kind == "vertical"
    row = win.pair_table.row_of(3)
    item = win.pair_table.item(row, 3)
    item.setCheckState(Qt.CheckState.Unchecked)
    assert win.model.session.find(3).enabled is False
    wait_for_state(qtbot, win)
    # from the canvas: select pair 1 and use the Edit menu actions (their shortcuts)
    p = win.model.session.find(1).moving[0]
    mouse(win.moving_view, "press", p)
    mouse(win.moving_view, "release", p)
    win.kind_actions["linear"].trigger()
    assert win.model.session.find(1).kind == "linear"
    win.act_enabled.trigger()
    assert win.model.session.find(1).enabled is False
    menu = win.build_pair_menu()
    assert any(a.text() == "Kind" for a in menu.actions())
    menu.deleteLater()
    assert win.undo_stack.count() == 4


def test_point_pairs(qtbot, aligned):
    win = aligned
    win.act_tool_point.trigger()
    p = moving_point((300, 200))
    drag(win.moving_view, [p, (p[0] + 0.5, p[1])])
    pts = win.model.session.point_pairs
    assert len(pts) == 1 and pts[0].id == 4
    np.testing.assert_allclose(pts[0].reference, win.model.warp(np.array([pts[0].moving]))[0], atol=1e-6)
    wait_for_state(qtbot, win)
    assert 4 in win.model.warp.residuals


def test_zoom_pan_fit_and_one_to_one(qtbot, aligned):
    win = aligned
    view = win.reference_view
    target = (300.0, 200.0)
    pos = to_viewport(view, target)
    z0 = view.zoom()
    wheel(view, target, 120)
    assert view.zoom() > z0 * 1.1
    under = view.to_scene(pos)
    assert (under.x(), under.y()) == pytest.approx(target, abs=0.6)  # zoom towards the cursor
    # pan with the middle button: the scene point under the cursor follows it
    a = to_viewport(view, target)
    mouse(view, "press", target, Qt.MouseButton.MiddleButton)
    mouse(view, "move", None, Qt.MouseButton.MiddleButton, at=QPointF(a.x() + 40, a.y() + 25))
    mouse(view, "release", None, Qt.MouseButton.MiddleButton, at=QPointF(a.x() + 40, a.y() + 25))
    moved = view.to_scene(QPointF(a.x() + 40, a.y() + 25))
    assert (moved.x(), moved.y()) == pytest.approx(target, abs=1.0)
    assert win.undo_stack.count() == 0  # panning is no edit
    key(view, Qt.Key.Key_1)
    assert view.zoom() == pytest.approx(1.0)
    key(view, Qt.Key.Key_F)
    rect = view.mapToScene(view.viewport().rect()).boundingRect()
    assert rect.contains(view.photo_rect().adjusted(1, 1, -1, -1))


def test_space_drag_pans_instead_of_drawing(qtbot, aligned):
    win = aligned
    view = win.reference_view
    view.setFocus()
    QTest.keyPress(view, Qt.Key.Key_Space)
    c0 = view.centre_scene()
    drag(view, line((200, 200), (260, 230)))
    QTest.keyRelease(view, Qt.Key.Key_Space)
    assert len(win.model.session.line_pairs) == 3  # nothing drawn
    assert view.centre_scene() != c0


def test_linked_views_follow(qtbot, aligned):
    win = aligned
    win.act_linked.setChecked(True)
    win.moving_view.zoom_by(2.0, QPointF(100, 100))
    c = win.moving_view.centre_scene()
    expected = win.model.warp(np.array([[c.x(), c.y()]]))[0]
    got = win.reference_view.centre_scene()
    assert (got.x(), got.y()) == pytest.approx(tuple(expected), abs=1.0)
    assert win.reference_view.zoom() == pytest.approx(win.moving_view.zoom())


def test_swipe_divider_drags(qtbot, aligned):
    win = aligned
    win.options.mode = "swipe"
    view = win.reference_view
    x = view.swipe_x()
    drag(view, line((x, 30), (100, 30)))
    assert view.swipe_x() == pytest.approx(100, abs=1.0)
    assert len(win.model.session.line_pairs) == 3


def test_status_bar_folds_and_conflicts(qtbot, aligned):
    win = aligned
    # the exact solve names contradicting pairs; the default auto's soft lines absorb them, so
    # this test picks AAAP (exact lines) in the method panel, as a user would
    win.method_panel.method.setCurrentIndex(win.method_panel.method.findData("aaap"))
    wait_for_state(qtbot, win)
    assert "solve" in win.status_labels["solve"].text()
    assert "residual" in win.status_labels["residual"].text()
    assert not win.fold_label.isVisible()
    good = win.model.good_result
    # two point pairs pin one moving point to two places: the solver says which pairs conflict
    before = win.model.session
    from dataclasses import replace

    p = moving_point((250, 200))
    conflict = replace(before, point_pairs=(PointPair(p, (250, 200), id=8), PointPair(p, (270, 210), id=9)))
    win.commit(before, conflict, "conflict")
    qtbot.waitUntil(lambda: win.model.result is not None and win.model.result.session is conflict, timeout=SLOW_MS)
    # a contradiction no longer blanks the warp: it is solved in least squares, the pairs marked
    result = win.model.result
    assert result.ok and result.warp is not None
    assert set(result.warp.conflicts) == {8, 9} and result.conflict_ids >= {8, 9}
    assert win.model.good_result is result  # the least-squares warp is what the overlay shows
    assert "contradict" in win.error_label.text() and "8" in win.error_label.text()
    table = win.findChild(QTableWidget)
    if table is not None:
        texts = [table.item(r, 2).text() for r in range(table.rowCount()) if table.item(r, 2) is not None]
        assert sum(t.startswith("conflict ") and t.endswith(" px") for t in texts) == 2  # with its miss
    assert good is not None
    win.undo()
    wait_for_state(qtbot, win)
    assert win.error_label.text() == ""
    # a pair pulled across another folds cells over: the warning shows
    s = win.model.session
    folded = edits.put_pair(s, LinePair(moving=s.find(1).moving, reference=((440, 300), (40, 300)), id=1))
    win.commit(s, folded, "fold")
    wait_for_state(qtbot, win)
    assert win.model.good_result.folded > 0
    assert win.fold_label.isVisible() and "fold" in win.fold_label.text()


def test_on_line_kind_by_its_shortcut(qtbot, aligned):
    win = aligned
    assert win.kind_actions["on-line"].shortcut().toString() == "Ctrl+6"
    p = win.model.session.find(1).moving[0]
    mouse(win.moving_view, "press", p)
    mouse(win.moving_view, "release", p)
    key(win.moving_view, Qt.Key.Key_6, CTRL)
    assert win.model.session.find(1).kind == "on-line"
    wait_for_state(qtbot, win)
    result = win.model.result
    assert result.ok and result.warp.conflicts == {}
    combo = win.pair_table.cellWidget(win.pair_table.row_of(1), 1)
    assert combo.currentText() == "on-line"
