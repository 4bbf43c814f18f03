"""Recovery files and locks for autosave (Qt-free): what survives a crash, a kill or a power cut.

Each running window holds one *lock* in the app data folder (``locks/<instance>.lock``): its
process id, the process's start time, the session it works on and where its recovery file is.
The *recovery file* holds the unsaved session, written atomically (complete or not at all):

- beside the session, as ``.<name>.recovery.json`` (never the session's own name), or in
  the app data folder's ``recovery/`` when the session is untitled or its folder is read-only;
- removed when the work is saved or the window closes cleanly, together with the lock.

At start, a lock whose process is gone means a crash: its recovery file can be offered back.
A lock whose process is alive is another instance's, and is left alone (crash vs. second
instance is told apart by the process id *and* its start time, so a reused id is not mistaken
for the crashed one).
"""
from __future__ import annotations

import hashlib
import json
import os
import secrets
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from asapcore.io import session as sessions
from asapcore.io.photos import atomic_write
from asapcore.io.tempfiles import remove_stale_temps

__all__ = ["app_data_folder", "process_start", "alive", "Orphan", "RecoveryStore", "RECOVERY_FORMAT"]

RECOVERY_FORMAT = "rephoto-recovery"
RECOVERY_SUFFIX = ".recovery.json"


def app_data_folder() -> Path:
    """Rephoto's per-user data folder (``REPHOTO_DATA_DIR`` overrides it, for tests and kiosks).

    One ``Rephoto`` level: Qt's AppDataLocation with organisation and application both named
    Rephoto gave ``.../Rephoto/Rephoto``.
    """
    override = os.environ.get("REPHOTO_DATA_DIR")
    if override:
        return Path(override)
    if sys.platform == "win32":
        base = Path(os.environ.get("APPDATA") or Path.home() / "AppData" / "Roaming")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return base / "Rephoto"


def process_start(pid: int) -> str | None:
    """An identifier of when process ``pid`` started (Linux: /proc start ticks), or None."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as f:
            text = f.read().decode("ascii", "replace")
        return text.rsplit(")", 1)[1].split()[19]  # field 22, counted after the command name
    except (OSError, IndexError):
        return None


def alive(pid: object, start: object = None) -> bool:
    """True when process ``pid`` runs and (when known) started at ``start``.

    Both come from lock files (JSON): a ``pid`` that is not a positive int is no process.
    """
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # someone else's process: it exists
    except OSError:
        return False
    if start is not None:
        now = process_start(pid)
        if now is not None and now != start:
            return False  # the id was reused by a later process
    return True


@dataclass(frozen=True)
class Orphan:
    """Work left by a window that did not close: what the restore offer shows."""

    lock: Path
    recovery: Path
    session_path: str | None  # the session file it belongs to, None for untitled work
    saved_at: float  # when the recovery file was written (epoch seconds)
    edits: int  # edits since the session was last saved or opened
    mode: str = "rephoto"  # the session's mode: "perspective" work reopens in a perspective window

    @property
    def name(self) -> str:
        if self.session_path:
            return os.path.basename(self.session_path)
        return "an untitled perspective correction" if self.mode == "perspective" else "an untitled session"


def _read_json(path: Path):
    try:
        with open(path, "rb") as f:
            return json.loads(f.read().decode("utf-8"))
    except (OSError, ValueError):
        return None


def _write_json(path: Path, data: dict) -> None:
    text = json.dumps(data, ensure_ascii=False, allow_nan=False).encode("utf-8")
    atomic_write(path, lambda f: f.write(text))


class RecoveryStore:
    """The recovery file and lock of one window (one instance of the app).

    Parameters
    ----------
    folder : the app data folder (default :func:`app_data_folder`).
    """

    def __init__(self, folder: os.PathLike | str | None = None):
        self.folder = Path(folder) if folder is not None else app_data_folder()
        self.instance = f"{os.getpid()}-{secrets.token_hex(4)}"
        self.lock_path = self.folder / "locks" / f"{self.instance}.lock"
        self.session_path: str | None = None
        self.recovery_path: Path | None = None

    # --- where -----------------------------------------------------------------------------
    def recovery_path_for(self, session_path: str | None) -> Path:
        """Beside the session when its folder is writable, else in the data folder."""
        if session_path:
            target = Path(os.path.abspath(session_path))
            beside = target.parent / f".{target.name}{RECOVERY_SUFFIX}"
            if os.access(target.parent, os.W_OK) and beside != target:
                return beside
            digest = hashlib.sha256(str(target).encode("utf-8", "surrogatepass")).hexdigest()[:16]
            return self.folder / "recovery" / f"{target.stem}-{digest}{RECOVERY_SUFFIX}"
        return self.folder / "recovery" / f"untitled-{self.instance}{RECOVERY_SUFFIX}"

    def _write_lock(self) -> None:
        self.lock_path.parent.mkdir(parents=True, exist_ok=True)
        _write_json(self.lock_path, {
            "pid": os.getpid(),
            "start": process_start(os.getpid()),
            "host": socket.gethostname(),
            "session": self.session_path,
            "recovery": str(self.recovery_path) if self.recovery_path else None,
            "since": time.time(),
        })

    def attach(self, session_path: str | None) -> Path:
        """Work on ``session_path`` (None: untitled) from now on; the old recovery file goes.

        Returns the recovery file's path from now on.
        """
        session_path = os.path.abspath(session_path) if session_path else None
        new = self.recovery_path_for(session_path)
        if session_path and self.others_holding(session_path):
            # a second instance on the same session: never share (or fight over) one file
            new = self.folder / "recovery" / f"{Path(session_path).stem}-{self.instance}{RECOVERY_SUFFIX}"
        if self.recovery_path is not None and self.recovery_path != new:
            self.remove_recovery()
        self.session_path = session_path
        self.recovery_path = new
        self._write_lock()
        return new

    # --- writing -----------------------------------------------------------------------------
    def write(self, session: sessions.Session, edits: int) -> Path:
        """Write ``session`` to the recovery file atomically; returns its path."""
        path = self.recovery_path if self.recovery_path is not None else self.attach(None)
        if self.session_path and path == Path(self.session_path):
            raise RuntimeError("a recovery file must never replace the session")  # guarded twice
        path.parent.mkdir(parents=True, exist_ok=True)
        folder = os.path.dirname(self.session_path) if self.session_path else str(path.parent)
        _write_json(path, {
            "format": RECOVERY_FORMAT,
            "version": 1,
            "saved_at": time.time(),
            "edits": int(edits),
            "session_path": self.session_path,
            "mode": getattr(session, "mode", "rephoto"),
            "folder": folder,
            "session": sessions.to_dict(session, folder),
        })
        if not self.lock_path.exists():
            self._write_lock()
        return path

    def remove_recovery(self) -> None:
        """The work is safe (saved, or thrown away on purpose): the recovery file goes."""
        if self.recovery_path is not None:
            try:
                self.recovery_path.unlink()
            except OSError:
                pass

    def release(self) -> None:
        """A clean close: recovery file and lock removed."""
        self.remove_recovery()
        try:
            self.lock_path.unlink()
        except OSError:
            pass

    # --- after a crash ---------------------------------------------------------------------
    def orphans(self) -> list[Orphan]:
        """Recoverable work of windows that did not close (their process is gone), newest first.

        Locks of dead processes without a recovery file are removed on the way.
        """
        out = []
        for lock in sorted((self.folder / "locks").glob("*.lock")):
            if lock == self.lock_path:
                continue
            info = _read_json(lock)
            if not isinstance(info, dict):
                continue
            same_host = info.get("host") in (None, socket.gethostname())
            if same_host and alive(info.get("pid"), info.get("start")):
                continue  # another instance, still working
            if not same_host:
                continue  # cannot tell on a shared folder: leave it
            recovery = Path(info["recovery"]) if isinstance(info.get("recovery"), str) else None
            data = None
            if recovery is not None:  # its owner is gone: a temporary file of it is a killed write
                remove_stale_temps(recovery, older_than=0)
                data = _read_json(recovery)
            if recovery is None or not (isinstance(data, dict) and data.get("format") == RECOVERY_FORMAT):
                try:
                    lock.unlink()
                except OSError:
                    pass
                continue
            mode = "perspective" if data.get("mode") == "perspective" else "rephoto"
            out.append(Orphan(lock, recovery, data.get("session_path"), float(data.get("saved_at", 0.0)),
                              int(data.get("edits", 0)), mode))
        return sorted(out, key=lambda o: -o.saved_at)

    def others_holding(self, session_path: str) -> list[int]:
        """Process ids of other running instances that have ``session_path`` open."""
        target = os.path.abspath(session_path)
        pids = []
        for lock in (self.folder / "locks").glob("*.lock"):
            if lock == self.lock_path:
                continue
            info = _read_json(lock)
            if isinstance(info, dict) and info.get("session") == target and alive(info.get("pid"), info.get("start")):
                pids.append(info["pid"])
        return pids

    @staticmethod
    def read(orphan: Orphan) -> sessions.Session:
        """The Session an orphan recovery file holds.

        Raises
        ------
        SessionError : the file is damaged (it is then not offered again: see :meth:`discard`).
        """
        data = _read_json(orphan.recovery)
        if not (isinstance(data, dict) and data.get("format") == RECOVERY_FORMAT):
            raise sessions.SessionError(f"The recovery file {orphan.recovery} cannot be read.")
        return sessions.from_dict(data.get("session"), data.get("folder") or orphan.recovery.parent)

    @staticmethod
    def discard(orphan: Orphan) -> None:
        """Forget an orphan: its recovery file and its lock are removed."""
        for path in (orphan.recovery, orphan.lock):
            try:
                path.unlink()
            except OSError:
                pass
