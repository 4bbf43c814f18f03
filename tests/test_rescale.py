"""Pairs carried to the same picture at another size: the photo's corners map onto the new corners,
the other side of every pair is left alone, and only same-shape sizes count as the same picture."""
from __future__ import annotations

from dataclasses import replace

import pytest

from app.model import core
from app.model.rescale import rescaled, same_picture_resized
from asapcore import LinePair, PointPair


def test_same_picture_resized_by_aspect_ratio():
    assert same_picture_resized((1812, 1051), (906, 526))  # halved, rounded
    assert same_picture_resized((500, 370), (4000, 2960))
    assert not same_picture_resized((500, 370), (500, 370))  # not resized
    assert not same_picture_resized((500, 370), (250, 370))  # a crop
    assert not same_picture_resized((500, 370), (0, 0))


def test_rescaled_maps_the_photo_edges_onto_the_new_edges():
    old, new = (400, 300), (1000, 750)
    corner_a, corner_b = (-0.5, -0.5), (old[0] - 0.5, old[1] - 0.5)  # the photo's outer edges
    s = replace(core.Session.new("/r.png", "/m.png"),
                line_pairs=(LinePair(moving=(corner_a, corner_b), reference=((10.0, 20.0), (30.0, 40.0)), id=1),),
                point_pairs=(PointPair(moving=(199.5, 149.5), reference=(5.0, 6.0), id=2),))
    out = rescaled(s, "moving", old, new)
    (a, b), = [p.moving for p in out.line_pairs]
    assert a == pytest.approx((-0.5, -0.5)) and b == pytest.approx((new[0] - 0.5, new[1] - 0.5))
    assert out.point_pairs[0].moving == pytest.approx((499.5, 374.5))  # the centre stays the centre
    assert out.line_pairs[0].reference == s.line_pairs[0].reference  # the other photo is not touched
    assert out.point_pairs[0].reference == s.point_pairs[0].reference
    assert out.line_pairs[0].id == 1 and out.point_pairs[0].id == 2
    back = rescaled(out, "moving", new, old)
    assert back.line_pairs[0].moving[1] == pytest.approx(corner_b)
    ref = rescaled(s, "reference", (100, 100), (200, 200))
    assert ref.line_pairs[0].reference[0] == pytest.approx((20.5, 40.5)) and ref.line_pairs[0].moving == s.line_pairs[0].moving
