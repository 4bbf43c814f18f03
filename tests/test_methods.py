"""The method registry and each method against maps it can represent exactly."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from asapcore import LinePair, PointPair, methods, render
from asapcore.methods.transform import apply_homography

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
