"""What the typing pass of issue 9 changed at the edges: the messages of calls the types now refuse.

Each of these calls used to fail with an AttributeError or TypeError on None (or, for
``Session.new``, went through a different path); the types made the case explicit, and these
tests hold the explicit answer.
"""
from __future__ import annotations

import numpy as np
import pytest

from app.model import edits
from asapcore import LinePair
from asapcore.bench.solver import _moved
from asapcore.experiments.robustness import constraint_misses
from asapcore.io.session import Session, SessionError
from asapcore.mesh.grid import Grid
from asapcore.perspective.correct import new_session
from asapcore.solve.solver import Warper


def _session(tmp_path) -> Session:
    line = LinePair(((5.0, 5.0), (30.0, 20.0)), ((6.0, 5.0), (31.0, 21.0)), id=1)
    return Session(tmp_path / "then.png", tmp_path / "now.png", line_pairs=(line,))


def test_moving_a_pair_that_is_not_there_names_its_id(tmp_path):
    s = _session(tmp_path)
    with pytest.raises(KeyError, match="no pair with id 7"):
        edits.move_parts(s, [(7, "moving", 0, (1.0, 1.0))])
    with pytest.raises(KeyError, match="no pair with id 7"):
        edits.translate_pair(s, 7, "moving", (1.0, 1.0))
    # the pair that is there still moves, on the side asked for only
    moved = edits.move_parts(s, [(1, "reference", 1, (40.0, 25.0))])
    assert moved.line_pairs[0].reference == ((6.0, 5.0), (40.0, 25.0))
    assert moved.line_pairs[0].moving == s.line_pairs[0].moving


def test_with_points_refuses_a_side_that_is_neither(tmp_path):
    pair = _session(tmp_path).line_pairs[0]
    with pytest.raises(ValueError, match="side must be one of"):
        edits.with_points(pair, "left", [(0.0, 0.0), (1.0, 1.0)])
    angle = LinePair(pair.moving, pair.reference, kind="angle", angle=0.0, id=2)
    turned = edits.with_points(angle, "reference", [(0.0, 10.0), (10.0, 0.0)])
    assert turned.angle == pytest.approx(45.0)  # the reference segment sets an angle line's angle


def _name(folder, text: str) -> str:
    """``text`` in ``folder``, except the names that are bad on their own (empty, with a NUL)."""
    return text if text == "" or "\x00" in text else str(folder / text)


@pytest.mark.parametrize("reference, moving", [("", "now.png"), ("then.png", ""), ("", ""), ("a\x00b", "now.png")])
def test_session_new_refuses_bad_names_as_the_session_itself_does(tmp_path, reference, moving):
    ref, mov = _name(tmp_path, reference), _name(tmp_path, moving)
    with pytest.raises(SessionError) as direct:
        Session(ref, mov)  # raw text on purpose: __post_init__ checks it
    with pytest.raises(SessionError) as made:
        Session.new(ref, mov)
    assert str(made.value) == str(direct.value)
    assert made.value.json_path == direct.value.json_path


def test_session_new_makes_both_modes_with_absolute_paths(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    s = Session.new("then.png", "now.png")
    assert (s.mode, s.reference_path, s.moving_path) == ("rephoto", tmp_path / "then.png", tmp_path / "now.png")
    p = new_session("now.png")
    assert (p.mode, p.reference_path, p.moving_path) == ("perspective", tmp_path / "now.png", tmp_path / "now.png")
    assert p.method.name == "aaap"


def test_reference_side_of_a_pair_without_one_is_refused_by_name():
    vertical = LinePair(((10.0, 10.0), (12.0, 80.0)), kind="vertical", id="v")
    with pytest.raises(ValueError, match="reference segment"):
        _moved(vertical, "reference", np.array([1.0, 1.0]))
    moved = _moved(vertical, "moving", np.array([1.0, 1.0]))
    assert moved.moving == ((10.0, 10.0), (13.0, 81.0))
    warp = Warper(Grid.for_image(100, 100, cells=10)).solve([vertical])
    with pytest.raises(ValueError, match="constraint 'v' \\(vertical\\) has no reference segment"):
        constraint_misses(warp, [vertical], cell_size=10.0)
