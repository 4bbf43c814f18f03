"""A session to and from its JSON object (the schema of :mod:`asapcore.io.session`): photo
paths relative to the session's folder, unknown fields kept, the first problem named by place.
"""
from __future__ import annotations

import copy
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from .. import limits
from ..errors import ConstraintError
from ..mesh.energy import PRESET_NAMES, preset
from ..rendering.framing import FRAMINGS, Framing
from ..solve.constraints import DIRECTION_KINDS, LINE_KINDS, LinePair, PointPair
from .session_schema import (
    _IMAGE_KEYS,
    _LINE_KEYS,
    _METHOD_KEYS,
    _POINT_KEYS,
    _TOP_KEYS,
    FORMAT,
    FORMAT_VERSION,
    MODES,
    SessionError,
    _choice,
    _flag,
    _list,
    _long_enough,
    _number,
    _object,
    _pair_id,
    _path_text,
    _point,
    _problem,
    _required,
    _segment,
    _show,
    _text,
    _within,
)
from .session_value import Extra, Method, Session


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
    if (alpha is None or beta is None) and name not in PRESET_NAMES and _registered(name):
        alpha, beta = (1.0 if alpha is None else alpha), (1e-3 if beta is None else beta)  # not an energy
    if alpha is None or beta is None:
        if name not in PRESET_NAMES:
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
    reference_extra: dict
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
    seen: dict[tuple, str] = {}
    for where, pair in [(f"lines[{k}]", p) for k, p in enumerate(lines)] + [
        (f"points[{k}]", p) for k, p in enumerate(points)
    ]:
        id_key = (type(pair.id), pair.id)
        if id_key in seen:
            raise _problem(f"{where}.id", f"the id {_show(pair.id)} is already used by {seen[id_key]}")
        seen[id_key] = where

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
