"""The live overlay covers all of the warped photo when the method bends far from a homography.

A photographer's eight lines on the two pillars of a gate (a real pair, then and now: the lines'
coordinates are kept here, the photos are generated) make the default method, auto, choose AAAP-h,
whose displacement from the best homography bends by up to 29 px around the pillars.  Its inverse
gave up there and the overlay had blank columns over both pillars, 13 % of the warped photo.
"""
from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import facade
from gui_helpers import wait_for_state
from journey_helpers import menu_action
from scipy.ndimage import binary_erosion
from test_deviation_inverse import SIZE, gate_pairs

from app.model import core

pytestmark = pytest.mark.gui


def test_the_overlay_has_no_holes_over_the_pillars(qtbot, window, tmp_path):
    ref = cv2.resize(facade(), SIZE, interpolation=cv2.INTER_AREA)
    mov = cv2.GaussianBlur(ref, (5, 5), 0)
    rp, mp = tmp_path / "then.png", tmp_path / "now.png"
    cv2.imwrite(str(rp), ref[:, :, ::-1])
    cv2.imwrite(str(mp), mov[:, :, ::-1])
    session = core.Session.new(str(rp), str(mp))
    from dataclasses import replace

    path = tmp_path / "gate.rephoto.json"
    core.save_session(replace(session, line_pairs=tuple(gate_pairs())), path)
    window.ask_path = lambda *a, **k: str(path)
    menu_action(window, "File", "Open Session").trigger()
    wait_for_state(qtbot, window)
    result = window.model.result
    assert result.ok and window.method_panel.auto_choice.text().startswith("aaap-h")
    # where the warped moving photo lands, in overlay pixels (the forward map of a dense lattice)
    ys, xs = np.mgrid[0.0:SIZE[1]:0.5, 0.0:SIZE[0]:0.5]
    q = result.warp(np.c_[xs.ravel(), ys.ravel()]) * result.overlay_scale
    h, w = result.overlay.shape[:2]
    reached = np.zeros((h, w), bool)
    qi = np.round(q - 0.5).astype(int)  # pixel centres at +0.5
    inside = (qi[:, 0] >= 0) & (qi[:, 0] < w) & (qi[:, 1] >= 0) & (qi[:, 1] < h)
    reached[qi[inside, 1], qi[inside, 0]] = True
    # the preview samples the map on a lattice every 8 px: along the photo's own border it may stop
    # one lattice step short (a jagged edge, the preview's limit); the holes were far inside
    interior = binary_erosion(reached, iterations=10)
    drawn = result.overlay[..., 3] > 0
    blank = interior & ~drawn
    assert interior.sum() > 0.5 * h * w
    assert blank.sum() == 0, (
        f"{blank.sum()} of {interior.sum()} overlay pixels inside the warped photo are blank")
