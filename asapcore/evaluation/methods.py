"""The methods the evaluation runs: those of the method registry (:mod:`asapcore.methods`).

``solve(name, image_size, pairs, points=(), **params)`` is the registry's solve, with the
method prepared once per photo size and setting (:func:`registry_prepared`) so that no
factorisation is counted as solve time, and one parameter of the evaluation's own: ``kind``
overrides the line kind of every pair (``"flexible"`` or ``"linear"``, the sweep's rows).
:func:`loo_choice` is ``auto``'s leave-one-line-out choice with every candidate's score.
"""
from __future__ import annotations

from dataclasses import replace

from .. import methods as registry
from ..mesh.grid import Grid
from ..methods import auto as _auto
from ..methods.softsolve import GridModel

__all__ = ["solve", "registry_prepared", "loo_choice", "clear_cache", "DEFAULT_GRID"]

#: the product's grid and AAAP energy (the issue's measurements used the same)
DEFAULT_GRID = {"cells": 60, "samples_per_cell": 1.0}
_CACHE: dict = {}


def _model(image_size, beta, cells, samples_per_cell) -> GridModel:
    key = ("model", tuple(image_size), beta, cells, samples_per_cell)
    if key not in _CACHE:
        grid = Grid.for_image(int(image_size[0]), int(image_size[1]), cells=int(cells))
        _CACHE[key] = GridModel(grid, 1.0, beta, samples_per_cell)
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


def clear_cache() -> None:
    _CACHE.clear()


def solve(name: str, image_size, pairs, points=(), **params):
    """Solve the registry's method ``name`` on the constraints (``kind``: override the pairs' kind).

    Raises
    ------
    KeyError : ``name`` is not a method of the registry.
    """
    if name not in registry.names():
        raise KeyError(f"unknown method {name!r}")
    kind = params.pop("kind", None)
    pairs = [replace(p, kind=kind) for p in pairs] if kind else list(pairs)
    return registry_prepared(registry, name, image_size, params).solve(pairs, list(points))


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
