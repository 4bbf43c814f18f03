"""AAAP-h's inverse finds the preimage of every point the warp reaches, where the displacement
from the homography bends fast: eight lines placed by hand on a real pair (the two pillars of a
gate, then and now), which the best homography misses by up to 29 px.  The fixed-point inverse
alone left 13 % of that warped photo blank (the export and the live overlay had holes there)."""
from __future__ import annotations

import numpy as np

from asapcore import LinePair
from asapcore.methods.mesh_methods import HomographyAAAP

SIZE = (699, 394)
#: (moving segment, reference segment) as placed in the app on gate_now / gate_then
GATE_LINES = [
    (((136.4, 152.1), (132.5, 327.9)), ((171.9, 57.5), (167.9, 355.5))),
    (((179.7, 152.1), (179.7, 327.9)), ((258.4, 58.2), (262.4, 361.3))),
    (((565.2, 171.8), (565.2, 338.4)), ((534.3, 149.0), (530.3, 346.2))),
    (((608.5, 171.8), (608.5, 338.4)), ((590.1, 149.5), (597.2, 346.4))),
    (((149.5, 240.0), (167.9, 240.0)), ((183.1, 210.8), (250.4, 210.8))),
    (((577.0, 254.4), (596.7, 254.4)), ((542.2, 250.2), (583.5, 250.2))),
    (((149.5, 200.7), (167.9, 200.7)), ((197.0, 140.0), (240.1, 139.8))),
    (((578.3, 215.1), (595.4, 215.1)), ((547.4, 201.9), (579.3, 201.9))),
]


def gate_pairs():
    return [LinePair(moving=m, reference=r, id=i, kind="flexible") for i, (m, r) in enumerate(GATE_LINES, 1)]


def test_aaap_h_inverse_round_trips_where_the_deviation_bends_fast():
    t = HomographyAAAP(SIZE, precision=1.0).solve(gate_pairs())
    assert t.info["max_deviation_px"] > 10  # the case: far from the homography
    assert len(t.folded_cells) == 0  # no fold: every reached point has exactly one preimage
    ys, xs = np.mgrid[1.0:SIZE[1] - 1:3.0, 1.0:SIZE[0] - 1:3.0]
    p = np.c_[xs.ravel(), ys.ravel()]
    back = t.inverse(t(p))
    lost = ~np.all(np.isfinite(back), axis=1)
    assert not lost.any(), f"{lost.mean():.1%} of the reached points got no preimage, e.g. {p[lost][:3]}"
    assert np.abs(back - p).max() < 1e-4


def test_aaap_h_inverse_still_says_no_preimage_outside_the_warped_photo():
    t = HomographyAAAP(SIZE, precision=1.0).solve(gate_pairs())
    outside = t(np.array([[-40.0, 200.0], [760.0, 200.0], [350.0, -60.0], [350.0, 460.0]]))
    assert np.isnan(t.inverse(outside)).all()
