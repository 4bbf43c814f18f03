"""Luminance-normalised difference and edge overlay: readable across a B&W / colour pair."""
import numpy as np

from asapcore.rendering.visual_diff import edge_overlay, luminance_difference


def _scene(shift=0):
    img = np.full((80, 100), 0.3, np.float32)
    img[20:60, 30 + shift:70 + shift] = 0.8
    return img


def test_aligned_photos_of_different_tone_give_a_dark_difference():
    ref = _scene()
    # the "modern" photo: colour, brighter and with less contrast, same geometry
    colour = np.dstack([0.5 + 0.3 * _scene(), 0.4 + 0.2 * _scene(), 0.2 + 0.1 * _scene()])
    mask = np.ones(ref.shape, bool)
    same = luminance_difference(ref, colour, mask)
    assert same.max() <= 2
    moved = luminance_difference(ref, np.dstack([0.5 + 0.3 * _scene(4)] * 3), mask)
    assert moved.max() > 100  # the misaligned strip stands out
    assert (moved > 100).sum() == 2 * 4 * 40  # exactly the two 4 px strips along the sides
    mask[:, :10] = False
    assert luminance_difference(ref, colour, mask)[:, :10].max() == 0


def test_edge_overlay_marks_coinciding_edges_white_and_offsets_in_colour():
    ref = _scene()
    mask = np.ones(ref.shape, bool)
    aligned = edge_overlay(ref, ref * 0.5 + 0.2, mask)
    white = np.all(aligned == 255, axis=2)
    green = np.all(aligned == (60, 230, 90), axis=2)
    assert white.sum() > 100 and green.sum() < 0.1 * white.sum()
    off = edge_overlay(ref, _scene(6), mask)
    assert np.all(off == (60, 230, 90), axis=2).sum() > 40  # the moved sides show in green
