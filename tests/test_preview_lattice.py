"""The preview's vectorised lattice against the exact renderer's scan converter and Warp.inverse."""
import math

import numpy as np
import pytest

from asapcore import Grid, Warp
from asapcore.bench.render import realistic_warp, textured_image
from asapcore.rendering import preview
from asapcore.rendering._raster import SENTINEL, rasterise_band
from asapcore.rendering.render import render, sample_map


def folded_warp():
    """Vertex column 3 of a 6 x 4 grid pushed past column 4: four cells turn inside out."""
    grid = Grid(6, 4, 10.0, origin=(0.3, 0.2))
    v = grid.vertices.copy()
    v[np.arange(len(v)) % 7 == 3, 0] = 46.3
    return Warp.from_vertices(grid, v)


def lattice_cells(warp, height, width, scale):
    k = preview.PREVIEW_STEP
    shift, factor = preview.output_frame(scale, k, (k - 1) / 2 - k)
    cells = preview._extended_cells(warp, preview._preview_rings(warp, scale, k), shift, factor)
    return cells, math.ceil(height / k) + 2, math.ceil(width / k) + 2


@pytest.fixture
def restore_lattice():
    before = preview.lattice()
    yield
    preview.set_lattice(before)


@pytest.mark.parametrize("seed, scale", [(0, 1.0), (1, 1.0), (2, 0.4), (3, 2.5)])
def test_the_lattice_equals_the_scan_converters(seed, scale):
    warp = realistic_warp(900, 640, cells=60, seed=seed)
    cells, ny, nx = lattice_cells(warp, round(640 * scale), round(900 * scale), scale)
    fast = preview.lattice_map(cells, ny, nx)
    scan = rasterise_band(cells, 0, ny, nx)
    held = fast.map_xy[..., 0] != SENTINEL
    assert np.array_equal(held, scan.map_xy[..., 0] != SENTINEL)
    assert held.mean() > 0.5
    # the scan converter's closed form is float32 relative to its runs; this one float64
    assert np.abs(fast.map_xy - scan.map_xy)[held].max() < 2e-3


def test_on_a_fold_the_lowest_cell_wins_as_warp_inverse_says():
    warp = folded_warp()
    cells, ny, nx = lattice_cells(warp, 40, 60, 1.0)
    fast = preview.lattice_map(cells, ny, nx)
    assert fast.overlap_pixels > 0
    # lattice node (c, r) shows output pixel (-4.5 + 8 c, -4.5 + 8 r), the reference point itself
    rr, cc = np.mgrid[0:ny, 0:nx]
    pts = np.stack([-4.5 + 8.0 * cc, -4.5 + 8.0 * rr], axis=-1).reshape(-1, 2)
    truth = warp.inverse(pts).reshape(ny, nx, 2)
    inner = np.isfinite(truth[..., 0])  # nodes on the grid itself (the rings extend it outside)
    assert inner.sum() > 20
    assert np.abs(fast.map_xy[inner] - truth[inner]).max() < 1e-3


def test_too_many_proposals_hand_over_to_the_scan_converter(monkeypatch):
    grid = Grid(2, 2, 50.0)
    cells, ny, nx = lattice_cells(Warp.from_vertices(grid, grid.vertices * 40.0), 400, 400, 1.0)
    fast = preview.lattice_map(cells, ny, nx)
    scan = rasterise_band(cells, 0, ny, nx)
    assert not np.array_equal(fast.map_xy, scan.map_xy)  # float64 here, float32 there
    assert np.abs(fast.map_xy - scan.map_xy).max() < 1e-3
    monkeypatch.setattr(preview, "_CANDIDATES_PER_NODE", 0)
    monkeypatch.setattr(preview, "_CANDIDATES_SLACK", 0)
    assert np.array_equal(preview.lattice_map(cells, ny, nx).map_xy, scan.map_xy)


@pytest.mark.usefixtures("restore_lattice")
@pytest.mark.parametrize("seed", [0, 5])
def test_both_preview_paths_render_the_same_picture(seed):
    w, h = 640, 480
    warp = realistic_warp(w, h, cells=40, seed=seed)
    img = textured_image(h, w, 4, np.uint8)
    out = {}
    for name in preview.LATTICES:
        preview.set_lattice(name)
        out[name] = render(img, warp, (h, w), quality="preview"), sample_map(warp, (h, w), quality="preview")
    (a_img, a_mask), a_map = out["scan"]
    (b_img, b_mask), b_map = out["vectorised"]
    assert np.array_equal(a_mask, b_mask)
    assert np.abs(a_img.astype(int) - b_img.astype(int)).max() <= 2  # sample positions within 2e-3 px
    ex, ey, em = sample_map(warp, (h, w))
    for px, py, pm in (a_map, b_map):
        err = np.hypot(ex - px, ey - py)[em & pm]
        assert np.percentile(err, 99.9) <= 0.1


def test_an_unknown_lattice_is_refused():
    with pytest.raises(ValueError, match="lattice must be one of"):
        preview.set_lattice("gpu")
