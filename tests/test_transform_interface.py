"""One transform interface: the registry's transforms, the grid Warp and the perspective tool's
upright homography all implement it, and the render reaches the grid only through it."""
import numpy as np

from asapcore import Grid, LinePair, Warp, methods
from asapcore.methods import transform as method_transforms
from asapcore.perspective.upright import HomographyTransform as Upright
from asapcore.perspective.upright import upright_homography
from asapcore.rendering.render import render, sample_map
from asapcore.transforms import transform as shared

TILT = np.array([[1.0, 0.08, 5.0], [-0.05, 0.95, 3.0], [2e-4, 1e-4, 1.0]])


def _tilted(width=160, height=120, cells=16) -> Warp:
    grid = Grid.for_image(width, height, cells=cells)
    v = grid.vertices @ TILT[:, :2].T + TILT[:, 2]
    return Warp.from_vertices(grid, v[:, :2] / v[:, 2:3])


def test_one_homography_class_and_one_interface():
    assert method_transforms.HomographyTransform is shared.HomographyTransform
    assert method_transforms.Transform is shared.Transform
    assert issubclass(Upright, shared.HomographyTransform)
    lines = [LinePair(((40, 20), (48, 110)), None, "vertical", id=1),
             LinePair(((120, 20), (112, 110)), None, "vertical", id=2)]
    up = upright_homography(lines, 160, 120)
    p = np.array([[10.0, 20.0], [150.0, 100.0]])
    # the shared class maps with the matrix it was given: compared with the matrix by hand
    q = np.c_[p, np.ones(2)] @ up.matrix.T
    np.testing.assert_allclose(up(p), q[:, :2] / q[:, 2:], atol=1e-9)
    np.testing.assert_allclose(up.inverse(up(p)), p, atol=1e-6)
    assert set(up.residuals) == {1, 2} and dict(up.conflicts) == {}
    h = methods.solve("homography", (160, 120), [
        LinePair(((10, 10), (150, 12)), ((12, 14), (148, 9)), id=1),
        LinePair(((10, 110), (150, 108)), ((8, 112), (152, 104)), id=2)])
    warp = _tilted()
    for t in (up, h, warp, method_transforms.GridTransform(warp)):
        assert isinstance(t, shared.TransformLike), type(t).__name__


def test_a_warp_implements_the_interface_and_is_its_own_grid():
    warp = _tilted()
    assert warp.grid_warp is warp
    # its per-point sampling map agrees with the render's rasterised grid path where covered
    map_x, map_y, mask = sample_map(warp, (120, 160))
    own = warp.sample_map(0, 120, 160)
    assert own.shape == (120, 160, 2) and own.dtype == np.float32
    assert mask.mean() > 0.5
    np.testing.assert_allclose(own[mask][:, 0], map_x[mask], atol=2e-3)
    np.testing.assert_allclose(own[mask][:, 1], map_y[mask], atol=2e-3)
    assert np.isnan(own[~mask]).all(axis=1).mean() > 0.9  # uncovered: no moving point


class _OnlyTheInterface:
    """A transform that offers its grid through the interface and nothing else of a Warp."""

    def __init__(self, warp):
        self._w = warp
        self.residuals, self.conflicts = {}, {}

    def __call__(self, points):
        return self._w(points)

    def inverse(self, points):
        return self._w.inverse(points)

    def sample_map(self, r0, r1, width, scale=1.0):
        raise AssertionError("the grid fast path was not taken")

    @property
    def grid_warp(self):
        return self._w


def test_render_reaches_the_grid_through_the_interface():
    warp = _tilted()
    rng = np.random.default_rng(3)
    image = rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)
    wrapped = _OnlyTheInterface(warp)
    assert not hasattr(wrapped, "grid") and not hasattr(wrapped, "quads")
    a, ma = render(image, warp, (120, 160))
    b, mb = render(image, wrapped, (120, 160))
    np.testing.assert_array_equal(ma, mb)
    np.testing.assert_array_equal(a, b)
