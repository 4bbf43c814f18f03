"""The session as a value: :class:`Session`, its :class:`Method` and the :class:`Extra` fields
kept from newer files.  Immutable; change one by making a modified copy.
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from .. import limits
from ..mesh.energy import preset
from ..mesh.grid import Grid
from ..rendering.framing import Framing
from ..solve.constraints import BORDER_CONDITIONS, LinePair, PointPair
from ..solve.solver import Warper, fixed_dofs
from .session_schema import (
    FORMAT_VERSION,
    MAX_CELLS,
    MODES,
    _choice,
    _frozen,
    _is_number,
    _number,
    _object,
    _path_text,
    _problem,
    _show,
    _text,
    _whole,
    _within,
)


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
    def new(cls, reference_path: os.PathLike | str, moving_path: os.PathLike | str, method: Method | None = None,
            mode: str = "rephoto") -> Session:
        """A session without pairs: AAAP (beta 1e-3), 60 cells, free border, unless ``method`` says otherwise."""
        # the fields hold absolute Paths; checked in __post_init__'s order (the moving photo first)
        moving = _absolute(moving_path, "moving.path")
        reference = _absolute(reference_path, "reference.path")
        return cls(reference, moving, method=method if method is not None else Method(), mode=mode)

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
        """The quad-grid Warper of this session's alpha, beta, cells and border: ``reuse`` if it
        fits, else a new one.

        It is the grid energy's factorisation, whatever ``method.name`` says: callers that use it
        (the live solve, ``rephoto info``) have checked that the method is a grid preset.  To
        solve a session with its own method use ``asapcore.solve_session`` (the registry).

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
