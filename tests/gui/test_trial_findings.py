"""What a photographer's trial of the app under Xvfb found confusing, through the widgets used."""
from __future__ import annotations

import pytest
from conftest import moving_point
from gui_helpers import open_new_session, wait_for_state

from asapcore import LinePair

pytestmark = pytest.mark.gui


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]


def test_the_chosen_row_shows_only_while_the_method_is_auto(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    panel = window.method_panel
    assert panel.method.currentData() == "auto" and panel.auto_choice.isVisible()
    assert panel.auto_choice.text()  # what auto chose
    panel.method.setCurrentIndex(panel.method.findData("aaap"))  # the person picks AAAP in the list
    wait_for_state(qtbot, window)
    assert window.model.session.method.name == "aaap"
    assert not panel.auto_choice.isVisible()  # no empty "Chosen" row under AAAP
    window.act_undo.trigger()  # back to auto: the row and its choice are back
    wait_for_state(qtbot, window)
    assert panel.method.currentData() == "auto" and panel.auto_choice.isVisible()
    qtbot.waitUntil(lambda: panel.auto_choice.text() not in ("", "choosing\u2026"), timeout=60000)
