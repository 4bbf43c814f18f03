"""Warping methods behind one registry.

Every method is *prepared* once for a photo size (grids, meshes, factorisations) and then
solves many constraint sets, returning a :class:`~asapcore.methods.transform.Transform`:

>>> from asapcore import LinePair, methods
>>> methods.names()[:3]
('aaap', 'asap', 'two-triangle')
>>> pairs = [LinePair(((100, 100), (700, 120)), ((90, 110), (690, 100)), id=1),
...          LinePair(((100, 500), (700, 480)), ((95, 505), (700, 470)), id=2)]
>>> t = methods.solve("homography", (800, 600), pairs)
>>> t([[100.0, 100.0]]).round(6).tolist()
[[90.0, 110.0]]

``prepare(name, image_size, **params)`` returns the prepared object (``.solve(pairs, points)``)
for callers that solve repeatedly (the GUI, the evaluation); :func:`solve` keeps the few most
recent ones itself.  :func:`spec` describes a method's parameters for the CLI and the GUI.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .transform import (
    GridTransform,
    HomographyTransform,
    LatticeTransform,
    MeshTransform,
    Transform,
    constraint_residuals,
)

__all__ = [
    "Param",
    "MethodSpec",
    "names",
    "spec",
    "specs",
    "prepare",
    "solve",
    "check_params",
    "Transform",
    "GridTransform",
    "HomographyTransform",
    "LatticeTransform",
    "MeshTransform",
    "constraint_residuals",
]


@dataclass(frozen=True)
class Param:
    """One parameter of a method.

    ``kind`` is ``"float"``, ``"int"``, ``"choice"``, ``"bool"`` or ``"precision"`` (None =
    exact, or a positive number of px).
    """

    name: str
    kind: str
    default: Any
    help: str = ""
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple = ()
    log: bool = False  # a log-scaled quantity (beta, smoothing): the GUI steps it by factors

    def check(self, value):
        """``value`` converted to this parameter's type; ValueError with a one-line message."""
        where = f"parameter {self.name!r}"
        if self.kind == "precision":
            if value is None or (isinstance(value, str) and value.strip().lower() in ("exact", "none", "")):
                return None
            value = _number(value, where)
            if value == 0:
                return None
            if not value > 0:
                raise ValueError(f"{where}: a precision is a positive number of px, or 'exact'")
            return value
        if self.kind == "bool":
            if isinstance(value, str):
                low = value.strip().lower()
                if low in ("1", "true", "yes", "on"):
                    return True
                if low in ("0", "false", "no", "off"):
                    return False
                raise ValueError(f"{where}: expected true or false, got {value!r}")
            return bool(value)
        if self.kind == "choice":
            if value not in self.choices:
                raise ValueError(f"{where}: expected one of {', '.join(map(str, self.choices))}, got {value!r}")
            return value
        if value is None and self.default is None:
            return None
        number = _number(value, where)
        if self.kind == "int":
            if number != int(number):
                raise ValueError(f"{where}: expected a whole number, got {value!r}")
            number = int(number)
        if self.minimum is not None and number < self.minimum:
            raise ValueError(f"{where}: must be at least {self.minimum:g}, got {number:g}")
        if self.maximum is not None and number > self.maximum:
            raise ValueError(f"{where}: must be at most {self.maximum:g}, got {number:g}")
        return number


def _number(value, where) -> float:
    if isinstance(value, bool):
        raise ValueError(f"{where}: expected a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise ValueError(f"{where}: expected a finite number, got {value!r}")
    return number


@dataclass(frozen=True)
class MethodSpec:
    """A registered method: its name, a one-line summary, its parameters and its builder."""

    name: str
    label: str
    summary: str
    params: tuple
    build: Callable = field(repr=False)

    def param(self, name: str) -> Param:
        for p in self.params:
            if p.name == name:
                return p
        raise KeyError(name)

    def defaults(self) -> dict:
        return {p.name: p.default for p in self.params}


_REGISTRY: OrderedDict[str, MethodSpec] = OrderedDict()


def register(spec_: MethodSpec) -> MethodSpec:
    _REGISTRY[spec_.name] = spec_
    return spec_


def names() -> tuple:
    """The registered method names, in the order the GUI lists them."""
    return tuple(_REGISTRY)


def specs() -> tuple:
    return tuple(_REGISTRY.values())


def spec(name: str) -> MethodSpec:
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; known: {', '.join(_REGISTRY)}") from None


def check_params(name: str, params: dict) -> dict:
    """The full parameter dict of method ``name``: defaults filled in, values checked."""
    s = spec(name)
    known = {p.name for p in s.params}
    unknown = sorted(set(params) - known)
    if unknown:
        raise ValueError(f"method {name!r} has no parameter {', '.join(map(repr, unknown))}; "
                         f"its parameters: {', '.join(sorted(known)) or 'none'}")
    out = s.defaults()
    for key, value in params.items():
        out[key] = s.param(key).check(value)
    return out


def prepare(name: str, image_size, **params):
    """Prepare method ``name`` for a moving photo of ``image_size = (width, height)``.

    Returns an object whose ``solve(pairs, points=())`` returns a Transform.
    """
    w, h = (int(v) for v in image_size)
    if w < 1 or h < 1:
        raise ValueError(f"image size must be positive, got {image_size!r}")
    return _Prepared(spec(name).build((w, h), **check_params(name, params)), (w, h))


class _Prepared:
    """A prepared method; its transforms know the photo size they were solved for."""

    def __init__(self, inner, image_size):
        self.inner = inner
        self.image_size = image_size

    def solve(self, pairs, points=(), **options) -> Transform:
        # ``options``: a method's own solve options (``auto``: ``choice=`` keeps a candidate)
        # small dense algebra: multi-threaded BLAS only adds hand-over cost, and under load
        # (the GUI rendering, other processes) it made a homography fit 100x slower (2 -> 250 ms)
        from ..solve.solver import _single_thread_blas
        from .transform import check_segments

        check_segments([*pairs, *points])
        with _single_thread_blas():
            t = self.inner.solve(list(pairs), list(points), **options)
        t.image_size = self.image_size
        return t

    def __getattr__(self, name):  # the method's own attributes (grid, warper, solver, ...)
        return getattr(self.inner, name)


_PREPARED: OrderedDict[tuple, Any] = OrderedDict()
_KEEP = 4


def solve(name: str, image_size, pairs, points=(), **params) -> Transform:
    """Solve method ``name`` for the constraints and return its transform.

    ``image_size = (width, height)`` of the moving photo, ``pairs`` the engine's
    :class:`~asapcore.LinePair` s (point pairs are accepted there too), ``points`` its
    :class:`~asapcore.PointPair` s.  The prepared method is kept for the next call with the same
    name, size and parameters.
    """
    full = check_params(name, params)
    key = (name, tuple(int(v) for v in image_size), tuple(sorted(full.items())))
    prepared = _PREPARED.get(key)
    if prepared is None:
        prepared = prepare(name, image_size, **full)
        _PREPARED[key] = prepared
        while len(_PREPARED) > _KEEP:
            _PREPARED.popitem(last=False)
    else:
        _PREPARED.move_to_end(key)
    return prepared.solve(list(pairs), list(points))


from . import _builtin  # noqa: E402,F401  (registers the methods)
