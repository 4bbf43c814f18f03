"""Writing a file so that it is either complete or untouched (photos, sessions, meshes)."""
from __future__ import annotations

import errno
import os
import secrets
import stat
from collections.abc import Callable
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_write", "is_read_only", "same_file"]


def atomic_write(path: os.PathLike | str, write: Callable[[BinaryIO], object]) -> None:
    """Write a file so that it is either complete or untouched.

    ``write`` fills a temporary file in the same folder (opened ``w+b``); it is flushed,
    fsync'ed and renamed over ``path`` with :func:`os.replace`, which is atomic within one file
    system.  On any failure the temporary file is removed and ``path`` keeps its old content.
    An existing file's permissions are kept; a new one gets the usual ones (umask).

    Raises
    ------
    OSError, or whatever ``write`` raises.
    """
    target = Path(os.path.realpath(path))  # write through a symlink, do not replace it
    folder = target.parent
    if is_read_only(target):
        # os.replace would happily swap a read-only file; its owner marked it "keep".
        raise PermissionError(errno.EACCES, "the file is read-only", str(target))
    tmp = folder / f".{target.name}.{secrets.token_hex(4)}.tmp"
    # O_EXCL: never reuse someone else's file; mode 0o666 lets the umask decide, as for any
    # new file (tempfile would make it private).  Reopened by name because tifffile wants one.
    os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    try:
        with open(tmp, "r+b") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        try:
            os.chmod(tmp, stat.S_IMODE(os.stat(target).st_mode))
        except FileNotFoundError:
            pass
        os.replace(tmp, target)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    _fsync_folder(folder)
    from .tempfiles import remove_stale_temps

    remove_stale_temps(target)  # left by saves that were killed half-way


def is_read_only(path: os.PathLike | str) -> bool:
    """True when ``path`` exists and nobody may write it (no write bit; root included)."""
    try:
        return not os.stat(path).st_mode & 0o222
    except OSError:
        return False


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable (POSIX); not possible, and not needed, on Windows."""
    if os.name != "posix":
        return
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def same_file(a: Path, b: Path) -> bool:
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)  # hard links, case-insensitive file systems
    except OSError:
        return False
