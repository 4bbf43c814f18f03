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

This module reads and writes the files; the rest is in ``session_schema`` (constants, the error
type, the checks of single values), ``session_value`` (:class:`Session`, :class:`Method`,
:class:`Extra`) and ``session_json`` (:func:`from_dict`, :func:`to_dict`).  Every public name
is importable from here, and :class:`Session` also from :mod:`asapcore`.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

from .atomic import atomic_write, is_read_only
from .session_json import (
    from_dict,
    to_dict,
)
from .session_schema import (
    FORMAT,
    FORMAT_VERSION,
    MAX_FILE_BYTES,
    MODES,
    SessionError,
)
from .session_value import Extra, Method, Session, warper_key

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
