"""The session file's schema: its constants, its error type, and the checks of single values.

Every check names its place in the file (``lines[3].moving[1]``) so that the first problem
found can be reported where it is (:attr:`SessionError.json_path`).  The format itself is
documented in :mod:`asapcore.io.session`.
"""
from __future__ import annotations

import copy
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Any

from .. import limits
from ..errors import RephotoError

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
