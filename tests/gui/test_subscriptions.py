"""Views and panels leave the model's events when the window closes: a callback left behind
would keep a closed view alive and painting on every later edit."""
from __future__ import annotations

import pytest
from conftest import moving_point
from gui_helpers import open_new_session

from app.model.events import Emitter
from asapcore import LinePair

pytestmark = pytest.mark.gui


def _owners(emitters: list[Emitter]) -> set[int]:
    return {id(getattr(cb, "__self__", None)) for e in emitters for cb in e._callbacks}


def test_closing_the_window_disconnects_every_view_and_panel(qtbot, window, photos):
    pairs = [LinePair(moving=(moving_point((40, 60)), moving_point((440, 60))), reference=((40, 60), (440, 60)), id=1)]
    open_new_session(qtbot, window, *photos, line_pairs=pairs)
    model, options = window.model, window.options
    emitters = [getattr(model.events, name) for name in ("session", "selection", "result", "photos", "agreement")]
    emitters.append(options.events.changed)
    widgets = {id(w) for w in (window.reference_view, window.moving_view, window.pair_table, window.method_panel)}
    assert widgets <= _owners(emitters)  # all four listen while the window is open
    window.close()
    assert not widgets & _owners(emitters)
