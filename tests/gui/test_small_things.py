"""The smaller things a photographer met (issue 7 item 10), each through what a person uses."""
from __future__ import annotations

import io

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, drag, line, mouse, open_focused_session, repainted, to_viewport
from journey_helpers import dialog_ok, menu_action, on_next_modal, screen_pixels
from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QCursor
from PySide6.QtTest import QTest
from PySide6.QtWidgets import QComboBox, QSpinBox

from asapcore import LinePair

pytestmark = pytest.mark.gui


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]


def _new_session_through_the_dialog(qtbot, win, photos):
    def fill(dlg):
        dlg.reference.edit.setText(photos[0])
        dlg.moving.edit.setText(photos[1])
        dialog_ok(dlg)

    state = on_next_modal(fill)
    menu_action(win, "File", "New Session").trigger()
    qtbot.waitUntil(lambda: state["seen"] is not None and win.model.ready, timeout=SLOW_MS)
    if state["error"]:
        raise state["error"]


def test_the_line_kind_does_not_carry_into_the_next_session(qtbot, window, photos, settings):
    _new_session_through_the_dialog(qtbot, window, photos)
    combo = window.findChild(QComboBox, "new_kind_combo")
    combo.setCurrentIndex(combo.findText("vertical"))
    assert window.options.new_kind == "vertical"
    _new_session_through_the_dialog(qtbot, window, photos)
    assert combo.currentText() == "flexible" and window.options.new_kind == "flexible"
    combo.setCurrentIndex(combo.findText("vertical"))
    window.close()
    from app.qt.main_window import MainWindow

    again = MainWindow(settings=settings)
    qtbot.addWidget(again)
    try:
        assert again.findChild(QComboBox, "new_kind_combo").currentText() == "flexible"
    finally:
        again.shutdown()


@pytest.fixture
def aligned(qtbot, window, photos):
    return open_focused_session(qtbot, window, *photos, line_pairs=_pairs())


def _hover(view):
    vp = view.viewport()
    centre = QPoint(vp.width() // 2, vp.height() // 2)
    QCursor.setPos(vp.mapToGlobal(centre))
    mouse(view, "move", None, Qt.MouseButton.NoButton, at=QPointF(centre))  # a hover


def test_zoom_keys_act_on_the_view_under_the_cursor(qtbot, aligned):
    win = aligned
    win.reference_view.setFocus()
    _hover(win.moving_view)
    z_ref, z_mov = win.reference_view.zoom(), win.moving_view.zoom()
    QTest.keyClick(win, Qt.Key.Key_Plus, Qt.KeyboardModifier.ControlModifier)
    assert win.moving_view.zoom() > z_mov * 1.1
    assert win.reference_view.zoom() == pytest.approx(z_ref)


def test_space_drag_in_the_other_view_pans_it_instead_of_drawing(qtbot, aligned):
    win = aligned
    win.reference_view.setFocus()
    view = win.moving_view
    _hover(view)
    assert view.hasFocus()  # the photo under the cursor takes the keys
    view.zoom_by(2.0, QPointF(view.viewport().width() / 2, view.viewport().height() / 2))
    c0 = view.centre_scene()
    QTest.keyPress(view, Qt.Key.Key_Space)
    drag(view, line((200, 200), (260, 230)))
    QTest.keyRelease(view, Qt.Key.Key_Space)
    assert len(win.model.session.line_pairs) == 3
    assert view.centre_scene() != c0


def test_the_loupe_sits_beside_the_dragged_endpoint_and_shows_for_nudges(qtbot, aligned):
    win = aligned
    view = win.reference_view
    end = (440.0, 60.0)
    drag(view, line(end, (430.0, 90.0), steps=4), release=False)
    assert view.loupe.isVisible()
    at = to_viewport(view, (430.0, 90.0))
    geo = view.loupe.geometry()
    assert not geo.contains(at.toPoint())  # never over the point itself
    gap = max(geo.left() - at.x(), at.x() - geo.right(), geo.top() - at.y(), at.y() - geo.bottom())
    assert 0 < gap <= view.loupe.GAP + 2  # beside it, not in a far corner
    mouse(view, "release", (430.0, 90.0))
    assert not view.loupe.isVisible()
    # an arrow-key nudge of the selected endpoint shows the loupe too
    view.setFocus()
    QTest.keyClick(view, Qt.Key.Key_Right)
    assert view.loupe.isVisible()
    qtbot.waitUntil(lambda: not view.loupe.isVisible(), timeout=SLOW_MS)


def test_checker_size_is_set_in_the_toolbar(qtbot, aligned):
    win = aligned
    spin = win.findChild(QSpinBox, "checker_spin")
    view = win.reference_view

    def coarse_checkers():
        win.findChild(QComboBox, "mode_combo").setCurrentText("checker")  # a new mode: repaints
        spin.setValue(100)

    repainted(qtbot, view, coarse_checkers)
    coarse = screen_pixels(view.viewport())
    repainted(qtbot, view, lambda: spin.setValue(12))
    fine = screen_pixels(view.viewport())
    assert win.options.checker_px == 12 and win.reference_view.checker_side() == 12
    assert np.mean(np.any(coarse != fine, axis=2)) > 0.02  # the photos agree: only square borders differ


def test_the_first_window_gives_both_photos_the_same_width(qtbot, aligned):
    ref, mov = (w.width() for w in (aligned.reference_view, aligned.moving_view))
    assert abs(ref - mov) <= 0.15 * max(ref, mov)


def test_top_level_help_lists_gui(capsys):
    from asapcore import cli

    assert cli.main(["--help"], io.StringIO(), io.StringIO()) == 0
    assert "gui" in capsys.readouterr().out.split("positional arguments")[1]


def test_normalised_difference_and_edge_modes_are_offered_and_drawn(qtbot, aligned):
    win = aligned
    combo = win.findChild(QComboBox, "mode_combo")
    vp = win.reference_view.viewport()
    shots = {}
    for mode in ("blend", "normalised", "edges"):
        assert combo.findText(mode) >= 0, f"no {mode} mode in the Compare box"
        def show(m=mode):
            if combo.currentIndex() == combo.findText(m):  # already chosen: no change to repaint for
                vp.update()
            combo.setCurrentIndex(combo.findText(m))

        repainted(qtbot, win.reference_view, show)
        shots[mode] = screen_pixels(vp).astype(int)
    # the pair is aligned: the normalised difference is dark over the photo, the blend is not
    photo = win.reference_view.mapFromScene(win.reference_view.photo_rect()).boundingRect()
    inner = (slice(photo.top() + 10, photo.bottom() - 10), slice(photo.left() + 10, photo.right() - 10))
    assert shots["normalised"][inner].mean() < 0.5 * shots["blend"][inner].mean()
    edges = shots["edges"][inner]
    assert np.all(edges == 255, axis=-1).sum() > 200  # edges of both photos coincide: white
