"""The pair list's edge-offset column (issue 7 item 11) through the app, on a pair with a known offset."""
from __future__ import annotations

import re

import cv2
import numpy as np
import pytest
from conftest import facade
from gui_helpers import SLOW_MS, drag, line, open_new_session, wait_for_state

from asapcore import LinePair

pytestmark = pytest.mark.gui

SHIFT = 3.0  # the modern photo is the vintage one moved right by this many px


@pytest.fixture
def shifted(tmp_path):
    ref = facade()
    h, w = ref.shape[:2]
    mov = cv2.warpAffine(ref, np.float32([[1, 0, SHIFT], [0, 1, 0]]), (w, h), flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    rp, mp = tmp_path / "vintage.png", tmp_path / "modern.png"
    cv2.imwrite(str(rp), ref[:, :, ::-1])
    cv2.imwrite(str(mp), mov[:, :, ::-1])
    return str(rp), str(mp)


def _cell(win, pid):
    return win.pair_table.item(win.pair_table.row_of(pid), 2).text()


def test_edge_offset_column_shows_a_known_offset(qtbot, window, shifted):
    # marked at the same coordinates in both photos although the modern edges lie 3 px right:
    # the exact constraints hold (residual 0) and the warp is the identity, so the warped modern
    # wall edge lies 3 px right of the vintage one; the top edge (horizontal) is not affected
    pairs = [LinePair(moving=((40.0, 100.0), (40.0, 300.0)), reference=((40.0, 100.0), (40.0, 300.0)), id=1),
             LinePair(moving=((100.0, 60.0), (400.0, 60.0)), reference=((100.0, 60.0), (400.0, 60.0)), id=2)]
    open_new_session(qtbot, window, *shifted, line_pairs=pairs)
    qtbot.waitUntil(lambda: set(window.model.agreement) == {1, 2}, timeout=SLOW_MS)
    assert window.model.good_result.max_residual < 0.05  # what the old column showed: nothing
    a1, a2 = window.model.agreement[1], window.model.agreement[2]
    # segment 1 runs downwards: its normal (-dy, dx) points left, so "3 px right" is -3
    assert a1.offset == pytest.approx(-SHIFT, abs=0.3) and a1.confidence > 0.5
    assert a2.offset == pytest.approx(0.0, abs=0.3)
    qtbot.waitUntil(lambda: "px" in _cell(window, 1))
    shown = float(re.match(r"([+-]?\d+\.\d) px", _cell(window, 1)).group(1))
    assert shown == pytest.approx(-SHIFT, abs=0.3)
    assert window.pair_table.horizontalHeaderItem(2).text() == "edge offset"


def test_no_measuring_during_a_drag(qtbot, window, shifted):
    pairs = [LinePair(moving=((40.0, 100.0), (40.0, 300.0)), reference=((40.0, 100.0), (40.0, 300.0)), id=1),
             LinePair(moving=((100.0, 60.0), (400.0, 60.0)), reference=((100.0, 60.0), (400.0, 60.0)), id=2)]
    open_new_session(qtbot, window, *shifted, line_pairs=pairs)
    qtbot.waitUntil(lambda: bool(window.model.agreement), timeout=SLOW_MS)
    seen = []
    window.model.events.agreement.connect(lambda values: seen.append(dict(values)))
    view = window.moving_view
    path = line((40.0, 300.0), (43.0, 300.0), steps=6)
    drag(view, path, release=False)
    for _ in range(5):  # the drag is held: solves arrive, measurements do not
        qtbot.wait(120)
    assert window.model.result is not None
    assert seen == []
    from gui_helpers import mouse

    mouse(view, "release", path[-1])
    wait_for_state(qtbot, window)
    qtbot.waitUntil(lambda: len(seen) >= 1, timeout=SLOW_MS)
    # the modern endpoint now sits on the modern edge (x = 43): the warped wall edge meets the
    # vintage one at the lower end, so the offset shrinks
    assert abs(seen[-1][1].offset) < abs(-SHIFT) - 0.5
