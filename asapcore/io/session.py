"""Session files: the two photos, the line and point pairs and the warp method, as UTF-8 JSON.

A session is what a photographer saves and reopens: which photo is the *reference* (the vintage
photo, which stays fixed) and which is *moving* (the modern photo, which is warped), the pairs
that tie them together, and how to solve.  Example::

    {
      "format": "rephoto-session",
      "version": 2,
      "mode": "rephoto",
      "reference": {"path": "1890/market.jpg"},
      "moving": {"path": "2024/market.jpg"},
      "lines": [
        {"id": 1, "kind": "flexible", "moving": [[10, 20], [300, 25]],
         "reference": [[12, 18], [290, 30]], "enabled": true},
        {"id": 2, "kind": "vertical", "moving": [[50, 10], [52, 400]], "reference": null,
         "enabled": true},
        {"id": 3, "kind": "angle", "moving": [[0, 0], [100, 40]], "reference": null,
         "angle": 22.5, "enabled": true, "samples_per_cell": 2.0}
      ],
      "points": [{"id": 4, "moving": [200, 150], "reference": [190, 160], "enabled": true}],
      "method": {"name": "aaap", "alpha": 1.0, "beta": 0.001, "cells": 60,
                 "samples_per_cell": 1.0, "border": "free"},
      "view": {"zoom": 1.5}
    }

Fields
------
``format`` (required)
    Always ``"rephoto-session"``.
``version`` (required)
    Whole number; this code writes 2 and fully reads 1 and 2 (2 added ``mode`` and
    ``framing``; a version-1 file is a two-photo session).  A file of a *newer* version is read as
    far as it is understood: line or point objects this version cannot read are kept aside
    (written back on save, not used to solve) and :attr:`Session.warnings` says so.
``reference.path``, ``moving.path`` (required)
    File names, relative to the folder of the session file (absolute names are accepted on
    load; relative ones are written, with ``/``).  A missing photo does not stop loading: it is
    listed in :attr:`Session.missing` so that the user can be asked to find it.
``lines`` (optional, default ``[]``), each:
    ``id`` (required): a text or a whole number, unique among lines *and* points.
    ``kind``: ``flexible`` (default), ``linear``, ``vertical``, ``horizontal``, ``angle`` or ``on-line``.
    ``moving``: ``[[x0, y0], [x1, y1]]`` in moving-photo pixels (0-based, pixel centres at
    integers).  ``reference``: ``[[u0, v0], [u1, v1]]`` in reference pixels; required for
    flexible and linear, ``null`` (or absent) for vertical, horizontal and angle.
    ``angle``: degrees counter-clockwise from +x as seen on screen, required for ``angle``.
    ``enabled``: true (default) or false.  ``samples_per_cell``: positive number or ``null``.
``points`` (optional), each: ``id``, ``moving`` ``[x, y]``, ``reference`` ``[u, v]``, ``enabled``.
``method`` (optional; each key has a default)
    ``name`` (``"aaap"`` when absent, as in files written before there was a choice; new
    sessions are written with ``"auto"``; a preset of :func:`asapcore.mesh.energy.preset` or any label),
    ``alpha`` and ``beta`` (positive; default: the preset's values), ``cells`` (whole number
    1-300, cells along the long side of the moving photo, 60), ``samples_per_cell`` (positive,
    1.0), ``border`` (``free``, ``fixed`` or ``sliding``; ``free``).  ``name`` may be any
    method of :mod:`asapcore.methods` (``mls-rigid``, ``homography``, ...); ``params``
    (optional object) holds that method's own parameters (``precision``, ``mesh``, ...), the
    fields above being used where the method has them.
``view`` (optional)
    Any JSON object, for the user interface (zoom, scroll, ...); kept as it is.
``mode`` (optional, version 2; ``"rephoto"``)
    ``"rephoto"``: two photos.  ``"perspective"``: one photo corrected on its own; ``moving``
    names it and ``reference`` is the same file (written too, so that a version-1 reader opens
    the file as a two-photo session of that photo); the corrected photo lives in the photo's
    own pixel coordinates.
``framing`` (optional, perspective only)
    ``{"mode": "keep" | "fit" | "crop", "keep_aspect": false}``; default crop (see
    :mod:`asapcore.rendering.framing`).

Anything else is kept: unknown top-level keys, unknown keys inside ``reference``, ``moving``,
``method`` and inside each line and point object are written back on save (see :class:`Extra`).

Problems are reported one at a time, the first one found, as :class:`SessionError` naming its
place in the file (``lines[3].moving[1]: expected two numbers``) in :attr:`SessionError.json_path`.
Saving is atomic: an interrupted save leaves the previous file as it was.
"""
from __future__ import annotations

import copy
import json
import math
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from .. import limits
from ..errors import ConstraintError, RephotoError
from ..mesh.energy import PRESETS, preset
from ..mesh.grid import Grid
from ..rendering.framing import FRAMINGS, Framing
from ..solve.constraints import BORDER_CONDITIONS, DIRECTION_KINDS, LINE_KINDS, LinePair, PointPair
from ..solve.solver import Warper, fixed_dofs
from ..transforms.grid_warp import Warp
from .photos import atomic_write, is_read_only

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MODES",
    "Method",
    "Extra",
    "Session",
    "SessionError",
    "load",
    "save",
    "to_dict",
    "from_dict",
    "warper_key",
]

FORMAT = "rephoto-session"
FORMAT_VERSION = 2
#: what a session is about: two photos, or one photo whose perspective is corrected
MODES = ("rephoto", "perspective")
#: a session file larger than this is not a session (refused before parsing)
MAX_FILE_BYTES = 64 * 1024 * 1024
MAX_CELLS = limits.MAX_CELLS

_LINE_KEYS = ("id", "kind", "moving", "reference", "angle", "enabled", "samples_per_cell")
_POINT_KEYS = ("id", "moving", "reference", "enabled")
_METHOD_KEYS = ("name", "alpha", "beta", "cells", "samples_per_cell", "border", "params")
_IMAGE_KEYS = ("path",)
_TOP_KEYS = ("format", "version", "mode", "framing", "reference", "moving", "lines", "points", "method", "view")


class SessionError(RephotoError, ValueError):
    """A session cannot be read, saved or built.

    Attributes
    ----------
    json_path : str, where in the file the problem is (``"lines[3].moving[1]"``; ``""`` for the
        whole file).
    path : Path or None, the session file.
    line, column : int or None, position of a JSON syntax error.
    """

    def __init__(
        self,
        message: str,
        json_path: str = "",
        path: os.PathLike | str | None = None,
        line: int | None = None,
        column: int | None = None,
    ):
        super().__init__(message)
        self.json_path = json_path
        self.path = Path(path) if path is not None else None
        self.line = line
        self.column = column


def _problem(json_path: str, text: str) -> SessionError:
    return SessionError(f"{json_path}: {text}" if json_path else text, json_path)


def _show(value: Any) -> str:
    """A short JSON rendering of a bad value, for messages."""
    try:
        text = json.dumps(value, ensure_ascii=False)
    except (TypeError, ValueError):
        text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _frozen(mapping: Mapping | None) -> Mapping:
    return MappingProxyType(copy.deepcopy(dict(mapping or {})))


# --- checks of single values, each naming its place ----------------------------------------


def _is_number(value: Any) -> bool:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    if isinstance(value, int):  # JSON integers have no size limit; floats overflow at 1e308
        return abs(value) < 1e308  # beyond, float() overflows
    return math.isfinite(value)


def _number(value: Any, where: str, *, positive: bool = False) -> float:
    if not _is_number(value) or (positive and not value > 0):
        kind = "a positive number" if positive else "a number"
        raise _problem(where, f"expected {kind}, got {_show(value)}")
    return float(value)


def _within(value: float, where: str, low: float, high: float, why: str) -> float:
    if not low <= value <= high:
        raise _problem(where, f"expected a number from {low:g} to {high:g} ({why}), got {_show(value)}")
    return value


def _whole(value: Any, where: str, low: int, high: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _problem(where, f"expected a whole number from {low} to {high}, got {_show(value)}")
    return int(value)


def _text(value: Any, where: str) -> str:
    if not isinstance(value, str) or not value.strip():
        raise _problem(where, f"expected a text, got {_show(value)}")
    return value


def _choice(value: Any, where: str, options: Iterable[str]) -> str:
    options = tuple(options)
    if value not in options:
        raise _problem(where, f"expected one of {', '.join(options)}, got {_show(value)}")
    return value


def _flag(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise _problem(where, f"expected true or false, got {_show(value)}")
    return value


def _object(value: Any, where: str) -> dict:
    if not isinstance(value, dict):
        raise _problem(where, f"expected an object {{...}}, got {_show(value)}")
    return value


def _list(value: Any, where: str) -> list:
    if not isinstance(value, list):
        raise _problem(where, f"expected a list [...], got {_show(value)}")
    return value


def _point(value: Any, where: str) -> tuple[float, float]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2 and all(_is_number(v) for v in value)):
        raise _problem(where, f"expected two numbers, got {_show(value)}")
    x, y = float(value[0]), float(value[1])
    if max(abs(x), abs(y)) > limits.MAX_COORDINATE:
        raise _problem(where, f"expected pixel coordinates within {limits.MAX_COORDINATE:g}, got {_show(value)}")
    return x, y


def _long_enough(seg, where: str) -> None:
    (x0, y0), (x1, y1) = seg
    if math.hypot(x1 - x0, y1 - y0) < limits.MIN_SEGMENT_PX:
        raise _problem(where, f"the segment is shorter than {limits.MIN_SEGMENT_PX:g} px; draw it longer or remove it")


def _path_text(text: str, where: str) -> str:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        raise _problem(where, f"expected a file name, got one that is not valid Unicode: {_show(text)}") from None
    return text


def _segment(value: Any, where: str) -> tuple[tuple[float, float], tuple[float, float]]:
    if not (isinstance(value, (list, tuple)) and len(value) == 2):
        raise _problem(where, f"expected two points [[x, y], [x, y]], got {_show(value)}")
    return _point(value[0], f"{where}[0]"), _point(value[1], f"{where}[1]")


def _pair_id(value: Any, where: str):
    if isinstance(value, bool) or not isinstance(value, (int, str)) or value == "":
        raise _problem(where, f"expected a text or a whole number, got {_show(value)}")
    return value


def _required(obj: dict, key: str, where: str) -> Any:
    if key not in obj:
        raise _problem(f"{where}.{key}" if where else key, "missing")
    return obj[key]


# --- values ------------------------------------------------------------------------------------


def _method_params(value: Any) -> Mapping:
    """``method.params``: an object of plain values (numbers, text, true/false, null)."""
    obj = _object(value if not isinstance(value, MappingProxyType) else dict(value), "method.params")
    for key, v in obj.items():
        if not isinstance(key, str):
            raise _problem("method.params", f"keys must be text, got {_show(key)}")
        if not (v is None or isinstance(v, (str, bool)) or _is_number(v)):
            raise _problem(f"method.params.{key}", f"expected a number, text, true/false or null, got {_show(v)}")
    return MappingProxyType(dict(obj))


@dataclass(frozen=True)
class Method:
    """How to solve: the energy (alpha, beta), the grid density and the border condition.

    Attributes
    ----------
    name : label; a preset name ("aaap", "asap", "two-triangle", "bilinear", "mean-value") when
        alpha and beta come from it, or a method of :mod:`asapcore.methods`.  The default,
        ``"auto"``, is that of *new* sessions (issue 10: the warp chosen per session by
        leave-one-line-out); a file without ``method.name`` still means ``"aaap"``.
    alpha, beta : positive weights of the square-cell energy.
    cells : cells along the long side of the moving photo (1-300; see :mod:`asapcore.limits`).
    samples_per_cell : default sampling density of line constraints.
    border : "free", "fixed" or "sliding".

    Raises
    ------
    SessionError : a value is out of range; ``json_path`` is ``method.<field>``.
    """

    name: str = "auto"
    alpha: float = 1.0
    beta: float = 1e-3
    cells: int = 60
    samples_per_cell: float = 1.0
    border: str = "free"
    params: Mapping = field(default_factory=dict)  # method-specific (asapcore.methods), e.g. precision

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _method_params(self.params))
        object.__setattr__(self, "name", _text(self.name, "method.name"))
        alpha = _number(self.alpha, "method.alpha", positive=True)
        alpha = _within(alpha, "method.alpha", *limits.ALPHA_RANGE, "the energy's scale")
        object.__setattr__(self, "alpha", alpha)
        beta = _number(self.beta, "method.beta", positive=True)
        low, high = limits.BETA_RATIO_RANGE
        _within(beta, "method.beta", alpha * low, alpha * high, f"{low:g} to {high:g} times alpha: "
                "beyond it the energy cannot be factored reliably")
        object.__setattr__(self, "beta", beta)
        object.__setattr__(self, "cells", _whole(self.cells, "method.cells", 1, MAX_CELLS))
        spc = _number(self.samples_per_cell, "method.samples_per_cell", positive=True)
        _within(spc, "method.samples_per_cell", 1e-3, limits.MAX_SAMPLES_PER_CELL, "the solve's memory")
        object.__setattr__(self, "samples_per_cell", spc)
        object.__setattr__(self, "border", _choice(self.border, "method.border", BORDER_CONDITIONS))

    def __hash__(self) -> int:  # params is a mapping: hash its items
        return hash((self.name, self.alpha, self.beta, self.cells, self.samples_per_cell, self.border,
                     tuple(sorted(self.params.items(), key=lambda kv: kv[0]))))

    @classmethod
    def from_preset(cls, name: str, **changes) -> Method:
        """The method of a named energy preset, with other fields changed as given."""
        try:
            energy = preset(name)
        except ValueError as exc:
            raise _problem("method.name", str(exc)) from None
        return cls(name=name, alpha=energy.alpha, beta=energy.beta, **changes)


@dataclass(frozen=True)
class Extra:
    """What a session file holds that this version does not understand, to be written back.

    Attributes
    ----------
    top : unknown top-level keys and their values.
    reference, moving, method : unknown keys inside those objects.
    lines, points : unknown keys inside each line / point object, by pair id.
    unread_lines, unread_points : whole objects a newer version wrote that this one cannot read
        (e.g. a new kind of line); written back after the others, never solved with.
    """

    top: Mapping[str, Any] = field(default_factory=dict)
    reference: Mapping[str, Any] = field(default_factory=dict)
    moving: Mapping[str, Any] = field(default_factory=dict)
    method: Mapping[str, Any] = field(default_factory=dict)
    lines: Mapping[Any, Mapping[str, Any]] = field(default_factory=dict)
    points: Mapping[Any, Mapping[str, Any]] = field(default_factory=dict)
    unread_lines: tuple = ()
    unread_points: tuple = ()

    def __post_init__(self) -> None:
        for name in ("top", "reference", "moving", "method"):
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        for name in ("lines", "points"):
            per_id = {k: _frozen(v) for k, v in dict(getattr(self, name)).items() if v}
            object.__setattr__(self, name, MappingProxyType(per_id))
        for name in ("unread_lines", "unread_points"):
            object.__setattr__(self, name, tuple(_frozen(v) for v in getattr(self, name)))


def _absolute(path: os.PathLike | str, where: str) -> Path:
    text = os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
    if not isinstance(text, str) or not text.strip() or "\x00" in text:
        raise _problem(where, f"expected a file name, got {_show(text)}")
    _path_text(text, where)
    return Path(os.path.abspath(text))


def warper_key(grid: Grid, params: Any) -> tuple:
    """What a factored Warper depends on, and so when one can be reused: the one rule for it.

    ``params`` is a :class:`Method` (what a session asks for) or a :class:`Warper` (what one was
    built with): both carry ``alpha``, ``beta``, ``border`` and ``samples_per_cell``.  The pairs
    are not in it: they change on every edit and the Warper solves each set anew.
    """
    return (grid, float(params.alpha), float(params.beta), str(params.border), float(params.samples_per_cell))


@dataclass(frozen=True)
class Session:
    """One re-photography job, as a value: change it by making modified copies.

    Attributes
    ----------
    reference_path : absolute Path of the reference (vintage) photo, which stays fixed.
    moving_path : absolute Path of the moving (modern) photo, which is warped.
    line_pairs : tuple of LinePair.
    point_pairs : tuple of PointPair.  Ids are unique among lines and points together.
    method : Method.
    view : read-only mapping, free-form user-interface state.
    extra : Extra, fields from the file that this version does not understand.
    version : format version of the file it came from (kept when a newer file is re-saved).
    warnings : sentences about the loading (e.g. a newer format); not part of equality.
    mode : "rephoto" (two photos) or "perspective" (one photo: ``reference_path`` is always
        ``moving_path``, which :func:`asapcore.perspective.correct.new_session` sets).
    framing : :class:`asapcore.rendering.framing.Framing` of a perspective session's output.

    Notes
    -----
    Change it with ``dataclasses.replace``; the app's edits (``app.model.edits``: pairs added,
    moved, removed, photos relinked) are the one edit API built on that.  Relative paths given here
    are made absolute against the current folder.
    """

    reference_path: Path
    moving_path: Path
    line_pairs: tuple = ()
    point_pairs: tuple = ()
    method: Method = field(default_factory=Method)
    view: Mapping[str, Any] = field(default_factory=dict)
    extra: Extra = field(default_factory=Extra)
    version: int = FORMAT_VERSION
    warnings: tuple = field(default=(), compare=False)
    mode: str = "rephoto"
    framing: Framing = field(default_factory=Framing)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", _choice(self.mode, "mode", MODES))
        if not isinstance(self.framing, Framing):
            raise _problem("framing", f"expected a Framing, got {type(self.framing).__name__}")
        object.__setattr__(self, "moving_path", _absolute(self.moving_path, "moving.path"))
        if self.mode == "perspective":  # one photo: both roles are it, relinking moves both
            object.__setattr__(self, "reference_path", self.moving_path)
        object.__setattr__(self, "reference_path", _absolute(self.reference_path, "reference.path"))
        lines, points = tuple(self.line_pairs), tuple(self.point_pairs)
        seen: dict = {}
        for group, items, kind in (("lines", lines, LinePair), ("points", points, PointPair)):
            for k, pair in enumerate(items):
                where = f"{group}[{k}]"
                if not isinstance(pair, kind):
                    raise _problem(where, f"expected a {kind.__name__}, got {type(pair).__name__}")
                key = (type(pair.id), pair.id)  # 1 and "1" are different ids, as in JSON
                if key in seen:
                    raise _problem(f"{where}.id", f"the id {_show(pair.id)} is already used by {seen[key]}")
                seen[key] = where
        object.__setattr__(self, "line_pairs", lines)
        object.__setattr__(self, "point_pairs", points)
        if not isinstance(self.method, Method):
            raise _problem("method", f"expected a Method, got {type(self.method).__name__}")
        if not isinstance(self.view, Mapping):
            raise _problem("view", f"expected an object {{...}}, got {_show(self.view)}")
        object.__setattr__(self, "view", _frozen(self.view))
        # unknown per-pair keys live only as long as their pair
        extra = self.extra
        line_ids = {p.id for p in lines}
        point_ids = {p.id for p in points}
        if set(extra.lines) - line_ids or set(extra.points) - point_ids:
            extra = replace(
                extra,
                lines={k: v for k, v in extra.lines.items() if k in line_ids},
                points={k: v for k, v in extra.points.items() if k in point_ids},
            )
        object.__setattr__(self, "extra", extra)
        if isinstance(self.version, bool) or not isinstance(self.version, int) or self.version < 1:
            raise _problem("version", f"expected a whole number, 1 or more, got {_show(self.version)}")
        object.__setattr__(self, "warnings", tuple(self.warnings))

    # --- making sessions -----------------------------------------------------------------------
    @classmethod
    def new(cls, reference_path: os.PathLike | str, moving_path: os.PathLike | str, method: Method | None = None):
        """A session without pairs: AAAP (beta 1e-3), 60 cells, free border."""
        return cls(reference_path, moving_path, method=method if method is not None else Method())

    # --- reading it ----------------------------------------------------------------------------
    @property
    def pairs(self) -> tuple:
        """All line pairs, then all point pairs."""
        return (*self.line_pairs, *self.point_pairs)

    def enabled_pairs(self) -> tuple:
        return tuple(p for p in self.pairs if p.enabled)

    def find(self, pair_id):
        """The line or point pair with this id, or None."""
        return next((p for p in self.pairs if p.id == pair_id), None)

    @property
    def missing(self) -> dict[str, Path]:
        """The photos not found at their paths right now: ``{"reference" | "moving": path}``."""
        out = {}
        roles = (("moving", self.moving_path),) if self.mode == "perspective" else (
            ("reference", self.reference_path), ("moving", self.moving_path))
        for role, path in roles:
            if not path.is_file():
                out[role] = path
        return out

    # --- solving -------------------------------------------------------------------------------
    def grid(self) -> Grid:
        """The grid over the moving photo (its size read from the header, nothing decoded).

        Raises
        ------
        PhotoError : the moving photo is missing or unreadable.
        """
        width, height = limits.photo_size(self.moving_path, "moving")
        return Grid.for_image(width, height, cells=self.method.cells)

    def _where(self, enabled_only: bool = True):
        lines = [(f"lines[{k}]", p) for k, p in enumerate(self.line_pairs)]
        points = [(f"points[{k}]", p) for k, p in enumerate(self.point_pairs)]
        return [(w, p) for w, p in lines + points if p.enabled or not enabled_only]

    def check_limits(self, grid: Grid | None = None, *, photos: bool = True) -> None:
        """Refuse what this session's solve could not do in memory (see :mod:`asapcore.limits`).

        Reads the headers of both photos (the reference only when it is there); with
        ``photos=False`` only the load of the enabled pairs on ``grid`` is checked (cheap
        enough for every edit).

        Raises
        ------
        PhotoError : a photo is unreadable, or has more pixels than the limit.
        SessionError : coordinates far outside their photo, or too many samples; ``json_path``
            names the place.
        """
        grid = self.grid() if grid is None else grid
        if photos:
            sizes = {"moving": limits.photo_size(self.moving_path, "moving")}
            if os.path.lexists(self.reference_path):
                sizes["reference"] = limits.photo_size(self.reference_path, "reference")
            limits.check_coordinates(self._where(False), sizes)
        limits.check_load(self._where(), grid, self.method.samples_per_cell)

    def warper(self, reuse: Warper | None = None, grid: Grid | None = None) -> Warper:
        """A Warper for this session's grid and method: ``reuse`` if it fits, else a new one.

        Building a Warper factors the energy (the slow part); keep the one returned and pass it
        back as ``reuse`` while only pairs change.  ``grid``: the grid over the moving photo when
        the caller knows its size (no header read), else :meth:`grid`.
        """
        grid = self.grid() if grid is None else grid
        m = self.method
        if reuse is not None and warper_key(reuse.grid, reuse) == warper_key(grid, m):
            return reuse
        if len(np.unique(fixed_dofs(grid, m.border))) >= 2 * grid.n_vertices:
            raise _problem("method.cells", f"with {grid.nx} x {grid.ny} cells and the {m.border} border no grid "
                           "vertex is free to move; use more cells or the free border")
        try:
            return Warper(grid, m.alpha, m.beta, border=m.border, samples_per_cell=m.samples_per_cell)
        except MemoryError:
            raise _problem("method.cells", f"not enough memory to set up {m.cells} cells; use fewer") from None
        except (ValueError, RuntimeError) as exc:  # e.g. the energy found not positive definite
            raise _problem("method", f"the energy (alpha {m.alpha:g}, beta {m.beta:g}) cannot be factored: {exc}") from None

    def solve(self, warper: Warper | None = None) -> Warp:
        """Warp of the moving photo that satisfies the enabled pairs.

        Parameters
        ----------
        warper : a Warper to reuse when it matches (see :meth:`warper`); otherwise one is built.

        Raises
        ------
        PhotoError : the moving photo cannot be found or read.
        ConstraintError, ConstraintConflict : from the solver, naming the pairs concerned.
        SessionError : beyond the limits of :meth:`check_limits`, or out of memory.
        """
        self.check_limits()  # before the factorisation: refusing should be quick
        chosen = self.warper(reuse=warper)
        try:
            return chosen.solve(self.enabled_pairs())
        except MemoryError:
            raise _problem("lines", "not enough memory to solve these lines and points; use fewer cells or lines") from None


# --- from and to JSON ------------------------------------------------------------------------


def _line_from(obj: dict, where: str) -> LinePair:
    pair_id = _pair_id(_required(obj, "id", where), f"{where}.id")
    kind = _choice(obj.get("kind", "flexible"), f"{where}.kind", LINE_KINDS)
    moving = _segment(_required(obj, "moving", where), f"{where}.moving")
    _long_enough(moving, f"{where}.moving")
    ref_value = obj.get("reference")
    if kind in DIRECTION_KINDS:
        reference = None if ref_value is None else _segment(ref_value, f"{where}.reference")
    else:
        if ref_value is None:
            raise _problem(f"{where}.reference", f"a {kind} line needs a reference segment [[u, v], [u, v]]")
        reference = _segment(ref_value, f"{where}.reference")
        _long_enough(reference, f"{where}.reference")
    angle = obj.get("angle")
    if kind == "angle" and angle is None:
        raise _problem(f"{where}.angle", "an angle line needs its angle in degrees")
    angle = None if angle is None else _number(angle, f"{where}.angle")
    enabled = _flag(obj.get("enabled", True), f"{where}.enabled")
    spc = obj.get("samples_per_cell")
    spc = None if spc is None else _number(spc, f"{where}.samples_per_cell", positive=True)
    if spc is not None:
        _within(spc, f"{where}.samples_per_cell", 1e-3, limits.MAX_SAMPLES_PER_CELL, "the solve's memory")
    try:
        return LinePair(moving, reference, kind, pair_id, angle, spc, enabled)
    except ConstraintError as exc:  # checked above; kept so that no check can slip through
        raise _problem(where, str(exc)) from None


def _point_from(obj: dict, where: str) -> PointPair:
    pair_id = _pair_id(_required(obj, "id", where), f"{where}.id")
    moving = _point(_required(obj, "moving", where), f"{where}.moving")
    reference = _point(_required(obj, "reference", where), f"{where}.reference")
    enabled = _flag(obj.get("enabled", True), f"{where}.enabled")
    try:
        return PointPair(moving, reference, pair_id, enabled)
    except ConstraintError as exc:
        raise _problem(where, str(exc)) from None


def _method_from(value: Any) -> Method:
    obj = _object(value, "method")
    # a file that names no method was written when AAAP was the only one: it keeps meaning AAAP
    # (new sessions default to "auto" through Method(), never through a missing name)
    name = _text(obj.get("name", "aaap"), "method.name")
    alpha, beta = obj.get("alpha"), obj.get("beta")
    if (alpha is None or beta is None) and name not in PRESETS and name != "mean-value" and _registered(name):
        alpha, beta = (1.0 if alpha is None else alpha), (1e-3 if beta is None else beta)  # not an energy
    if alpha is None or beta is None:
        if name != "mean-value" and name not in PRESETS:
            raise _problem(f"method.{'alpha' if alpha is None else 'beta'}", f"missing, and {name!r} is not a preset")
        energy = preset(name)
        alpha = energy.alpha if alpha is None else alpha
        beta = energy.beta if beta is None else beta
    return Method(
        name=name,
        alpha=alpha,
        beta=beta,
        cells=obj.get("cells", 60),
        samples_per_cell=obj.get("samples_per_cell", 1.0),
        border=obj.get("border", "free"),
        params=obj.get("params", {}),
    )


def _registered(name: str) -> bool:
    """True if ``name`` is a method of :mod:`asapcore.methods` (imported only when needed)."""
    from .. import methods

    return name in methods.names()


def _image_from(data: dict, role: str, folder: Path) -> tuple[Path, dict]:
    obj = _object(_required(data, role, ""), role)
    text = _path_text(_text(_required(obj, "path", role), f"{role}.path"), f"{role}.path")
    if "\x00" in text:
        raise _problem(f"{role}.path", "expected a file name")
    path = Path(text)
    full = path if path.is_absolute() else folder / path
    return Path(os.path.normpath(full)), {k: v for k, v in obj.items() if k not in _IMAGE_KEYS}


def _unknown(obj: dict, known: Iterable[str]) -> dict:
    known = set(known)
    return {k: v for k, v in obj.items() if k not in known}


def from_dict(data: Any, folder: os.PathLike | str) -> Session:
    """The Session a parsed session file describes; relative paths resolve against ``folder``.

    Raises
    ------
    SessionError : the first problem found, with its ``json_path``.
    """
    folder = Path(folder)
    data = _object(data, "")  # "": the whole file
    deep = limits.too_deep(data)
    if deep is not None:  # copying and saving recurse: refuse before either
        raise _problem(deep, f"nested more than {limits.MAX_DEPTH} levels deep")
    broken = limits.bad_text(data)
    if broken is not None:  # it could never be saved again
        raise _problem(broken, "holds a text that is not valid Unicode (a lone surrogate such as \\ud800)")
    fmt = data.get("format")
    if fmt != FORMAT:
        got = "missing" if "format" not in data else f"expected {_show(FORMAT)}, got {_show(fmt)}"
        raise _problem("format", f"{got}; this is not a Rephoto session file")
    version = data.get("version")
    if "version" not in data:
        raise _problem("version", "missing")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise _problem("version", f"expected a whole number, 1 or more, got {_show(version)}")
    newer = version > FORMAT_VERSION
    warnings: list[str] = []
    if newer:
        warnings.append(
            f"This session was saved by a newer Rephoto (format version {version}; this one reads "
            f"version {FORMAT_VERSION}). What it does not understand is kept when you save, but not used."
        )

    mode = _choice(data.get("mode", "rephoto"), "mode", MODES)
    framing = _framing_from(data.get("framing", {})) if mode == "perspective" else Framing()
    moving_path, moving_extra = _image_from(data, "moving", folder)
    if mode == "perspective" and "reference" not in data:
        reference_path, reference_extra = moving_path, {}
    else:
        reference_path, reference_extra = _image_from(data, "reference", folder)

    def pairs(key: str, build, known_keys):
        items, extras, unread = [], {}, []
        for k, item in enumerate(_list(data.get(key, []), key)):
            where = f"{key}[{k}]"
            obj = _object(item, where)
            try:
                pair = build(obj, where)
            except SessionError as exc:
                if not newer:
                    raise
                unread.append(obj)
                warnings.append(f"{where} is kept but not used: {exc}.")
                continue
            items.append(pair)
            extras[pair.id] = _unknown(obj, known_keys)
        return tuple(items), extras, tuple(unread)

    for key in ("lines", "points"):
        if isinstance(data.get(key), list) and len(data[key]) > limits.MAX_PAIRS:
            raise _problem(key, f"{len(data[key])} items; a session holds at most {limits.MAX_PAIRS} lines and points")
    lines, line_extra, unread_lines = pairs("lines", _line_from, _LINE_KEYS)
    points, point_extra, unread_points = pairs("points", _point_from, _POINT_KEYS)
    if len(lines) + len(points) > limits.MAX_PAIRS:
        raise _problem("points", f"{len(lines) + len(points)} lines and points; a session holds at most {limits.MAX_PAIRS}")
    seen = {}
    for where, pair in [(f"lines[{k}]", p) for k, p in enumerate(lines)] + [
        (f"points[{k}]", p) for k, p in enumerate(points)
    ]:
        key = (type(pair.id), pair.id)
        if key in seen:
            raise _problem(f"{where}.id", f"the id {_show(pair.id)} is already used by {seen[key]}")
        seen[key] = where

    method_value = data.get("method", {})
    method = _method_from(method_value)
    view = _object(data.get("view", {}), "view")
    extra = Extra(
        top=_unknown(data, _TOP_KEYS),
        reference=reference_extra,
        moving=moving_extra,
        method=_unknown(method_value, _METHOD_KEYS),
        lines=line_extra,
        points=point_extra,
        unread_lines=unread_lines,
        unread_points=unread_points,
    )
    return Session(
        # an older file is read into the current version (it is written back as such)
        reference_path, moving_path, lines, points, method, view, extra, version=max(version, FORMAT_VERSION),
        warnings=tuple(warnings), mode=mode, framing=framing,
    )


def _framing_from(value: Any) -> Framing:
    obj = _object(value, "framing")
    mode = _choice(obj.get("mode", "crop"), "framing.mode", FRAMINGS)
    return Framing(mode, _flag(obj.get("keep_aspect", False), "framing.keep_aspect"))


def _relative(path: Path, folder: Path) -> str:
    """``path`` relative to ``folder`` with ``/``; absolute when there is no relative way (drives)."""
    try:
        return Path(os.path.relpath(path, folder)).as_posix()
    except ValueError:
        return Path(path).as_posix()


def _json_id(pair_id, where: str):
    if isinstance(pair_id, bool) or not isinstance(pair_id, (int, str)) or pair_id == "":
        raise _problem(f"{where}.id", f"cannot be saved: an id must be a text or a whole number, not {pair_id!r}")
    return pair_id


def _with_unknown(known: dict, unknown: Mapping) -> dict:
    out = dict(known)
    for key, value in unknown.items():
        if key not in out:  # an unknown key can never override a known one
            out[key] = copy.deepcopy(value)
    return out


def to_dict(session: Session, folder: os.PathLike | str) -> dict:
    """The JSON object of ``session`` as saved in ``folder`` (paths made relative to it)."""
    folder = Path(folder)
    extra = session.extra
    lines = []
    for k, p in enumerate(session.line_pairs):
        obj = {
            "id": _json_id(p.id, f"lines[{k}]"),
            "kind": p.kind,
            "moving": [list(p.moving[0]), list(p.moving[1])],
            "reference": None if p.reference is None else [list(p.reference[0]), list(p.reference[1])],
        }
        if p.angle is not None:
            obj["angle"] = p.angle
        obj["enabled"] = p.enabled
        if p.samples_per_cell is not None:
            obj["samples_per_cell"] = p.samples_per_cell
        lines.append(_with_unknown(obj, extra.lines.get(p.id, {})))
    lines += [copy.deepcopy(dict(obj)) for obj in extra.unread_lines]
    points = []
    for k, p in enumerate(session.point_pairs):
        obj = {
            "id": _json_id(p.id, f"points[{k}]"),
            "moving": list(p.moving),
            "reference": list(p.reference),
            "enabled": p.enabled,
        }
        points.append(_with_unknown(obj, extra.points.get(p.id, {})))
    points += [copy.deepcopy(dict(obj)) for obj in extra.unread_points]
    m = session.method
    method = {
        "name": m.name,
        "alpha": m.alpha,
        "beta": m.beta,
        "cells": m.cells,
        "samples_per_cell": m.samples_per_cell,
        "border": m.border,
    }
    if m.params:  # written only when set, so files of the grid presets stay as they were
        method["params"] = dict(m.params)
    known = {
        "format": FORMAT,
        # a newer file keeps its number, so that older versions keep warning about it
        "version": max(session.version, FORMAT_VERSION),
        "mode": session.mode,
        "reference": _with_unknown({"path": _relative(session.reference_path, folder)}, extra.reference),
        "moving": _with_unknown({"path": _relative(session.moving_path, folder)}, extra.moving),
        "lines": lines,
        "points": points,
        "method": _with_unknown(method, extra.method),
        "view": copy.deepcopy(dict(session.view)),
    }
    if session.mode == "perspective":
        known["framing"] = {"mode": session.framing.mode, "keep_aspect": session.framing.keep_aspect}
    return _with_unknown(known, extra.top)


# --- files -------------------------------------------------------------------------------------


def _name(path: Path) -> str:
    return f"'{path.name or path}'"


def _dumps(data: dict) -> str:
    """JSON text with one line or point per line: readable, and diffs show what moved."""

    def dump(value, indent=None):
        return json.dumps(value, ensure_ascii=False, allow_nan=False, indent=indent)

    parts = []
    for key, value in data.items():
        if key in ("lines", "points") and isinstance(value, list) and value:
            items = ",\n".join("    " + dump(item) for item in value)
            parts.append(f"  {dump(key)}: [\n{items}\n  ]")
        else:
            parts.append(f"  {dump(key)}: " + dump(value, 2).replace("\n", "\n  "))
    return "{\n" + ",\n".join(parts) + "\n}\n"


def load(path: os.PathLike | str) -> Session:
    """Read a session file.

    Photos that are not where the file says do not stop loading: see :attr:`Session.missing`.

    Raises
    ------
    SessionError : unreadable file, broken JSON (with ``line`` and ``column``), or the first
        invalid field (with ``json_path``); the message is one sentence naming the file.
    """
    path = Path(path)
    head = f"Cannot open the session {_name(path)}"
    try:
        size = os.path.getsize(path)
        if size > MAX_FILE_BYTES:
            raise SessionError(f"{head}: at {size / 1e6:.0f} MB it is too large to be a session file.", path=path)
        raw = path.read_bytes()
    except FileNotFoundError:
        raise SessionError(f"{head}: there is no such file in {path.parent}.", path=path) from None
    except IsADirectoryError:
        raise SessionError(f"{head}: it is a folder.", path=path) from None
    except PermissionError:
        raise SessionError(f"{head}: no permission to read it.", path=path) from None
    except OSError as exc:
        raise SessionError(f"{head}: {exc.strerror or exc}.", path=path) from None
    try:
        text = raw.decode("utf-8-sig")  # a byte order mark, as some editors add, is fine
    except UnicodeDecodeError as exc:
        raise SessionError(f"{head}: it is not UTF-8 text (byte {exc.start}).", path=path) from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise SessionError(
            f"{head}: it is not valid JSON ({exc.msg} at line {exc.lineno}, column {exc.colno}).",
            path=path,
            line=exc.lineno,
            column=exc.colno,
        ) from None
    except RecursionError:
        raise SessionError(f"{head}: it is nested too deeply to be a session file.", path=path) from None
    folder = Path(os.path.realpath(path)).parent
    try:
        return from_dict(data, folder)
    except SessionError as exc:
        raise SessionError(f"{head}: {exc}.", exc.json_path, path) from None


def save(session: Session, path: os.PathLike | str) -> None:
    """Write ``session`` to ``path`` atomically, photo paths relative to its folder.

    The text is complete in memory before the file is touched; it goes to a temporary file in
    the same folder, is flushed and fsync'ed, then renamed over ``path``.  If anything fails the
    previous file is intact and no temporary file remains.

    Raises
    ------
    SessionError : the session holds something JSON cannot store, or the write failed.
    """
    path = Path(path)
    head = f"Cannot save the session {_name(path)}"
    if not isinstance(session, Session):
        raise TypeError(f"expected a Session, got {type(session).__name__}")
    folder = Path(os.path.realpath(path)).parent
    try:
        data = to_dict(session, folder)
    except SessionError as exc:
        raise SessionError(f"{head}: {exc}.", exc.json_path, path) from None
    try:
        text = _dumps(data)
    except (TypeError, ValueError) as exc:
        raise SessionError(f"{head}: the view or kept fields hold a value JSON cannot store ({exc}).", path=path) from None
    if not folder.is_dir():
        raise SessionError(f"{head}: the folder {folder} does not exist.", path=path)
    if is_read_only(path):
        raise SessionError(f"{head}: the file is read-only.", path=path)
    try:
        encoded = text.encode("utf-8")
    except UnicodeEncodeError:
        raise SessionError(f"{head}: the view or kept fields hold a text that is not valid Unicode.", path=path) from None
    try:
        atomic_write(path, lambda f: f.write(encoded))
    except IsADirectoryError:
        raise SessionError(f"{head}: a folder has that name.", path=path) from None
    except PermissionError:
        raise SessionError(f"{head}: no permission to write in {folder}.", path=path) from None
    except OSError as exc:
        raise SessionError(f"{head}: {exc.strerror or exc}.", path=path) from None
