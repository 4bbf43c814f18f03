"""The live overlay at a view's display scale (issue 9): frames on device pixels, and an overlay
rendered into a frame that samples the moving photo where the exact warp says.

The truth is independent of the preview's lattice: the exact renderer (every pixel inverts its
cell) at the same scale, and the warp's own closed-form inverse at each pixel centre.  The
moving photo is a picture of its own coordinates (float32, channels x, y), so a rendered pixel
*is* the moving position it sampled (bilinear sampling of a linear function is exact).
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from app.model.overlay_frame import OverlayFrame, photo_in_frame, shifted, view_frame, whole_photo
from app.model.solving import Solver, SolveRequest, load_key
from asapcore import Grid, LinePair, Warp, render
from asapcore.io.session import Method, Session

W, H = 480, 320
#: the preview's sample positions against the exact ones, in screen px (moving-photo px times
#: the zoom: this warp's own scale is within 4% of 1): its lattice of exact positions every 8
#: output px, upsampled bilinearly, is exact for an affine map and off by the warp's bends and
#: cell edges between nodes; measured on this warp (bends of 6 px over ~200 px, cells of 20
#: px) 0.064 screen px at 0.64x, 1x and 2x alike (0.10, 0.064, 0.032 moving px), windowed or
#: not; the exact renderer is within 2e-5 px of the closed form
POSITION_BOUND_SCREEN_PX = 0.1


def _warp() -> Warp:
    """A smooth, clearly non-affine warp of a 24 x 16 grid over a W x H photo."""
    grid = Grid.for_image(W, H, cells=24)
    v = np.asarray(grid.vertices, dtype=float)
    x, y = v[:, 0], v[:, 1]
    bent = np.stack([x + 6 * np.sin(y / 60.0) + 0.03 * x, y + 5 * np.cos(x / 70.0) - 0.02 * y], axis=1)
    return Warp(grid, bent)


def _coordinates() -> np.ndarray:
    """The moving photo as its own coordinates: float32 (H, W, 4) = (x, y, 0, 1)."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    return np.dstack([xx, yy, np.zeros_like(xx), np.ones_like(xx)])


def _inner(positions: np.ndarray, margin: float = 2.0) -> np.ndarray:
    """Pixels sampling at least ``margin`` px inside the photo (away from the coverage's edge)."""
    x, y = positions[..., 0], positions[..., 1]
    return np.isfinite(x) & (x > margin) & (x < W - 1 - margin) & (y > margin) & (y < H - 1 - margin)


def test_a_view_frame_puts_each_overlay_pixel_on_a_device_pixel():
    zoom, offset = 0.64, (13.37, -40.25)  # the photo's corner lands between device pixels
    f = view_frame((W, H), zoom, offset, (250, 150))
    assert f is not None and f.scale == zoom
    # pixel edges x0 + i / scale map to whole device pixels
    for i in (0, 1, f.width):
        u = zoom * (f.x0 + i / f.scale) + offset[0]
        assert u == pytest.approx(round(u), abs=1e-9)
    for j in (0, f.height):
        v = zoom * (f.y0 + j / f.scale) + offset[1]
        assert v == pytest.approx(round(v), abs=1e-9)
    # the visible part only: the viewport cuts the photo on the right and at the top
    assert (zoom * (f.x0 + f.width / f.scale) + offset[0], zoom * f.y0 + offset[1]) == pytest.approx((250, 0))
    assert f.x0 == pytest.approx((math.floor(zoom * -0.5 + offset[0]) - offset[0]) / zoom)
    # nothing of the photo in view: no frame; too many device pixels: the same area, coarser
    assert view_frame((W, H), zoom, (-1000.0, 0.0), (250, 150)) is None
    big = view_frame((W, H), 8.0, (0.0, 0.0), (4000, 2400), pixels=1_000_000)
    assert big is not None and big.width * big.height <= 1_000_000 * 1.01 and big.scale < 8.0
    assert big.rect[2] == pytest.approx(W - 0.5, rel=0.01)  # the photo from device x = 0 to its edge


@pytest.mark.parametrize("zoom", [0.64, 2.0])
def test_an_overlay_at_display_scale_samples_where_the_exact_warp_says(zoom):
    warp = _warp()
    image = _coordinates()
    f = view_frame((W, H), zoom, (-0.37 * zoom * W + 0.29, -0.11 * zoom * H + 0.71), (300, 200))
    assert f is not None and f.x0 > 0 and f.y0 > 0  # a window inside the photo, off the global grid
    out = render(image, shifted(warp, f.shift), f.shape, quality="preview", scale=f.scale)
    rendered, mask = out[0], out[1]
    assert rendered.shape[:2] == (f.height, f.width)
    # truth 1: the warp's closed-form inverse at each pixel centre of the frame
    ii, jj = np.meshgrid(np.arange(f.width), np.arange(f.height))
    centres = np.stack([f.x0 + (ii + 0.5) / f.scale, f.y0 + (jj + 0.5) / f.scale], axis=-1)
    truth = warp.inverse(centres.reshape(-1, 2)).reshape(f.height, f.width, 2)
    inner = _inner(truth) & mask
    assert inner.mean() > 0.8
    miss = np.abs(rendered[..., :2] - truth)[inner].max()
    assert miss * zoom <= POSITION_BOUND_SCREEN_PX, miss
    # truth 2: the exact renderer at that scale over the whole photo, on a frame of its own grid
    k, m = 7, 5  # the frame starting at the exact render's pixel (k, m)
    g = OverlayFrame(-0.5 + k / zoom, -0.5 + m / zoom, 120, 90, zoom)
    exact, exact_mask = render(image, warp, (m + g.height, k + g.width), quality="exact", scale=zoom)
    live, live_mask = render(image, shifted(warp, g.shift), g.shape, quality="preview", scale=zoom)
    ex = exact[m:, k:, :2]
    both = exact_mask[m:, k:] & live_mask & _inner(ex)
    assert both.mean() > 0.8
    assert np.abs(live[..., :2] - ex)[both].max() * zoom <= POSITION_BOUND_SCREEN_PX


def _session(**method) -> Session:
    pairs = (LinePair(moving=((40.0, 60.0), (440.0, 60.0)), reference=((42.0, 58.0), (437.0, 66.0)), id=1),
             LinePair(moving=((60.0, 80.0), (60.0, 300.0)), reference=((63.0, 80.0), (58.0, 296.0)), id=2))
    return Session(reference_path=Path("ref.png"), moving_path=Path("mov.png"), line_pairs=pairs,
                   method=Method(name="aaap", cells=24, **method))


def test_the_solver_renders_into_the_requested_frame_and_redraws_a_new_one_without_solving():
    session, image = _session(), _coordinates()
    solver = Solver()
    f1 = view_frame((W, H), 0.64, (10.2, 7.9), (400, 300))
    f2 = view_frame((W, H), 1.9, (-200.4, -90.6), (400, 300))
    assert f1 is not None and f2 is not None

    def request(rid, frame, settled=False, s=session):
        return SolveRequest(rid, 0, s, (W, H), (W, H), moving_display=image, frame=frame, settled=settled)

    a = solver.run(request(1, f1))
    assert a.frame == f1 and a.overlay.shape[:2] == f1.shape and (solver.solves, solver.renders) == (1, 1)
    b = solver.run(request(2, f2))  # a zoom: the same warp, rendered finer, not solved
    assert b.redrawn and b.warp is a.warp and b.frame == f2 and b.overlay.shape[:2] == f2.shape
    assert (solver.solves, solver.renders) == (1, 2)
    ii, jj = np.meshgrid(np.arange(f2.width), np.arange(f2.height))
    centres = np.stack([f2.x0 + (ii + 0.5) / f2.scale, f2.y0 + (jj + 0.5) / f2.scale], axis=-1)
    truth = b.warp.inverse(centres.reshape(-1, 2)).reshape(f2.height, f2.width, 2)
    inner = _inner(truth) & (b.overlay[..., 3] > 0)
    assert inner.mean() > 0.5
    # a solved warp bends sharply at its lines (kinks between lattice nodes): measured 0.16
    # screen px there; a frame off by one pixel would be off by 1 screen px
    assert np.abs(b.overlay[..., :2] - truth)[inner].max() * f2.scale <= 0.25
    # a release of that state in that frame: answered from it; another state: solved
    c = solver.run(request(3, f2, settled=True))
    assert c.reused and c.overlay is b.overlay and (solver.solves, solver.renders) == (1, 2)
    moved = replace(session, line_pairs=(session.line_pairs[0],))
    d = solver.run(request(4, f2, s=moved))
    assert not d.redrawn and (solver.solves, solver.renders) == (2, 3)
    # the loop before (no display frames): the whole photo within the budget, whatever the frame
    solver.display_frames = False
    e = solver.run(request(5, f1, s=moved))
    assert e.frame == whole_photo((W, H)) and e.overlay.shape[:2] == (H, W) and solver.solves == 3


def test_the_load_check_is_skipped_only_while_what_it_reads_is_unchanged(monkeypatch):
    session = _session()
    grid = Grid.for_image(W, H, cells=24)
    calls = []
    real = Session.check_limits
    monkeypatch.setattr(Session, "check_limits", lambda self, *a, **k: calls.append(1) or real(self, *a, **k))
    solver = Solver()

    def with_pair(s, **changes):
        p = s.line_pairs[0]
        return replace(s, line_pairs=(replace(p, **changes), *s.line_pairs[1:]))

    solver._check_load(session, grid)
    # the reference side moved (a drag in the reference view): nothing the check reads changed
    ref_moved = with_pair(session, reference=((50.0, 50.0), (430.0, 70.0)))
    assert load_key(ref_moved, grid) == load_key(session, grid)
    solver._check_load(ref_moved, grid)
    assert len(calls) == 1
    # the moving side, the pair's sampling, its being enabled, the grid: checked again
    for changed in (with_pair(session, moving=((40.0, 60.0), (300.0, 60.0))),
                    with_pair(session, samples_per_cell=3.0), with_pair(session, enabled=False)):
        assert load_key(changed, grid) != load_key(session, grid)
        n = len(calls)
        solver._check_load(changed, grid)
        solver._check_load(session, grid)
        assert len(calls) == n + 2
    other_grid = Grid.for_image(W, H, cells=30)
    solver._check_load(session, other_grid)
    assert len(calls) == 8
    # a refusal is never remembered: the same too-heavy session is refused on every frame
    heavy = with_pair(session, samples_per_cell=200.0)  # 4,000 samples: over the limit
    for _ in range(2):
        with pytest.raises(Exception, match="samples"):
            solver._check_load(heavy, grid)
    assert len(calls) == 10


def test_the_reference_is_resampled_onto_a_frame():
    ref = (np.arange(H)[:, None] * 1000 + np.arange(W)[None, :]).astype(np.float32)  # value = 1000 y + x
    f = OverlayFrame(37.25, 12.5, 100, 60, 1.5)
    got = photo_in_frame(ref, (W, H), f)
    ii, jj = np.meshgrid(np.arange(f.width), np.arange(f.height))
    want = 1000 * (f.y0 + (jj + 0.5) / f.scale) + (f.x0 + (ii + 0.5) / f.scale)
    assert np.abs(got - want).max() < 0.05
    # a display copy at half size gives the same points (to its own resolution)
    half = (np.arange(H // 2)[:, None] * 2000 + 500 + np.arange(W // 2)[None, :] * 2 + 0.5).astype(np.float32)
    got_half = photo_in_frame(half, (W, H), f)
    assert np.abs(got_half - want).max() < 0.05
