"""The public API as the issues and README write it."""
import types
from pathlib import Path

import numpy as np

import asapcore
from asapcore import Grid, LinePair, Warper

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_engine_example_runs_and_meets_its_constraint():
    grid = Grid.for_image(800, 600, cells=60)
    warper = Warper(grid, alpha=1.0, beta=1e-3)
    pair = LinePair(moving=((100, 100), (700, 120)), reference=((90, 110), (690, 100)), kind="flexible", id=7)
    warp = warper.solve([pair])
    np.testing.assert_allclose(warp(np.array(pair.moving)), np.array(pair.reference), atol=1e-5)
    np.testing.assert_allclose(warp.inverse(warp(np.array([[400.0, 300.0]]))), [[400.0, 300.0]], atol=1e-6)
    assert warp.vertices.shape == (grid.n_vertices, 2)


def test_render_is_callable_at_package_level_as_the_issue_writes_it():
    grid = Grid(6, 4, 10.0)
    rng = np.random.default_rng(0)
    image = rng.integers(0, 255, (40, 60, 3), dtype=np.uint8)
    warp = asapcore.Warp.identity(grid)
    out, mask = asapcore.render(image, warp, (40, 60), quality="exact")
    ref, ref_mask = asapcore.rendering.render.render(image, warp, (40, 60), quality="exact")
    assert np.array_equal(out, ref) and np.array_equal(mask, ref_mask)
    assert np.array_equal(out[mask], image[mask])  # the identity warp reproduces the photo
    assert callable(asapcore.rendering.render.sample_map)
    # the function itself, not a module made callable by swapping its class (issue 9)
    assert asapcore.render is asapcore.rendering.render.render
    assert type(asapcore.rendering.render) is types.ModuleType


def test_session_api_on_the_demo():
    s = asapcore.session.load(ROOT / "resources" / "demo" / "demo.rephoto.json")  # as README writes it
    warp = asapcore.solve_session(s)  # as README writes it
    assert warp.max_residual < 1e-5 and len(s.line_pairs) == 24
