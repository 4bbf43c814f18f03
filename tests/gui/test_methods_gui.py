"""The registry in the GUI: the method list with its parameters, and the compare view."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, open_new_session, wait_for_state
from PySide6.QtCore import Qt
from PySide6.QtTest import QTest

from asapcore import LinePair, methods
from asapcore.methods.transform import MeshTransform

pytestmark = pytest.mark.gui


def _pairs():
    segs = [((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345)), ((420, 90), (430, 320))]
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i) for i, (a, b) in enumerate(segs, 1)]


def _menu_action(win, menu_title: str, text: str):
    for top in win.menuBar().actions():
        if top.text().replace("&", "") == menu_title:
            for a in top.menu().actions():
                if a.text().replace("&", "") == text:
                    return a
    raise AssertionError(f"no {menu_title} > {text}")


def test_method_list_offers_every_method_and_its_parameters(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    panel = window.method_panel
    listed = [panel.method.itemData(i) for i in range(panel.method.count())]
    assert set(methods.names()) <= set(listed)
    panel.method.setCurrentIndex(panel.method.findData("tri-asap"))
    assert window.model.session.method.name == "tri-asap"
    mesh = panel.findChild(type(panel.method), "param_mesh")
    assert mesh is not None
    qtbot.waitUntil(mesh.isVisible, timeout=SLOW_MS)
    assert not panel.beta.isEnabled()  # triangle ASAP has no beta
    mesh.setCurrentIndex(mesh.findData("equilateral"))
    assert dict(window.model.session.method.params) == {"mesh": "equilateral"}
    wait_for_state(qtbot, window)
    result = window.model.good_result
    assert result.ok and isinstance(result.warp, MeshTransform)
    assert len(result.warp.rest) != window.model.session.method.cells  # the equilateral mesh's vertices
    assert result.overlay is not None and result.overlay[..., 3].mean() > 50
    window.undo()
    assert dict(window.model.session.method.params) == {}
    window.undo()
    assert window.model.session.method.name == "auto"  # a new session's default (issue 10)
    assert window.method_panel.findChild(type(panel.method), "param_mesh") is None
    wait_for_state(qtbot, window)


def test_line_precision_typed_into_the_panel_softens_the_lines(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    panel = window.method_panel
    # a new session is auto (which sets its own precisions); the user picks AAAP to set one
    panel.method.setCurrentIndex(panel.method.findData("aaap"))
    assert window.model.session.method.name == "aaap"
    wait_for_state(qtbot, window)
    exact = window.model.good_result.warp.max_residual
    precision = panel.findChild(type(panel.method), "param_precision")
    assert precision is not None
    precision.lineEdit().selectAll()
    QTest.keyClicks(precision.lineEdit(), "2")
    QTest.keyClick(precision.lineEdit(), Qt.Key.Key_Return)
    assert window.model.session.method.params["precision"] == 2.0
    wait_for_state(qtbot, window)
    soft = window.model.good_result
    assert soft.ok and exact < 1e-4 < soft.warp.max_residual
    QTest.keyClick(precision.lineEdit(), Qt.Key.Key_A, Qt.KeyboardModifier.ControlModifier)
    QTest.keyClicks(precision.lineEdit(), "-3")
    QTest.keyClick(precision.lineEdit(), Qt.Key.Key_Return)
    assert window.model.session.method.params["precision"] == 2.0  # refused, the session unchanged
    wait_for_state(qtbot, window)


def test_compare_view_from_the_menu_renders_each_method_and_a_click_adopts_it(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    wait_for_state(qtbot, window)
    action = _menu_action(window, "View", "Compare Methods\u2026")
    assert action.isEnabled()
    action.trigger()
    dialog = window.compare_dialog
    qtbot.waitUntil(lambda: not dialog.running and len(dialog.results) == len(dialog.chosen_names()), timeout=120000)
    names = dialog.chosen_names()
    assert len(names) >= 4 and "aaap" in names and "homography" in names
    pictures = {}
    for name in names:
        button = dialog.buttons[name]
        result = dialog.results[name]
        assert result.ok, (name, result.error)
        assert not button.icon().isNull()
        label = button.text()
        assert label.startswith(methods.spec(name).label) and "solve" in label and label.endswith(" px")
        rms, measured, total = dialog.agreements[name]
        assert total == 4 and measured >= 2 and f"edges {rms:.2f} px" in label
        pictures[name] = result.overlay[..., :3].astype(int)
    # different methods give different pictures; on this planar facade (the moving photo is a
    # homography of the reference) the homography's edges agree at least as well as ASAP's
    assert np.abs(pictures["asap"] - pictures["homography"]).mean() > 1.0
    assert dialog.agreements["homography"][0] <= dialog.agreements["asap"][0] + 0.05
    # the session's method is the one marked; a click on another adopts it, one undoable edit
    assert dialog.buttons["auto"].isChecked()  # a new session's default (issue 10)
    n = window.undo_stack.count()
    qtbot.mouseClick(dialog.buttons["homography"], Qt.MouseButton.LeftButton)
    assert window.model.session.method.name == "homography"
    assert dialog.buttons["homography"].isChecked() and not dialog.buttons["auto"].isChecked()
    assert window.undo_stack.count() == n + 1
    assert window.method_panel.method.currentData() == "homography"
    wait_for_state(qtbot, window)
    assert window.model.good_result.ok
    window.undo()
    assert window.model.session.method.name == "auto"
    assert dialog.buttons["auto"].isChecked()
    dialog.close()
    wait_for_state(qtbot, window)


def test_compare_view_choice_of_methods_and_shortcut(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    wait_for_state(qtbot, window)
    assert window.act_compare.shortcut().toString() == "Ctrl+Shift+M"
    window.act_compare.trigger()
    dialog = window.compare_dialog
    qtbot.waitUntil(lambda: not dialog.running, timeout=120000)
    lst = dialog.methods
    for i in range(lst.count()):
        item = lst.item(i)
        want = item.data(Qt.ItemDataRole.UserRole) in ("mls-rigid", "tps")
        item.setCheckState(Qt.CheckState.Checked if want else Qt.CheckState.Unchecked)
    qtbot.mouseClick(dialog.render_button, Qt.MouseButton.LeftButton)
    qtbot.waitUntil(lambda: not dialog.running and len(dialog.results) == 2, timeout=120000)
    assert set(dialog.buttons) == {"reference", "mls-rigid", "tps"} and all(r.ok for r in dialog.results.values())
    dialog.close()


def test_a_registry_method_names_contradicting_pairs_like_the_engine(qtbot, window, photos):
    from dataclasses import replace

    from asapcore import PointPair

    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    panel = window.method_panel
    panel.method.setCurrentIndex(panel.method.findData("tri-asap"))
    wait_for_state(qtbot, window)
    good = window.model.good_result
    assert good.ok
    before = window.model.session
    p = moving_point((250, 200))
    conflict = replace(before, point_pairs=(PointPair(p, (250, 200), id=8), PointPair(p, (270, 210), id=9)))
    window.commit(before, conflict, "conflict")
    qtbot.waitUntil(lambda: window.model.result is not None and window.model.result.session is conflict, timeout=SLOW_MS)
    result = window.model.result
    # as the engine's path (issue 8): the least-squares warp is shown, the pairs named
    assert result.ok and set(result.warp.conflicts) == {8, 9} and result.conflict_ids >= {8, 9}
    window.undo()
    wait_for_state(qtbot, window)
