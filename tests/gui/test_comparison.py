"""Comparison modes, mesh and residual overlays: what the reference view actually paints."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, open_new_session, wait_for_state
from PySide6.QtCore import QPointF
from PySide6.QtGui import QImage

from app.model.model import COMPARISON_MODES
from asapcore import LinePair

pytestmark = pytest.mark.gui


def _grab(view) -> np.ndarray:
    img = view.viewport().grab().toImage().convertToFormat(QImage.Format.Format_RGB888)
    ptr = img.constBits()
    arr = np.frombuffer(ptr, np.uint8, img.sizeInBytes()).reshape(img.height(), img.bytesPerLine())
    return arr[:, : img.width() * 3].reshape(img.height(), img.width(), 3).astype(int)


@pytest.fixture
def shown(qtbot, window, photos):
    pairs = [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
             for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]
    open_new_session(qtbot, window, *photos, line_pairs=pairs)
    # AAAP, not the default auto: auto's homography aligns this facade so exactly that a blend
    # of the two photos equals either, and the modes could not be told apart
    panel = window.method_panel
    panel.method.setCurrentIndex(panel.method.findData("aaap"))
    wait_for_state(qtbot, window)
    window.model.select(None)
    return window


def test_each_comparison_mode_paints_differently(qtbot, shown):
    win = shown
    view = win.reference_view
    win.options.show_overlay = False
    plain = _grab(view)
    win.options.show_overlay = True
    pictures = {}
    for mode in COMPARISON_MODES:
        win.options.mode = mode
        if mode == "flicker":
            view.overlay_item.flicker_on = True
        pictures[mode] = _grab(view)
    for mode, pic in pictures.items():
        assert np.abs(pic - plain).mean() > 1.0, f"{mode} shows no overlay"
    names = list(pictures)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if {a, b} == {"flicker", "swipe"}:
                continue
            assert np.abs(pictures[a] - pictures[b]).mean() > 0.5, f"{a} and {b} look the same"
    # swipe: left of the divider shows the overlay, right of it the plain reference
    win.options.mode = "swipe"
    win.options.swipe = 0.5
    pic = _grab(view)
    x_div = int(view.viewportTransform().map(QPointF(view.swipe_x(), 0)).x())
    right = slice(x_div + 6, None)
    assert np.abs(pic[:, right] - plain[:, right]).mean() < 0.5
    assert np.abs(pic[:, : x_div - 6] - plain[:, : x_div - 6]).mean() > 1.0
    # difference of two aligned photos is dark where they overlap
    win.options.mode = "difference"
    diff = _grab(view)
    rect = view.viewportTransform().mapRect(view.photo_rect()).toRect()
    inner = diff[rect.top() + 60: rect.bottom() - 60, rect.left() + 60: rect.right() - 60]
    assert inner.mean() < plain[rect.top() + 60: rect.bottom() - 60, rect.left() + 60: rect.right() - 60].mean() / 2


def test_flicker_toggles_at_its_rate(qtbot, shown):
    win = shown
    win.options.flicker_hz = 10.0
    win.options.mode = "flicker"
    item = win.reference_view.overlay_item
    seen = set()
    qtbot.waitUntil(lambda: seen.add(item.flicker_on) or len(seen) == 2, timeout=SLOW_MS)
    win.options.mode = "blend"
    assert not win.reference_view._flicker.isActive() and item.flicker_on


def test_mesh_and_residual_toggles_draw(qtbot, shown):
    win = shown
    view = win.reference_view
    base = _grab(view)
    win.act_mesh.trigger()
    mesh = _grab(view)
    assert np.abs(mesh - base).mean() > 0.5
    win.act_mesh.trigger()
    win.act_residuals.trigger()
    res = _grab(view)
    assert np.abs(res - base).mean() > 0.003  # the warped moving segments, dotted
    assert win.options.show_residuals and not win.options.show_mesh


def test_the_overlay_covers_the_whole_frame_in_every_paint(qtbot, window, photos):
    """With no pairs the overlay is the moving photo unwarped: visibly different across the frame.

    An item cache once left most of the frame without the overlay in real windows and in
    ``--screenshot``; this offscreen grab did not show that bug, so it was checked under Xvfb,
    but it does catch an overlay missing from part of the frame."""
    open_new_session(qtbot, window, *photos, line_pairs=[])
    win = window
    view = win.reference_view
    win.model.select(None)
    win.options.mode = "blend"
    win.options.opacity = 1.0
    qtbot.waitUntil(lambda: win.model.good_result is not None and win.model.good_result.image is not None, timeout=SLOW_MS)
    win.options.show_overlay = False
    plain = _grab(view)
    win.options.show_overlay = True
    shown = _grab(view)
    ref = win.model.photos["reference"]
    T = view.viewportTransform()
    tl, br = T.map(QPointF(0, 0)), T.map(QPointF(ref.width - 1, ref.height - 1))
    x0, y0 = max(0, int(tl.x()) + 2), max(0, int(tl.y()) + 2)
    x1, y1 = min(plain.shape[1], int(br.x()) - 2), min(plain.shape[0], int(br.y()) - 2)
    changed = np.abs(shown[y0:y1, x0:x1] - plain[y0:y1, x0:x1]).sum(axis=2) > 12
    # the photos differ by a perspective change: most of the frame must look different
    # measured: 42 % overall, 29-53 % per quarter (the facade has flat areas a shift leaves alike)
    assert changed.mean() > 0.3, f"only {changed.mean():.0%} of the frame shows the overlay"
    # and each quarter of it does, so no part of the frame is left without the overlay
    h, w = changed.shape
    for part in (changed[: h // 2, : w // 2], changed[: h // 2, w // 2 :], changed[h // 2 :, : w // 2], changed[h // 2 :, w // 2 :]):
        assert part.mean() > 0.15
