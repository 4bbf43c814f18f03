"""The live overlay at the reference view's own pixels (issue 9), through real events: rendered
at the display scale and drawn 1:1, rendered finer after a wheel zoom without a second solve,
and after a mouse release the overlay on screen is the released state's, never an older frame."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, assert_shows_released_state, drag_endpoint_to_rest, repainted, wait_for_state, wheel
from journey_helpers import screen_pixels

from app.model import core
from app.model.overlay_frame import shifted
from app.model.solving import scaled_warp
from asapcore import LinePair

pytestmark = pytest.mark.gui


def _session(photos):
    pairs = [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
             for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]
    return replace(core.Session.new(*photos, core.Method.from_preset("aaap")), line_pairs=tuple(pairs))


def _at_view_frame(win) -> bool:
    """The overlay on screen was rendered for the view as it is now, and painted."""
    r, item = win.model.good_result, win.reference_view.overlay_item
    return (r is not None and r.frame is not None and r.frame == item.frame()
            and item.drawn_request_id == r.request_id)


def _render_of(win, warp, frame):
    """The preview of ``warp`` into ``frame``, rendered here (the worker's picture must equal it)."""
    mov = win.model.photos["moving"]
    image, _ = core.render(mov.bgra, shifted(scaled_warp(warp, mov.bgra_factor), frame.shift), frame.shape,
                           quality="preview", scale=frame.scale)
    return image


def test_a_wheel_zoom_renders_the_overlay_finer_without_solving_again(qtbot, window, photos):
    win, view = window, window.reference_view
    item = view.overlay_item
    win.start_session(_session(photos), None)
    wait_for_state(qtbot, win)
    qtbot.waitUntil(lambda: _at_view_frame(win), timeout=SLOW_MS)
    first = win.model.good_result
    # at the display scale, one overlay pixel per screen pixel, drawn as a plain copy
    assert first.frame.scale == pytest.approx(view.zoom()) and first.overlay.shape[:2] == first.frame.shape
    assert item.blitted
    solver = win.worker.solver
    solves0 = solver.solves
    centre = view.centre_scene()
    for _ in range(3):
        wheel(view, (centre.x(), centre.y()), 240)  # real wheel events: 1.43x each
    assert view.zoom() > 2.5 * first.frame.scale
    # only an overlay rendered for the zoomed view satisfies this
    qtbot.waitUntil(lambda: _at_view_frame(win) and win.model.good_result.frame.scale > 2 * first.frame.scale,
                    timeout=SLOW_MS)
    finer = win.model.good_result
    wanted = item.frame()
    assert wanted is not None and finer.frame == wanted
    # the zoomed view shows a part of the photo: rendered at the new zoom (or, when its pixels
    # exceed the window's budget, as fine as the budget allows), drawn 1:1 when at the zoom
    assert finer.frame.width * finer.frame.height <= win.preview_pixels * 1.01
    assert finer.frame.rect[2] < first.frame.rect[2]  # a part of what the fitted view showed
    if finer.frame.scale == pytest.approx(view.zoom()):
        assert item.blitted
    # the same warp, not solved again: only rendered into the new frame, and exactly that render
    assert finer.redrawn and finer.warp is first.warp and solver.solves == solves0
    np.testing.assert_array_equal(finer.overlay, _render_of(win, first.warp, finer.frame))
    # and zooming back out renders the fitted frame again
    view.fit()
    qtbot.waitUntil(lambda: _at_view_frame(win) and win.model.good_result.frame.scale < 1.01 * first.frame.scale,
                    timeout=SLOW_MS)
    back = win.model.good_result.frame
    # (the same zoom; the edges snap to whole device pixels, so a side may differ by one)
    assert back.scale == pytest.approx(first.frame.scale)
    assert all(abs(a - b) <= 1 for a, b in zip(back.shape, first.frame.shape))
    assert solver.solves == solves0


def test_after_a_release_the_overlay_is_the_released_state_and_no_older_frame_follows(qtbot, window, photos):
    win, view = window, window.reference_view
    item = view.overlay_item
    win.start_session(_session(photos), None)
    wait_for_state(qtbot, win)
    qtbot.waitUntil(lambda: _at_view_frame(win), timeout=SLOW_MS)
    shown = []
    win.resultShown.connect(shown.append)
    first_drag, released, final = drag_endpoint_to_rest(qtbot, win, view)  # a burst: most moves superseded
    assert final.session is released and item.drawn_request_id == final.request_id
    ids = [r.request_id for r in shown]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)  # never an older result after a newer one
    assert all(r.session is released for r in shown if r.request_id >= final.request_id)
    assert_shows_released_state(win, first_drag, released, final)


def test_the_overlay_lands_on_the_screen_pixels_it_was_rendered_for(qtbot, window, photos):
    """What the window system holds: each overlay pixel where the frame says (a blit drawn in
    the wrong coordinates landed one toolbar's height too low in the real window)."""
    win, view = window, window.reference_view
    win.start_session(_session(photos), None)
    wait_for_state(qtbot, win)
    win.options.opacity = 1.0  # blend at full opacity: the screen shows the overlay itself
    qtbot.waitUntil(lambda: _at_view_frame(win), timeout=SLOW_MS)
    repainted(qtbot, view, view.viewport().update)
    assert view.overlay_item.blitted
    r, t = win.model.good_result, view.viewportTransform()
    f = r.frame
    u0, v0 = round(t.m11() * f.x0 + t.dx()), round(t.m22() * f.y0 + t.dy())
    shot = screen_pixels(view.viewport()).astype(int)
    assert u0 >= 0 and v0 >= 0 and v0 + f.height <= shot.shape[0] and u0 + f.width <= shot.shape[1]
    on_screen = shot[v0 : v0 + f.height, u0 : u0 + f.width]
    ov = r.overlay
    covered = ov[..., 3] == 255
    assert covered.mean() > 0.5
    diff = np.abs(on_screen - ov[..., 2::-1].astype(int)).max(axis=-1)[covered]
    # the pairs' lines and handles are drawn over it: most pixels (97.7%), not all, are the overlay's
    assert np.median(diff) == 0 and np.mean(diff == 0) > 0.95, (np.median(diff), np.mean(diff == 0))
