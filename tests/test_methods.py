"""The method registry and each method against maps it can represent exactly."""
from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from asapcore import LinePair, PointPair, methods
from asapcore.methods.transform import apply_homography
from asapcore.rendering.render import render

SIZE = (400, 300)
RNG_SEED = 7


def _segments(n=8, seed=RNG_SEED, size=SIZE):
    rng = np.random.default_rng(seed)
    w, h = size
    out = []
    while len(out) < n:
        a = rng.uniform([10, 10], [w - 10, h - 10])
        b = rng.uniform([10, 10], [w - 10, h - 10])
        if np.linalg.norm(b - a) > 60:
            out.append(np.array([a, b]))
    return out


def _pairs_of(fn, segments, kind="flexible"):
    return [LinePair(tuple(map(tuple, s)), tuple(map(tuple, fn(s))), kind=kind, id=k) for k, s in enumerate(segments)]


def similarity(p):
    c, s = 0.97 * np.cos(0.06), 0.97 * np.sin(0.06)
    p = np.asarray(p, dtype=float)
    return np.stack([c * p[:, 0] - s * p[:, 1] + 12.0, s * p[:, 0] + c * p[:, 1] - 7.0], axis=1)


def affine(p):
    p = np.asarray(p, dtype=float)
    return p @ np.array([[1.04, 0.05], [-0.03, 0.95]]).T + [8.0, -4.0]


H_TRUE = np.array([[1.03, 0.04, 9.0], [-0.02, 0.97, 4.0], [1.2e-4, -0.8e-4, 1.0]])


def homography(p):
    return apply_homography(H_TRUE, np.asarray(p, dtype=float))


def _probe(seed=3, n=200, margin=40, size=SIZE):
    rng = np.random.default_rng(seed)
    w, h = size
    return rng.uniform([margin, margin], [w - margin, h - margin], (n, 2))


def test_registry_lists_the_methods_and_their_parameters():
    got = methods.names()
    assert got[:2] == ("aaap", "asap")
    assert "homography" in got
    for name in got:
        s = methods.spec(name)
        assert s.name == name and s.summary
        assert set(s.defaults()) == {p.name for p in s.params}


def test_unknown_method_and_parameter_are_clear_errors():
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        methods.solve("nope", SIZE, [])
    with pytest.raises(ValueError, match="no parameter 'gamma'"):
        methods.solve("aaap", SIZE, [], gamma=1)
    with pytest.raises(ValueError, match="beta"):
        methods.solve("aaap", SIZE, [], beta=-1)


def test_homography_reproduces_a_homography_from_lines():
    pairs = _pairs_of(homography, _segments(6))
    t = methods.solve("homography", SIZE, pairs)
    p = _probe()
    assert np.abs(t(p) - homography(p)).max() < 1e-8
    assert np.abs(t.inverse(t(p)) - p).max() < 1e-8
    assert max(t.residuals.values()) < 1e-8
    assert t.info["model"] == "homography"


def test_homography_from_noisy_lines_is_near_the_truth():
    rng = np.random.default_rng(1)
    segs = _segments(12)
    pairs = [LinePair(tuple(map(tuple, s)), tuple(map(tuple, homography(s) + rng.normal(0, 0.5, (2, 2)))), id=k)
             for k, s in enumerate(segs)]
    t = methods.solve("homography", SIZE, pairs)
    err = np.linalg.norm(t(_probe()) - homography(_probe()), axis=1)
    assert np.sqrt(np.mean(err**2)) < 1.0


def test_homography_renders_as_opencv_warps():
    import cv2

    yy, xx = np.indices((SIZE[1], SIZE[0]))
    img = (((xx // 16) + (yy // 16)) % 2 * 200).astype(np.uint8)
    t = methods.solve("homography", SIZE, _pairs_of(homography, _segments(6)))
    out, mask = render(img, t, (SIZE[1], SIZE[0]))
    truth = cv2.warpPerspective(img, H_TRUE, SIZE, flags=cv2.INTER_LINEAR)
    inner = cv2.erode(mask.astype(np.uint8), np.ones((5, 5))) > 0
    assert inner.mean() > 0.8
    assert np.mean(np.abs(out.astype(int) - truth)[inner]) < 0.5


# --- every method against the maps it can represent exactly ---------------------------------
def rigid(p):
    c, s = np.cos(0.05), np.sin(0.05)
    p = np.asarray(p, dtype=float)
    return np.stack([c * p[:, 0] - s * p[:, 1] + 6.0, s * p[:, 0] + c * p[:, 1] - 9.0], axis=1)


# (method, params, the maps it reproduces); rigid MLS cannot scale, so a rigid motion stands in
# for the similarity there.  AAAP reproduces an affine map only as beta -> 0 (its b-energy
# penalises the anti-conformal part), hence the tiny beta and the linear lines for that case.
EXACT: list[tuple[str, dict[str, float | str], list[Callable[[np.ndarray], np.ndarray]]]] = [
    ("aaap", {}, [similarity]),
    ("aaap", {"beta": 1e-8}, [affine]),
    ("asap", {}, [similarity]),
    ("two-triangle", {}, [similarity]),
    ("bilinear", {}, [similarity]),
    ("mean-value", {}, [similarity]),
    ("tri-asap", {}, [similarity]),
    ("tri-asap", {"mesh": "equilateral"}, [similarity]),
    ("mls-affine", {}, [similarity, affine]),
    ("mls-similarity", {}, [similarity]),
    ("mls-rigid", {}, [rigid]),
    ("homography", {}, [similarity, affine, homography]),
    ("tps", {}, [similarity, affine]),
    ("apap", {}, [similarity, affine, homography]),
    ("aaap-h", {}, [similarity, affine, homography]),
    ("auto", {}, [similarity, affine, homography]),  # exact lines: leave-one-out takes the homography
]


def test_every_registered_method_is_covered_by_an_exactness_case():
    assert {name for name, _, _ in EXACT} == set(methods.names())


@pytest.mark.parametrize("name, params, maps", EXACT, ids=[f"{n}{'-' + '-'.join(map(str, p.values())) if p else ''}" for n, p, _ in EXACT])
def test_method_reproduces_maps_it_can_represent(name, params, maps):
    segs = _segments(8)
    kind = "linear" if params.get("beta", 1) < 1e-6 else "flexible"
    for fn in maps:
        t = methods.solve(name, SIZE, _pairs_of(fn, segs, kind), **params)
        p = _probe()
        tol = 1e-3 if name == "aaap" and fn is affine else 1e-6
        err = np.abs(t(p) - fn(p)).max()
        assert err < tol, f"{name} {fn.__name__}: {err:.3g} px"
        assert np.nanmax(np.abs(t.inverse(t(p)) - p)) < 1e-3
        assert max(t.residuals.values()) < 1e-5
        assert not t.conflicts


@pytest.mark.parametrize("name", ["aaap", "tri-asap", "mls-rigid", "tps", "apap", "aaap-h", "homography"])
def test_methods_that_cannot_represent_a_map_do_miss_it(name):
    """The exactness test can fail: a homography is not a similarity, and only some methods get it."""
    t = methods.solve(name, SIZE, _pairs_of(homography, _segments(8)))
    err = np.abs(t(_probe()) - homography(_probe())).max()
    if name in ("apap", "aaap-h", "homography"):
        assert err < 1e-6
    else:
        assert err > 0.05


# --- MLS with segments: the closed form against quadrature ----------------------------------
def test_mls_segment_moments_match_numerical_integration():
    from scipy.integrate import quad

    from asapcore.methods.mls import segment_moments

    rng = np.random.default_rng(5)
    a = rng.uniform(0, 100, (4, 2))
    b = a + rng.uniform(-60, 60, (4, 2))
    v = np.concatenate([rng.uniform(-50, 150, (6, 2)),
                        [a[0] + 0.3 * (b[0] - a[0]) + [0.0, 0.5]],  # half a px off a segment
                        [a[1] + 1.5 * (b[1] - a[1]) + [1e-3, 0.0]]])  # near its extension
    W = segment_moments(v, a, b)
    for i, vi in enumerate(v):
        for k in range(len(a)):
            def w(t):
                return 1.0 / np.sum((a[k] + t * (b[k] - a[k]) - vi) ** 2)
            ints = [quad(lambda t: w(t) * f(t), 0, 1, epsabs=0, epsrel=1e-12, limit=200)[0]
                    for f in (lambda t: (1 - t) ** 2, lambda t: (1 - t) * t, lambda t: t * t)]
            truth = np.array([[ints[0], ints[1]], [ints[1], ints[2]]])
            assert np.allclose(W[i, k], truth, rtol=1e-7, atol=1e-12), (i, k, W[i, k], truth)


def test_mls_with_segments_matches_mls_with_many_points_on_them():
    """The integral form is the limit of point constraints densely sampled along the segments."""
    from asapcore.methods.mls import mls_map

    segs = _segments(4)
    a = np.array([s[0] for s in segs]); b = np.array([s[1] for s in segs])
    c, d = homography(a), homography(b)
    n = 4000
    t = (np.arange(n) + 0.5) / n
    p = np.concatenate([a[k] + t[:, None] * (b[k] - a[k]) for k in range(4)])
    q = np.concatenate([c[k] + t[:, None] * (d[k] - c[k]) for k in range(4)])
    # each point stands for a piece of length |b - a| / n of its segment
    v = _probe(n=30)
    for kind in ("affine", "similarity", "rigid"):
        seg = mls_map(v, kind, a=a, b=b, c=c, d=d)
        lengths = np.repeat(np.linalg.norm(b - a, axis=1), n)
        # weighting points by length: repeat the point-weight sum with 1/d^2 * length/n via scaling
        from asapcore.methods import mls as mls_module
        pts = _weighted_point_mls(v, kind, p, q, lengths / n, mls_module)
        assert np.abs(seg - pts).max() < 1e-3, kind


def _weighted_point_mls(v, kind, p, q, piece, mls_module):
    """MLS with point weights ``piece / d^2`` (written out here, independent of mls_map's sums)."""
    out = []
    for vi in v:
        w = piece / np.sum((p - vi) ** 2, axis=1)
        ps = w @ p / w.sum(); qs = w @ q / w.sum()
        ph, qh = p - ps, q - qs
        if kind == "affine":
            M = np.linalg.solve((ph * w[:, None]).T @ ph, (ph * w[:, None]).T @ qh)
            out.append((vi - ps) @ M + qs)
        else:
            zp, zq = ph[:, 0] + 1j * ph[:, 1], qh[:, 0] + 1j * qh[:, 1]
            num = np.sum(w * zp.conj() * zq)
            z = num / np.sum(w * np.abs(zp) ** 2) if kind == "similarity" else num / abs(num)
            r = z * complex(*(vi - ps))
            out.append([r.real + qs[0], r.imag + qs[1]])
    return np.array(out)


def test_mls_lattice_error_is_measured_and_within_its_bound():
    t = methods.solve("mls-rigid", SIZE, _pairs_of(homography, _segments(8)), tolerance=0.25)
    info = t.info
    assert info["within_tolerance"] and info["interpolation_error_px"] <= 0.25
    # check the stated bound independently, away from the segments' endpoints and crossings
    g = t.grid_warp.grid
    rng = np.random.default_rng(11)
    p = rng.uniform([0, 0], [SIZE[0] - 1, SIZE[1] - 1], (3000, 2))
    ends = np.concatenate([[s[0], s[1]] for s in _segments(8)])
    from asapcore.methods.mls import _crossings
    sing = np.concatenate([ends, _crossings(ends[0::2], ends[1::2])])
    far = np.min(np.linalg.norm(p[:, None] - sing[None], axis=2), axis=1) > 2 * g.cell_size
    err = np.linalg.norm(t.grid_warp(p[far]) - t(p[far]), axis=1)
    assert err.max() <= 0.25 * 1.05


# --- the demo session ------------------------------------------------------------------------
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def demo():
    from asapcore.io import session
    from asapcore.io.photos import image_size

    s = session.load(ROOT / "resources" / "demo" / "demo.rephoto.json")
    return s, image_size(s.moving_path)


@pytest.mark.parametrize("name", list(methods.names()))
def test_every_method_gives_finite_values_on_the_demo(demo, name):
    s, size = demo
    lines = [p for p in s.enabled_pairs() if isinstance(p, LinePair)]
    points = [p for p in s.enabled_pairs() if isinstance(p, PointPair)]
    t = methods.solve(name, size, lines, points)
    w, h = size
    p = np.stack(np.meshgrid(np.linspace(0, w - 1, 23), np.linspace(0, h - 1, 17)), -1).reshape(-1, 2)
    q = t(p)
    assert np.all(np.isfinite(q))
    assert all(np.isfinite(v) for v in t.residuals.values())
    back = t.inverse(q)
    ok = np.all(np.isfinite(back), axis=1)
    assert ok.mean() > 0.9
    # where a warp folds (ASAP does on the demo) the preimage may be another point: it must
    # still map to the same place
    miss = np.linalg.norm(t(back[ok]) - q[ok], axis=1)
    # the lattice methods invert through their lattice, which is loose where the map has a
    # kink (MLS across its segments): most points exact, none far off
    assert np.quantile(miss, 0.98) < 0.01 and miss.max() < 0.5, (np.quantile(miss, 0.98), miss.max())


def test_soft_precision_loosens_the_lines():
    rng = np.random.default_rng(2)
    segs = _segments(8)
    pairs = [LinePair(tuple(map(tuple, s)), tuple(map(tuple, homography(s) + rng.normal(0, 1.0, (2, 2)))), id=k)
             for k, s in enumerate(segs)]
    for name in ("aaap", "tri-asap", "aaap-h"):
        exact = methods.solve(name, SIZE, pairs)
        soft = methods.solve(name, SIZE, pairs, precision=1.0)
        assert max(exact.residuals.values()) < 1e-5
        assert max(soft.residuals.values()) > 0.05, name
        assert soft.params["precision"] == 1.0
        # with noisy lines on a plane, the soft fit is nearer the truth
        p = _probe()
        e_exact = np.sqrt(np.mean(np.sum((exact(p) - homography(p)) ** 2, axis=1)))
        e_soft = np.sqrt(np.mean(np.sum((soft(p) - homography(p)) ** 2, axis=1)))
        if name != "tri-asap":  # ASAP cannot follow the plane either way; no claim for it
            assert e_soft < e_exact, (name, e_soft, e_exact)


def test_render_of_each_kind_of_transform_matches_its_inverse():
    yy, xx = np.indices((SIZE[1], SIZE[0]))
    img = np.dstack([xx, yy, np.zeros_like(xx)]).astype(np.float32)  # a photo that is its own coordinates
    pairs = _pairs_of(homography, _segments(8))
    for name in ("aaap", "tri-asap", "mls-similarity", "aaap-h", "homography"):
        t = methods.solve(name, SIZE, pairs)
        out, mask = render(img, t, (SIZE[1], SIZE[0]))
        q = np.stack([xx, yy], -1)[mask].astype(float)
        got = out[mask][:, :2]
        back = t.inverse(q)
        ok = np.all(np.isfinite(back), axis=1)
        # inside the outermost pixel centres (the render replicates the edge pixels beyond)
        ok &= np.all((back >= 0.5) & (back <= [SIZE[0] - 1.5, SIZE[1] - 1.5]), axis=1)
        if name.startswith("mls"):  # a lattice, re-solved where rough: within its stated bound of the map
            from asapcore.methods.lattice import EXPORT_BOUND_NEAR_END_PX

            assert np.linalg.norm(t(got[ok].astype(float)) - q[ok], axis=1).max() <= EXPORT_BOUND_NEAR_END_PX
            continue
        # bilinear sampling of a linear ramp is exact, so the render shows the inverse map
        assert np.abs(got[ok] - back[ok]).max() < 1e-2, name


def test_mesh_solver_agrees_with_the_engine_exact_and_soft():
    """Two independent solves of the same problem: the engine's incremental Warper and the
    registry's general MeshSolver on the same grid energy (used by aaap-h)."""
    from asapcore import Grid, Warper
    from asapcore.methods.mesh import grid_mesh_solver

    rng = np.random.default_rng(4)
    pairs = [LinePair(tuple(map(tuple, s)), tuple(map(tuple, homography(s) + rng.normal(0, 1.0, (2, 2)))), id=k)
             for k, s in enumerate(_segments(8))]
    grid = Grid.for_image(*SIZE, cells=30)
    ours = grid_mesh_solver(grid, 1.0, 1e-3)
    for precision in (None, 1.0, 3.0):
        kwargs = {} if precision is None else {"precision": precision}
        engine = Warper(grid, 1.0, 1e-3, **kwargs).solve(pairs)
        mine = ours.solve_grid(pairs, precision=precision)
        assert np.abs(engine.vertices - mine.vertices).max() < 1e-6, precision


def test_preview_of_a_transform_without_grid_matches_its_exact_render():
    yy, xx = np.indices((SIZE[1], SIZE[0]))
    img = (((xx // 24) + (yy // 24)) % 2 * 200 + 20).astype(np.uint8)
    t = methods.solve("tri-asap", SIZE, _pairs_of(homography, _segments(8)))
    exact, m1 = render(img, t, (SIZE[1], SIZE[0]))
    preview, m2 = render(img, t, (SIZE[1], SIZE[0]), quality="preview")
    both = m1 & m2
    # the preview may lose or gain up to a lattice step (8 px) along the edge of the coverage
    assert both.mean() > 0.7 and (m1 == m2).mean() > 0.95
    assert np.mean(np.abs(exact[both].astype(int) - preview[both])) < 3.0


def test_collapse_check_judges_any_transform():
    from asapcore.transforms.degenerate import collapse_reason

    pairs = _pairs_of(homography, _segments(6))
    h = methods.solve("homography", SIZE, pairs)
    assert collapse_reason(h) is None
    assert "covers no pixel" in collapse_reason(h, np.zeros((3, 3), dtype=bool))
    g = methods.solve("aaap", SIZE, pairs)
    assert collapse_reason(g) is None
    from asapcore import Warp
    from asapcore.methods.transform import GridTransform

    flat = Warp(g.grid_warp.grid, np.zeros_like(g.grid_warp.vertices) + 5.0)
    assert "collapses" in collapse_reason(GridTransform(flat))


@pytest.mark.parametrize("name", list(methods.names()))
def test_zero_length_segments_are_refused_by_every_method(name):
    from asapcore.errors import ConstraintError

    good = LinePair(((10, 200), (300, 250)), ((12, 205), (305, 240)), id=2)
    for bad in (LinePair(((10, 10), (200, 20)), ((15, 15), (15, 15)), id=1),
                LinePair(((30, 30), (30, 30)), ((15, 15), (40, 40)), id=1)):
        with pytest.raises(ConstraintError, match="constraint 1: the .* segment has zero length"):
            methods.solve(name, SIZE, [bad, good])


@pytest.mark.parametrize("name", ["aaap", "tri-asap", "aaap-h"])
def test_contradictory_constraints_are_named_in_conflicts(name):
    pairs = [PointPair((100, 100), (110, 105), id=1), PointPair((100, 100), (150, 105), id=2),
             LinePair(((10, 200), (300, 250)), ((12, 205), (305, 240)), id=3)]
    t = methods.solve(name, SIZE, pairs)
    assert set(t.conflicts) == {1, 2}
    assert abs(t.conflicts[1] - 20.0) < 1e-3  # each pulled 20 px from its target (half of 40)
