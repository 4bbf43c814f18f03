"""MLS and APAP rendered within a stated bound of their own exact maps (issue 10).

The lattice alone misses MLS by up to ~2 px on the demo (a bilinear cell cannot follow the kink
MLS has along each of its segments); an exact render re-solves the pixels of the rough cells
against the method's map.  The truth here is the method's own exact evaluation ``t(p)``: the
render is fed a picture whose pixel values are their own coordinates, so every output pixel
says where the renderer sampled, and ``t`` of that place must be the output pixel itself.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from asapcore import methods
from asapcore.io import session as sessions
from asapcore.io.photos import image_size
from asapcore.methods.lattice import EXPORT_BOUND_NEAR_END_PX, EXPORT_BOUND_PX, NEAR_END_SPACINGS
from asapcore.rendering.render import render

LATTICE_METHODS = ("mls-affine", "mls-rigid", "apap")  # similarity lies between the two MLS kinds


@pytest.fixture(scope="module")
def demo_solved():
    # the path from this file, not `from conftest import DEMO`: which conftest that names depends
    # on what else was collected (tests/gui/conftest.py has no DEMO; a full run errored here)
    demo = Path(__file__).resolve().parents[1] / "resources" / "demo"
    s = sessions.load(demo / "demo.rephoto.json")
    size = image_size(s.moving_path)
    out = image_size(s.reference_path)
    return s, size, out


def coordinate_picture(size):
    w, h = size
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    return np.dstack([xs, ys, np.zeros_like(xs)])  # bilinear sampling of it is exact


def misses(t, size, out, quality):
    """Per output pixel: where the render sampled, and how far t maps it from the pixel."""
    w, h = size
    W, H = out
    img, mask = render(coordinate_picture(size), t, (H, W), quality)
    q = np.stack(np.meshgrid(np.arange(W, dtype=float), np.arange(H, dtype=float)), axis=-1)
    # every pixel of the rows and columns near the segments' ends and crossings would be best; every
    # other row and column keeps the test's evaluations of t (the slow part) to a quarter
    keep = np.zeros_like(mask)
    keep[::2, ::2] = True
    q, src = q[mask & keep], img[mask & keep][:, :2].astype(float)
    # clear of the photo's outer half pixel, where the picture's border is clamped and no longer
    # says where it was sampled
    inside = np.all((src >= 0.5) & (src <= [w - 1.5, h - 1.5]), axis=1)
    src, q = src[inside], q[inside]
    return src, np.linalg.norm(t(src) - q, axis=1)


@pytest.mark.parametrize("name", LATTICE_METHODS)
def test_exact_render_is_within_the_stated_bound_of_the_methods_own_map(demo_solved, name):
    s, size, out = demo_solved
    t = methods.solve(name, size, s.line_pairs, s.point_pairs)
    src, err = misses(t, size, out, "exact")
    assert len(err) > 0.5 * out[0] * out[1] / 4
    ends = np.array([e for p in s.line_pairs for e in p.moving], dtype=float)
    spacing = t.info["lattice_spacing_px"]
    near = np.min(np.linalg.norm(src[:, None] - ends[None], axis=2), axis=1) <= NEAR_END_SPACINGS * spacing
    assert err[~near].max() <= EXPORT_BOUND_PX
    assert err.max() <= EXPORT_BOUND_NEAR_END_PX
    assert np.percentile(err, 99.9) <= 0.2
    if name.startswith("mls"):
        # the lattice alone (what the preview shows) is not within it: the re-solve is what holds it
        _, lattice = misses(t, size, out, "preview")
        assert lattice.max() > 2 * EXPORT_BOUND_PX
        assert t.info["exact_render_cells"] > 0


def test_a_smooth_map_within_tolerance_keeps_the_fast_grid_path(demo_solved):
    s, size, _ = demo_solved
    t = methods.solve("tps", size, s.line_pairs, s.point_pairs)
    assert t.info["within_tolerance"]
    # tps needs no re-solve away from its data: nearly every cell is left to the lattice
    assert t.info["exact_render_cells"] < 0.01 * t.grid_warp.grid.n_cells
