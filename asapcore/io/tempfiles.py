"""Temporary files of interrupted saves: recognised by name, removed once they are stale.

:func:`asapcore.io.photos.atomic_write` writes ``.NAME.XXXXXXXX.tmp`` beside ``NAME`` and renames
it over ``NAME``; a save killed in between (power cut, ``kill -9``) leaves the temporary file.
Only files of exactly that pattern, for that target, and older than a save can take, are
removed, so a save running at the same time in another process is never disturbed.
"""
from __future__ import annotations

import os
import re
import time
from pathlib import Path

__all__ = ["STALE_AFTER_S", "stale_temps", "remove_stale_temps"]

#: a temporary file this old (seconds since last written) belongs to no running save
STALE_AFTER_S = 60.0

_TOKEN = re.compile(r"\.[0-9a-f]{8}\.tmp")


def stale_temps(target: os.PathLike | str, older_than: float = STALE_AFTER_S) -> list[Path]:
    """The temporary files of interrupted saves of ``target``, oldest first."""
    target = Path(os.path.realpath(target))
    prefix = f".{target.name}"
    now = time.time()
    found = []
    try:
        entries = list(os.scandir(target.parent))
    except OSError:
        return []
    for entry in entries:
        name = entry.name
        if not (name.startswith(prefix) and _TOKEN.fullmatch(name[len(prefix):])):
            continue
        try:
            info = entry.stat(follow_symlinks=False)
        except OSError:
            continue
        if entry.is_file(follow_symlinks=False) and now - info.st_mtime >= older_than:
            found.append((info.st_mtime, Path(entry.path)))
    return [p for _, p in sorted(found)]


def remove_stale_temps(target: os.PathLike | str, older_than: float = STALE_AFTER_S) -> int:
    """Remove what :func:`stale_temps` finds; returns how many were removed (errors ignored)."""
    removed = 0
    for path in stale_temps(target, older_than):
        try:
            path.unlink()
            removed += 1
        except OSError:
            pass
    return removed
