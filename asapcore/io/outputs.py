"""The one output guard: every path the CLI, the app's export or a screenshot writes goes through it.

It refuses, with a one-line message, a write that could destroy a photographer's files: an
existing file without ``overwrite``, any of the job's own photos or its session (also through a
symlink or a hard link), a folder, an unknown file ending, a missing folder (never created).
It only checks; the writers themselves write atomically (:func:`asapcore.io.photos.atomic_write`).

>>> check_output("out.xyz", overwrite=False)
Traceback (most recent call last):
...
asapcore.io.outputs.OutputError: cannot write out.xyz: use a name ending in .png, .jpg, .jpeg, .tif or .tiff
"""
from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path

from ..errors import RephotoError
from .formats import WRITE_SUFFIXES

__all__ = ["OutputError", "check_output", "KINDS", "same_file"]

#: file endings each kind of output may have
KINDS: dict[str, tuple[str, ...]] = {
    "image": tuple(WRITE_SUFFIXES),  # asapcore.io.formats: the one list
    "mesh": (".json", ".npz"),
    "screenshot": (".png", ".jpg", ".jpeg"),
    "session": (".json",),
}


class OutputError(RephotoError, ValueError):
    """An output path the guard refuses; the message is one line."""


def _ident(path: str) -> tuple[int, int] | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return (st.st_dev, st.st_ino)


def same_file(a: os.PathLike | str, b: os.PathLike | str) -> bool:
    """True when ``a`` and ``b`` name one file: the same resolved path, or one inode (hard link)."""
    a, b = os.fspath(a), os.fspath(b)
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    ia, ib = _ident(a), _ident(b)
    return ia is not None and ia == ib


def _endings(kinds: Iterable[str] | str, suffixes: Iterable[str] | None) -> tuple[str, ...]:
    if suffixes is not None:
        return tuple(s.lower() for s in suffixes)
    kinds = (kinds,) if isinstance(kinds, str) else tuple(kinds)
    out: list[str] = []
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"unknown output kind {k!r} (known: {', '.join(KINDS)})")
        out += [s for s in KINDS[k] if s not in out]
    return tuple(out)


def _or_list(items: tuple[str, ...]) -> str:
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " or " + items[-1]


def check_output(
    path: os.PathLike | str,
    *,
    overwrite: bool = False,
    protected: Iterable[os.PathLike | str | None] = (),
    kinds: Iterable[str] | str = ("image",),
    suffixes: Iterable[str] | None = None,
) -> Path:
    """Check that writing ``path`` is safe; return it as a Path.

    Parameters
    ----------
    path : where the output would go.
    overwrite : an existing file may be replaced (the user said so: ``--overwrite``, or confirmed
        it in a dialog).  Protected files are refused even then.
    protected : the job's inputs (its photos, its session file): never written, whatever the name
        used to reach them (symlinks are resolved; hard links compared by device and inode).
    kinds : kinds of output from :data:`KINDS` whose file endings are accepted.
    suffixes : the accepted endings instead of ``kinds`` (lower case, with the dot).

    Raises
    ------
    OutputError : with a one-line message saying what is wrong and what to do.
    """
    text = os.fspath(path) if path is not None else ""
    if not text.strip():
        raise OutputError("no output file given")
    out = Path(text)
    name = out.name or text
    if text.endswith(("/", os.sep)) or out.is_dir():
        raise OutputError(f"cannot write {text}: it is a folder; give a file name")
    endings = _endings(kinds, suffixes)
    if not out.name.lower().endswith(endings):
        raise OutputError(f"cannot write {name}: use a name ending in {_or_list(endings)}")
    for original in protected:
        if original is None or not os.fspath(original):
            continue
        if same_file(out, original):
            raise OutputError(f"refusing to write {name}: it is {_describe(original, out)}; choose another name")
    folder = out.parent if str(out.parent) else Path(".")
    if not folder.exists():
        raise OutputError(f"cannot write {name}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise OutputError(f"cannot write {name}: {folder} is not a folder")
    if os.path.lexists(out):
        if not os.path.exists(out):
            raise OutputError(f"cannot write {name}: it is a broken link")
        if not os.path.isfile(out):
            raise OutputError(f"cannot write {name}: it exists and is not a regular file")
        if not overwrite:
            raise OutputError(f"{text} exists; choose another name or pass --overwrite")
    return out


def _describe(original, out: Path) -> str:
    s = os.fspath(original).lower()
    if s.endswith(".json"):
        return "the session file"
    return "one of the session's photos"
