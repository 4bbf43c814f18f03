"""The renderer against independent truths: homographies, Warp.inverse, identities, invariants."""
import cv2
import numpy as np
import pytest

from asapcore import Grid, RephotoError, Warp
from asapcore.bench.render import realistic_warp, textured_image
from asapcore.rendering.render import RenderCancelled, render, render_with_info, sample_map


def pixel_centres(height, width, scale=1.0):
    """Reference-frame points (h, w, 2) shown by the output pixels."""
    yy, xx = np.mgrid[0:height, 0:width].astype(float)
    return np.stack([(xx + 0.5) / scale - 0.5, (yy + 0.5) / scale - 0.5], axis=-1)


def apply_h(H, pts):
    p = np.c_[pts, np.ones(len(pts))] @ H.T
    return p[:, :2] / p[:, 2:3]


# a tilt of about the strength of HPatches v_dogman's (maps the moving photo into the reference)
TILT = np.array([[0.9, -0.05, 20.0], [0.08, 0.85, 15.0], [2e-4, -1e-4, 1.0]])


def homography_warp(width, height, cell_size, H=TILT):
    grid = Grid.for_image(width, height, cell_size=cell_size)
    return Warp.from_vertices(grid, apply_h(H, grid.vertices))


def bilinear_bound(warp, H):
    """Upper bound (moving-photo px) on |bilinear cells^-1 - H^-1| for a homography warp.

    Bilinear interpolation of a map f over a c x c cell errs by at most
    c^2 / 8 (max |f_xx| + max |f_yy|) (it reproduces 1, x, y and xy).  Second differences of H
    over the grid give c^2 f_xx; the error moves back to the source through (DH)^-1, whose norm
    is at most 1 / sigma_min(DH).  The factor 1.5 covers the variation of the derivatives
    within a cell.
    """
    g = warp.grid
    v = warp.vertices.reshape(g.ny + 1, g.nx + 1, 2)
    dxx = np.linalg.norm(v[:, 2:] - 2 * v[:, 1:-1] + v[:, :-2], axis=-1).max()
    dyy = np.linalg.norm(v[2:] - 2 * v[1:-1] + v[:-2], axis=-1).max()
    forward = (dxx + dyy) / 8
    pts = g.vertices
    eps = 1e-3
    jac = np.stack([(apply_h(H, pts + [eps, 0]) - apply_h(H, pts - [eps, 0])) / (2 * eps),
                    (apply_h(H, pts + [0, eps]) - apply_h(H, pts - [0, eps])) / (2 * eps)], axis=-1)
    sigma_min = np.linalg.svd(jac, compute_uv=False)[:, -1].min()
    return 1.5 * forward / sigma_min


# --- geometry against independent truth -----------------------------------------------------
@pytest.mark.parametrize("cell_size", [4.0, 16.0])
def test_homography_sample_map_matches_inverse_homography(cell_size):
    w, h = 320, 240
    warp = homography_warp(w, h, cell_size)
    map_x, map_y, mask = sample_map(warp, (h, w), image_shape=(h, w))
    truth = apply_h(np.linalg.inv(TILT), pixel_centres(h, w).reshape(-1, 2)).reshape(h, w, 2)
    inside = (truth[..., 0] >= -0.5) & (truth[..., 0] <= w - 0.5) & (truth[..., 1] >= -0.5) & (truth[..., 1] <= h - 0.5)
    tol = bilinear_bound(warp, TILT) + 1e-3
    err = np.hypot(map_x - truth[..., 0], map_y - truth[..., 1])
    assert err[mask].max() <= tol
    # the mask is the photo's image under H, up to the pixels within tol of its border
    near_edge = ((np.abs(truth[..., 0] + 0.5) < 2 * tol + 1e-3) | (np.abs(truth[..., 0] - (w - 0.5)) < 2 * tol + 1e-3)
                 | (np.abs(truth[..., 1] + 0.5) < 2 * tol + 1e-3) | (np.abs(truth[..., 1] - (h - 0.5)) < 2 * tol + 1e-3))
    assert np.array_equal(mask[~near_edge], inside[~near_edge])
    if cell_size == 4.0:
        assert tol < 0.01  # the bound is tight enough to mean something


def test_homography_render_matches_warp_perspective():
    w, h = 320, 240
    img = textured_image(h, w, 3, np.uint8)
    warp = homography_warp(w, h, 4.0)
    out, mask = render(img, warp, (h, w))
    ref = cv2.warpPerspective(img, TILT, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    # warpPerspective rounds positions to 1/32 px as remap does; the sample positions differ by
    # less than bilinear_bound (< 0.01 px), so values differ by a grey level or two at most
    inner = cv2.erode(mask.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    diff = np.abs(out.astype(int) - ref.astype(int))[inner]
    assert diff.max() <= 3
    assert diff.mean() < 0.2
    assert not out[~mask].any()


@pytest.mark.parametrize("seed", [0, 3])
def test_exact_map_equals_warp_inverse_on_a_realistic_warp(seed):
    w, h = 400, 300
    warp = realistic_warp(w, h, seed=seed)
    map_x, map_y, mask = sample_map(warp, (h, w))
    truth = warp.inverse(pixel_centres(h, w).reshape(-1, 2)).reshape(h, w, 2)
    covered = np.isfinite(truth[..., 0])
    assert np.array_equal(mask, covered)
    err = np.hypot(map_x - truth[..., 0], map_y - truth[..., 1])[covered]
    assert err.max() < 2e-3


def test_far_from_origin_keeps_float32_accuracy():
    # a large, strongly sheared frame: the float32 fast path must stay well below 1/32 px
    w, h = 6000, 4000
    grid = Grid.for_image(w, h, cells=60)
    v = grid.vertices
    moved = v @ np.array([[0.8, 0.25], [-0.3, 0.9]]).T + [900.0, 300.0] + 30 * np.sin(v[:, ::-1] / 700)
    warp = Warp.from_vertices(grid, moved)
    assert len(warp.folded_cells) == 0
    map_x, map_y, mask = sample_map(warp, (h, w), scale=0.25)
    rng = np.random.default_rng(0)
    rows, cols = rng.integers(0, h // 4, 5000), rng.integers(0, w // 4, 5000)
    pts = pixel_centres(h // 4, w // 4, 0.25)[rows, cols]
    truth = warp.inverse(pts)
    ok = np.isfinite(truth[:, 0])
    assert ok.sum() > 1000
    err = np.hypot(map_x[rows, cols] - truth[:, 0], map_y[rows, cols] - truth[:, 1])[ok]
    assert err.max() < 5e-3


def test_scale_shows_the_documented_points():
    grid = Grid(8, 6, 25.0)
    warp = Warp.identity(grid)
    map_x, map_y, mask = sample_map(warp, (40, 60), scale=0.35)
    truth = pixel_centres(40, 60, 0.35)
    inside = (truth[..., 0] <= 199.5) & (truth[..., 1] <= 149.5)
    assert np.array_equal(mask, inside)
    assert np.abs(map_x - truth[..., 0])[mask].max() < 1e-3
    assert np.abs(map_y - truth[..., 1])[mask].max() < 1e-3


# --- images ---------------------------------------------------------------------------------
@pytest.mark.parametrize("interpolation", ["bilinear", "bicubic"])
def test_identity_reproduces_the_image(interpolation):
    img = textured_image(131, 197, 3, np.uint8)
    warp = Warp.identity(Grid.for_image(197, 131, cells=20))  # overhangs the photo at the bottom
    for quality in ("exact", "preview"):
        out, mask = render(img, warp, img.shape[:2], quality=quality, interpolation=interpolation)
        assert mask.all()
        assert np.array_equal(out, img), quality


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [0, 1, 3, 4])
def test_dtype_and_channels_are_preserved(dtype, channels):
    h, w = 60, 80
    img = textured_image(h, w, max(channels, 1), dtype)
    if channels == 1:
        img = img[..., None]
    warp = realistic_warp(w, h, cells=10, amount=4.0)
    out, mask = render(img, warp, (50, 90))
    assert out.dtype == dtype
    assert out.shape == (50, 90) + img.shape[2:]
    assert mask.dtype == bool and mask.shape == (50, 90)
    if dtype == np.uint16:
        assert out.max() > 255  # the 16-bit values survive
    # each channel is rendered as if it were alone
    planes = img.reshape(h, w, -1)
    for c in range(planes.shape[2]):
        alone, _ = render(np.ascontiguousarray(planes[..., c]), warp, (50, 90))
        assert np.array_equal(out.reshape(50, 90, -1)[..., c], alone)


@pytest.mark.parametrize("quality", ["exact", "preview"])
@pytest.mark.parametrize("interpolation", ["bilinear", "bicubic"])
def test_nothing_outside_the_photo_bleeds_in(interpolation, quality):
    h, w = 50, 70
    img = np.full((h, w, 3), 200, np.uint8)
    grid = Grid(10, 10, 8.0, origin=(-5.5, -5.5))  # larger than the photo on every side
    v = grid.vertices
    warp = Warp.from_vertices(grid, v + 0.3 * np.sin(v / 9.0) + [3.3, 2.7])
    out, mask = render(img, warp, (70, 90), quality=quality, interpolation=interpolation)
    assert mask.any() and not mask.all()
    assert np.all(out[mask] == 200)  # a black border would darken the edge pixels
    assert np.all(out[~mask] == 0)
    map_x, map_y, _ = sample_map(warp, (70, 90), quality=quality)
    inside = (map_x >= -0.5) & (map_x <= w - 0.5) & (map_y >= -0.5) & (map_y <= h - 0.5)
    assert np.array_equal(mask, inside)


@pytest.mark.parametrize("quality", ["exact", "preview"])
def test_mask_is_false_outside_the_deformed_grid(quality):
    grid = Grid(10, 8, 10.0)  # covers [-0.5, 99.5] x [-0.5, 79.5]
    centre = np.array([49.5, 39.5])
    warp = Warp.from_vertices(grid, centre + 0.5 * (grid.vertices - centre))  # half size, centred
    img = textured_image(80, 100, 1, np.uint8) | 1  # never 0
    out, mask = render(img, warp, (80, 100), quality=quality)
    pts = pixel_centres(80, 100)
    lo, hi = centre + 0.5 * (np.array([-0.5, -0.5]) - centre), centre + 0.5 * (np.array([99.5, 79.5]) - centre)
    strictly_in = np.all((pts > lo + 1e-6) & (pts < hi - 1e-6), axis=-1)
    strictly_out = np.any((pts < lo - 1e-6) | (pts > hi + 1e-6), axis=-1)
    assert mask[strictly_in].all()
    assert not mask[strictly_out].any()
    assert np.all(out[strictly_in] > 0) and not out[strictly_out].any()


# --- preview --------------------------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_preview_agrees_with_exact(seed):
    w, h = 900, 640
    warp = realistic_warp(w, h, cells=60, seed=seed)
    assert len(warp.folded_cells) == 0
    assert np.abs(warp.vertices - warp.grid.vertices).max() > 15  # moves things by tens of px
    ex, ey, em = sample_map(warp, (h, w))
    px, py, pm = sample_map(warp, (h, w), quality="preview")
    both = em & pm
    err = np.hypot(ex - px, ey - py)[both]
    assert np.percentile(err, 99.9) <= 0.25
    assert err.max() < 1.0
    assert np.mean(em != pm) < 1e-3  # masks differ only along the border


def test_preview_at_screen_scale():
    w, h = 1200, 900
    warp = realistic_warp(w, h, seed=4)
    s = 0.4
    ex, ey, em = sample_map(warp, (360, 480), scale=s)
    px, py, pm = sample_map(warp, (360, 480), quality="preview", scale=s)
    err = np.hypot(ex - px, ey - py)[em & pm] * s  # in output pixels
    assert np.percentile(err, 99.9) <= 0.25


# --- bands, folds, progress -----------------------------------------------------------------
def folded_warp():
    """A 6 x 4 grid whose vertex column 3 is pushed past column 4: the 4 cells between them
    turn inside out and lie over their neighbours.  No pixel centre lies on a cell edge, where
    the cell drawn may legitimately be either neighbour."""
    grid = Grid(6, 4, 10.0, origin=(0.3, 0.2))
    v = grid.vertices.copy()
    col = np.arange(len(v)) % 7
    v[col == 3, 0] = 46.3
    return Warp.from_vertices(grid, v)


def test_folded_cells_are_counted_and_the_lowest_index_wins():
    warp = folded_warp()
    assert len(warp.folded_cells) == 4
    img = textured_image(40, 60, 3, np.uint8)
    result = render_with_info(img, warp, (40, 60))
    assert result.info.folded_cells == 4
    # the flipped cells (x in [40.3, 46.3]) lie over column 2 (now [20.3, 46.3]) and column 4
    assert result.info.overlap_pixels > 0
    map_x, map_y, mask = sample_map(warp, (40, 60))
    truth = warp.inverse(pixel_centres(40, 60).reshape(-1, 2)).reshape(40, 60, 2)  # lowest index wins
    covered = np.isfinite(truth[..., 0])
    assert np.array_equal(mask, covered)
    assert np.abs(map_x - truth[..., 0])[covered].max() < 1e-3
    assert np.abs(map_y - truth[..., 1])[covered].max() < 1e-3


@pytest.mark.parametrize("make_warp", [lambda: realistic_warp(300, 200, cells=30, seed=1), folded_warp])
def test_tiled_equals_untiled_bit_for_bit(make_warp):
    warp = make_warp()
    img = textured_image(200, 300, 3, np.uint8)
    whole = render(img, warp, (190, 310), tile=10_000)
    for tile in (1, 7, 64, None):
        banded = render(img, warp, (190, 310), tile=tile)
        assert np.array_equal(banded[0], whole[0]), tile
        assert np.array_equal(banded[1], whole[1]), tile
    bicubic = [render(img, warp, (190, 310), interpolation="bicubic", tile=t)[0] for t in (5, 10_000)]
    assert np.array_equal(bicubic[0], bicubic[1])
    # the sample positions themselves, not only the pixels remap rounds them to
    maps = [sample_map(warp, (190, 310), tile=t) for t in (3, 10_000)]
    for a, b in zip(*maps):
        assert np.array_equal(a, b)


def test_progress_is_monotonic_and_ends_at_one():
    warp = realistic_warp(300, 200, cells=30)
    img = textured_image(200, 300, 3, np.uint8)
    calls = []
    render(img, warp, (200, 300), tile=16, progress=calls.append)
    assert len(calls) == 13
    assert all(0 < a < b for a, b in zip(calls, calls[1:]))
    assert calls[-1] == 1.0
    calls.clear()
    render(img, warp, (200, 300), quality="preview", progress=calls.append)
    assert calls and calls[-1] == 1.0


def test_cancel_stops_the_render():
    warp = realistic_warp(300, 200, cells=30)
    img = textured_image(200, 300, 3, np.uint8)
    calls = []
    with pytest.raises(RenderCancelled) as info:
        render(img, warp, (200, 300), tile=4, progress=calls.append, cancel=lambda: len(calls) >= 3)
    assert isinstance(info.value, RephotoError)
    assert 3 <= len(calls) < 10  # stopped within a few bands of the request
    with pytest.raises(RenderCancelled):
        render(img, warp, (200, 300), quality="preview", cancel=lambda: True)


# --- arguments ------------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [
    {"out_shape": (0, 10)}, {"out_shape": (10,)}, {"quality": "best"}, {"interpolation": "lanczos"},
    {"scale": 0.0}, {"scale": float("nan")}, {"tile": 0},
])
def test_bad_arguments_are_rejected(kwargs):
    warp = Warp.identity(Grid(4, 4, 10.0))
    args = {"out_shape": (20, 20)} | kwargs
    with pytest.raises(ValueError):
        render(np.zeros((40, 40), np.uint8), warp, **args)


@pytest.mark.parametrize("image", [np.zeros((10, 10, 5), np.uint8), np.zeros((10, 10), np.int64), np.zeros(10, np.uint8)])
def test_bad_images_are_rejected(image):
    with pytest.raises(ValueError):
        render(image, Warp.identity(Grid(2, 2, 5.0)), (10, 10))
