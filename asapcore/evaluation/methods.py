"""The methods the evaluation runs, behind the registry's call shape.

``solve(name, image_size, pairs, points=(), **params)`` returns a transform: callable on
(n, 2) moving-photo points, giving reference-frame points.  Names the method registry
(``asapcore.methods``) offers are taken from it; the rest are the evaluation's own
implementations (:mod:`.softsolve`), so switching a method to the registry is the single
``_registry()`` lookup below.

Local methods
-------------
``homography``   least-squares global homography of the line endpoints and points.
``aaap``/``asap`` the engine's Warper, exact or with ``precision`` (soft rows, px); the
                 evaluation's own solve (:mod:`.softsolve`, equal to 1e-10 px) if the engine lacks it.
``aaap-h``       AAAP as the deviation from the best-fit homography, exact or soft.
``tps``          thin-plate spline through the endpoints, the line samples and the points.
``auto``         per-session choice among candidates by leave-one-line-out (:func:`loo_choice`).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..mesh.grid import Grid
from ..solve.solver import Warper
from .data import apply_homography
from .softsolve import GridModel, fit_homography, homography_points

__all__ = ["solve", "local_names", "HomographyTransform", "loo_choice", "DEFAULT_GRID"]

#: the product's grid and AAAP energy (the issue's measurements used the same)
DEFAULT_GRID = {"cells": 60, "samples_per_cell": 1.0}
PRESET_BETA = {"aaap": 1e-3, "asap": 3.0, "aaap-h": 1e-3}
_CACHE: dict = {}
USE_REGISTRY = True


def _registry():
    """The method registry if it is installed (branch ``methods``), else None."""
    if not USE_REGISTRY:
        return None
    try:
        from .. import methods as registry  # noqa: PLC0415
    except ImportError:
        return None
    return registry if hasattr(registry, "solve") and hasattr(registry, "names") else None


def local_names() -> tuple[str, ...]:
    return ("homography", "aaap", "asap", "aaap-h", "tps", "auto")


@dataclass(frozen=True)
class HomographyTransform:
    H: np.ndarray

    def __call__(self, points):
        return apply_homography(self.H, points)

    def inverse(self, points):
        return apply_homography(np.linalg.inv(self.H), points)


@dataclass(frozen=True)
class TPSTransform:
    rbf: Callable[[np.ndarray], np.ndarray]  # scipy's RBFInterpolator

    def __call__(self, points):
        return self.rbf(np.asarray(points, dtype=float).reshape(-1, 2))


def _grid(image_size, cells):
    return Grid.for_image(int(image_size[0]), int(image_size[1]), cells=int(cells))


def _model(image_size, beta, cells, samples_per_cell) -> GridModel:
    key = ("model", tuple(image_size), beta, cells, samples_per_cell)
    if key not in _CACHE:
        _CACHE[key] = GridModel(_grid(image_size, cells), 1.0, beta, samples_per_cell)
    return _CACHE[key]


def _warper(image_size, beta, cells, samples_per_cell) -> Warper:
    key = ("warper", tuple(image_size), beta, cells, samples_per_cell)
    if key not in _CACHE:
        _CACHE[key] = Warper(_grid(image_size, cells), 1.0, beta, samples_per_cell=samples_per_cell)
    return _CACHE[key]


def registry_prepared(reg, name, image_size, params):
    """The registry's prepared method, kept here for every setting the evaluation uses.

    The registry keeps only its last few prepared methods; the evaluation cycles through more
    settings than that per photo, and a rebuilt factorisation must not count as solve time.
    """
    key = ("registry", name, tuple(int(v) for v in image_size), tuple(sorted(params.items())))
    if key not in _CACHE:
        _CACHE[key] = reg.prepare(name, image_size, **params)
    return _CACHE[key]


def _engine_has_precision(warper) -> bool:
    import inspect

    return "precision" in inspect.signature(warper.solve).parameters


def clear_cache() -> None:
    _CACHE.clear()


def _with_kind(pairs, kind):
    return [replace(p, kind=kind) for p in pairs] if kind else list(pairs)


def _line_samples(pairs, spacing: float):
    src, dst = [], []
    for p in pairs:
        (a, b), (ra, rb) = np.asarray(p.moving), np.asarray(p.reference)
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        t = np.linspace(0, 1, k + 1)[:, None]
        src.append(a * (1 - t) + b * t)
        dst.append(ra * (1 - t) + rb * t)
    return src, dst


def solve(name: str, image_size, pairs, points=(), **params):
    """Solve ``name`` on the constraints; see the module docstring for the local methods.

    Common parameters: ``beta``, ``cells``, ``samples_per_cell``, ``kind`` (override the
    line kind: ``"flexible"`` or ``"linear"``), ``precision`` (px; 0 or None = exact).
    """
    reg = _registry()
    if reg is not None and name in reg.names():  # "auto" too: the registry's, as the app runs it
        rparams = {k: v for k, v in params.items() if k not in ("kind", "own_solver")}
        try:
            return registry_prepared(reg, name, image_size, rparams).solve(
                _with_kind(pairs, params.get("kind")), list(points))
        except TypeError:
            if name not in local_names():  # a parameter the registry's method lacks (e.g. precision)
                raise
    pairs = _with_kind(pairs, params.get("kind"))
    cells = params.get("cells", DEFAULT_GRID["cells"])
    spc = params.get("samples_per_cell", DEFAULT_GRID["samples_per_cell"])
    sigma = float(params.get("precision") or 0.0)
    if name == "homography":
        return HomographyTransform(fit_homography(*homography_points(pairs, points)))
    if name == "tps":
        from scipy.interpolate import RBFInterpolator

        spacing = max(image_size) / cells / spc
        src, dst = _line_samples(pairs, spacing)
        src = np.concatenate(src + [np.array([p.moving for p in points]).reshape(-1, 2)])
        dst = np.concatenate(dst + [np.array([p.reference for p in points]).reshape(-1, 2)])
        src, idx = np.unique(np.round(src, 9), axis=0, return_index=True)
        dst = dst[idx]
        smoothing = params.get("smoothing", 0.0)
        return TPSTransform(RBFInterpolator(src, dst, kernel="thin_plate_spline", smoothing=smoothing))
    if name in ("aaap", "asap", "aaap-h"):
        beta = float(params.get("beta", PRESET_BETA[name]))
        if name != "aaap-h" and not params.get("own_solver"):
            warper = _warper(image_size, beta, cells, spc)
            if sigma > 0 and not _engine_has_precision(warper):
                pass  # an engine without soft rows: the evaluation's own solve below
            elif sigma > 0:
                return warper.solve(list(pairs) + list(points), precision=sigma)
            else:
                return warper.solve(list(pairs) + list(points))
        model = _model(image_size, beta, cells, spc)
        C, d, _ = model.rows(pairs, points)
        prep = model.prepare(C)
        H = fit_homography(*homography_points(pairs, points)) if name == "aaap-h" else None
        return prep.warp(prep.solve(d, sigma, H))
    if name == "auto":
        choice, _ = loo_choice(image_size, pairs, points, params.get("candidates", AUTO_CANDIDATES))
        sub = dict(choice[1])
        return solve(choice[0], image_size, pairs, points, **sub)
    raise KeyError(f"unknown method {name!r}")


from ..methods import auto as _auto  # noqa: E402  (the registry's auto; one implementation)

#: what ``auto`` chooses between, simplest first: (method, params); see :mod:`asapcore.methods.auto`
AUTO_CANDIDATES = _auto.CANDIDATES
AUTO_MIN_LINES = _auto.MIN_LINES
AUTO_FALLBACK = _auto.CANDIDATES[_auto.FALLBACK]
AUTO_MARGIN = _auto.MARGIN


def loo_choice(image_size, pairs, points=(), candidates=AUTO_CANDIDATES, cells=60, spc=1.0, margin=AUTO_MARGIN):
    """The candidate :func:`asapcore.methods.auto.loo_choice` takes, and every candidate's score.

    Returns ``(candidate, {candidate index: RMS miss})``; the grid energies come from this
    module's cache, so that the evaluation prepares each photo size once.
    """
    index, scores = _auto.loo_choice(lambda beta: _model(image_size, beta, cells, spc), pairs, points,
                                     candidates, margin)
    if not scores:
        return AUTO_FALLBACK, {}
    return candidates[index], scores
