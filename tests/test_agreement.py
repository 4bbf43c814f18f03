"""The image-agreement figure of a pair, on synthetic pairs whose true offset is known."""
import math

import numpy as np
import pytest

from asapcore import LinePair
from asapcore.mesh.grid import Grid
from asapcore.rendering.agreement import edge_offset, pair_agreements, segment_agreement, to_grey
from asapcore.transforms.grid_warp import Warp


def edge_image(x_edge: float, w=240, h=200, dark=0.2, light=0.8, angle_deg=0.0):
    """A blurred straight step edge through (x_edge, h/2), tilted by angle_deg from vertical."""
    y, x = np.mgrid[0:h, 0:w].astype(float)
    a = math.radians(angle_deg)
    d = (x - x_edge) * math.cos(a) - (y - h / 2) * math.sin(a)  # signed distance to the edge
    img = dark + (light - dark) / (1 + np.exp(-d / 0.8))
    return img.astype(np.float32)


def translation(shift, w=240, h=200):
    g = Grid.for_image(w, h, cells=12)
    return Warp.from_vertices(g, g.vertices + np.asarray(shift, dtype=float))


@pytest.mark.parametrize("moving_edge, tx, expected", [
    (100.0, 0.0, 0.0),     # aligned
    (97.0, 0.0, 3.0),      # the warped edge lies 3 px left of the reference edge: +3 along n = (-1, 0)
    (100.0, 2.5, -2.5),    # a translation moves it right: -2.5
    (104.0, -0.7, -3.3),
])
def test_offset_of_a_known_shift(moving_edge, tx, expected):
    ref = edge_image(100.0)
    mov = edge_image(moving_edge)
    seg = ((100.0, 30.0), (100.0, 170.0))  # downwards: normal (-dy, dx)/len = (-1, 0)
    got = segment_agreement(ref, mov, translation((tx, 0.0)), seg)
    assert got.offset == pytest.approx(expected, abs=0.2)
    assert got.confidence > 0.8


def test_a_tilted_edge_and_a_two_dimensional_shift():
    ang = 20.0
    ref = edge_image(120.0, angle_deg=ang)
    mov = edge_image(120.0, angle_deg=ang)
    shift = np.array([2.0, 1.0])
    a = math.radians(ang)
    # the edge's direction and its normal as the segment below defines it
    t = np.array([math.sin(a), math.cos(a)])
    n = np.array([-t[1], t[0]])
    c = np.array([120.0, 100.0])
    seg = (tuple(c - 60 * t), tuple(c + 60 * t))
    got = segment_agreement(ref, mov, translation(shift), seg)
    assert got.offset == pytest.approx(float(shift @ n), abs=0.25)


def test_black_and_white_against_colour_and_flipped_polarity():
    ref = edge_image(100.0, dark=0.1, light=0.9)
    colour = np.dstack([edge_image(96.0, dark=0.5, light=0.6), edge_image(96.0, dark=0.3, light=0.55),
                        edge_image(96.0, dark=0.2, light=0.3)])
    mov = to_grey((colour * 65535).astype(np.uint16))
    seg = ((100.0, 30.0), (100.0, 170.0))
    got = segment_agreement(ref, mov, translation((0, 0)), seg)
    assert got.offset == pytest.approx(4.0, abs=0.25) and got.confidence > 0.7
    flipped = 1.0 - edge_image(96.0)
    got = segment_agreement(ref, flipped, translation((0, 0)), seg)
    assert got.offset == pytest.approx(4.0, abs=0.25)


def test_no_edge_means_no_confidence():
    flat = np.full((200, 240), 0.5, np.float32)
    got = segment_agreement(flat, flat, translation((0, 0)), ((100.0, 30.0), (100.0, 170.0)))
    assert not got.measured and got.confidence == 0.0
    # an edge further away than the search range: the shift is not claimed
    got = segment_agreement(edge_image(100.0), edge_image(80.0), translation((0, 0)), ((100.0, 30.0), (100.0, 170.0)))
    assert got.confidence < 0.2


def test_a_repetitive_pattern_is_less_certain_than_one_edge():
    y, x = np.mgrid[0:200, 0:240].astype(float)
    stripes = (0.5 + 0.4 * np.sin(2 * np.pi * x / 6.0)).astype(np.float32)
    seg = ((100.0, 30.0), (100.0, 170.0))
    striped = segment_agreement(stripes, stripes, translation((0, 0)), seg)
    single = segment_agreement(edge_image(100.0), edge_image(100.0), translation((0, 0)), seg)
    assert striped.confidence < 0.5 < single.confidence


def test_pair_agreements_uses_reference_segments_and_warped_directions():
    ref = edge_image(100.0)
    mov = edge_image(97.0)
    pairs = [
        LinePair(moving=((97.0, 30.0), (97.0, 170.0)), reference=((100.0, 30.0), (100.0, 170.0)), id=1),
        LinePair(moving=((97.0, 30.0), (97.0, 170.0)), reference=None, kind="vertical", id=2),
        LinePair(moving=((97.0, 30.0), (97.0, 170.0)), reference=((100.0, 30.0), (100.0, 170.0)), id=3,
                 enabled=False),
    ]
    got = pair_agreements(ref, mov, translation((0, 0)), pairs)
    assert set(got) == {1, 2}
    assert got[1].offset == pytest.approx(3.0, abs=0.2)
    # the direction line is measured where the warp puts it (x = 97); the offset is still from the
    # vintage edge (x = 100) to the warped modern edge (x = 97) along n = (-1, 0)
    assert got[2].offset == pytest.approx(3.0, abs=0.2)


def test_edge_offset_on_profiles_directly():
    s = np.arange(-13, 13.01, 0.5)
    ref = np.tile(1 / (1 + np.exp(-s / 0.7)), (10, 1))
    mov = np.tile(1 / (1 + np.exp(-(s - 1.5) / 0.7)), (10, 1))
    got = edge_offset(ref, mov)
    assert got.offset == pytest.approx(1.5, abs=0.15)
