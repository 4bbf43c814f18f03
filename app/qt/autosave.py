"""Autosave in the window: the recovery file written shortly after edits, and the restore offer.

The file logic (where, atomically, locks, crash vs. second instance) is :mod:`app.model.recovery`;
this is the Qt part: a timer fed by the model's session events, and the dialog at start.

Timing: the recovery file is written ``idle_s`` after the last edit, and during a long run of
edits at least every ``max_wait_s`` after the first unsaved one, so a crash loses at most
``max_wait_s`` of work (the kill test measures it).
"""
from __future__ import annotations

import logging
import os
import time

from PySide6.QtCore import QObject, QTimer
from PySide6.QtWidgets import QMessageBox

from ..model.recovery import Orphan, RecoveryStore

__all__ = ["Autosaver", "RecoveryWriter", "IDLE_S", "MAX_WAIT_S"]

_log = logging.getLogger(__name__)

#: write this long after edits stop (s); REPHOTO_AUTOSAVE_IDLE_S overrides it
IDLE_S = 1.0
#: and at the latest this long after the first unsaved edit (s)
MAX_WAIT_S = 1.5


def _env_seconds(name: str, default: float) -> float:
    try:
        return max(0.0, float(os.environ.get(name, default)))
    except ValueError:
        return default


class RecoveryWriter(QObject):
    """What the two windows' autosavers share: when to write, and a write that never breaks editing.

    A subclass says what its window's work is (:meth:`write_now`) and where its session lives
    (:meth:`session_path`); :meth:`_schedule` after each edit, :meth:`_forget` once nothing is left
    to recover.
    """

    def __init__(self, window, store: RecoveryStore | None = None):
        super().__init__(window)
        self.window = window
        self.store = store if store is not None else RecoveryStore()
        self.idle_s = _env_seconds("REPHOTO_AUTOSAVE_IDLE_S", IDLE_S)
        self.max_wait_s = _env_seconds("REPHOTO_AUTOSAVE_MAX_S", MAX_WAIT_S)
        self.writes = 0
        self.last_error: str | None = None
        self._first_unsaved: float | None = None
        self._keep = False  # set when the work must outlive this close (Ctrl+C in the terminal)
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self.write_now)

    def write_now(self, keep: bool = False) -> bool:
        raise NotImplementedError

    def session_path(self):
        raise NotImplementedError

    def _schedule(self) -> None:
        """An unsaved edit: write ``idle_s`` after it, or sooner if the first unsaved one is
        ``max_wait_s`` old."""
        now = time.monotonic()
        if self._first_unsaved is None:
            self._first_unsaved = now
        due = min(self.idle_s, self._first_unsaved + self.max_wait_s - now)
        self._timer.start(max(0, int(due * 1000)))

    def _forget(self) -> None:
        """Nothing to recover any more (saved, or undone back to the saved state)."""
        self._timer.stop()
        self._first_unsaved = None
        self.store.remove_recovery()

    def take_over(self, orphan: Orphan) -> None:
        """Hold a crashed instance's restored work: once written as ours, its files can go."""
        if self.write_now():
            if orphan.recovery != self.store.recovery_path:
                self.store.discard(orphan)
            else:
                try:
                    orphan.lock.unlink()
                except OSError:
                    pass
        edits = f"{orphan.edits} unsaved edit{'s' if orphan.edits != 1 else ''}"
        self.window.statusBar().showMessage(f"Restored {edits} of {orphan.name}", 8000)

    def _write(self, session, edits: int) -> bool:
        try:
            if self.store.recovery_path is None:
                self.store.attach(self.session_path())
            self.store.write(session, edits)
        except Exception as exc:  # never let autosave break editing; say it in the status bar
            self.last_error = str(exc)
            _log.warning("autosave failed: %s", exc)
            self.window.statusBar().showMessage(f"Autosave failed: {exc}", 8000)
            self._timer.start(int(max(self.idle_s, 1.0) * 1000) * 5)  # try again later
            return False
        self._first_unsaved = None
        self.writes += 1
        return True


class Autosaver(RecoveryWriter):
    """Keeps a recovery file of ``window``'s unsaved session and offers it back after a crash."""

    def __init__(self, window, store: RecoveryStore | None = None):
        super().__init__(window, store)
        self.model = window.model
        self._base_edits = 0  # edits restored from a recovery file
        self.model.events.session.connect(self._on_session)
        self.model.events.path.connect(self._on_path)
        self.model.events.dirty.connect(self._on_dirty)
        self._opening = False

    def session_path(self):
        return self.model.path

    # --- following the model -----------------------------------------------------------------
    def _on_path(self, path) -> None:
        if self._opening:
            return
        self.store.attach(path)

    def _on_session(self, session, phase) -> None:
        if session is None:
            self._forget()
            return
        if self.model.dirty:
            self._schedule()

    def _on_dirty(self, dirty: bool) -> None:
        if not dirty and not self._opening:  # saved (or back to the saved state): nothing to recover
            self._base_edits = 0
            self._forget()

    @property
    def edits(self) -> int:
        """Edits since the session was opened or saved (undo steps away from the saved state)."""
        stack = getattr(self.window, "undo_stack", None)
        if stack is None:
            return self._base_edits
        clean = stack.cleanIndex()
        return self._base_edits + (abs(stack.index() - clean) if clean >= 0 else stack.index())

    def write_now(self, keep: bool = False) -> bool:
        """Write the recovery file now (when there is unsaved work); True when written.

        ``keep``: the window is about to close without asking (interrupted): the file and the
        lock stay, so that the next start offers the work back.
        """
        self._timer.stop()
        self._keep = self._keep or keep
        session = self.model.session
        if session is None or not self.model.dirty:
            return False
        return self._write(session, self.edits)

    def close(self) -> None:
        """The window closes cleanly: recovery file and lock are removed (unless kept)."""
        self._timer.stop()
        if not self._keep:
            self.store.release()

    # --- after a crash -----------------------------------------------------------------------
    def ask_restore(self, orphan: Orphan) -> str:
        """'restore', 'discard' or 'later' (a dialog; tests answer it through its buttons)."""
        when = time.strftime("%H:%M:%S on %d %b %Y", time.localtime(orphan.saved_at))
        edits = f"{orphan.edits} edit{'s' if orphan.edits != 1 else ''}"
        box = QMessageBox(QMessageBox.Icon.Question, "Restore unsaved work?",
                          f"Rephoto did not close properly. Unsaved work on {orphan.name} was kept: "
                          f"{edits}, saved automatically at {when}.\n\nRestore it?", parent=self.window)
        box.setObjectName("restore_dialog")
        restore = box.addButton("Restore", QMessageBox.ButtonRole.AcceptRole)
        restore.setObjectName("restore_button")
        discard = box.addButton("Discard", QMessageBox.ButtonRole.DestructiveRole)
        discard.setObjectName("discard_button")
        later = box.addButton("Not Now", QMessageBox.ButtonRole.RejectRole)
        later.setObjectName("later_button")
        box.setDefaultButton(restore)
        box.exec()
        clicked = box.clickedButton()
        return "restore" if clicked is restore else "discard" if clicked is discard else "later"

    def offer_restore(self) -> bool:
        """At start: offer crashed work, newest first; True when some was restored.

        The main window takes one two-photo session; perspective work opens in windows of its
        own, so each of those is offered as well.
        """
        restored = main_taken = False
        for orphan in self.store.orphans():
            if main_taken and orphan.mode != "perspective":
                continue  # the main window holds restored work already: this one waits for a later start
            answer = self.ask_restore(orphan)
            if answer == "later":
                break
            if answer == "discard":
                self.store.discard(orphan)
                continue
            if self.restore(orphan):
                restored = True
                main_taken = main_taken or orphan.mode != "perspective"
        return restored

    def restore(self, orphan: Orphan) -> bool:
        try:
            session = self.store.read(orphan)
        except Exception as exc:
            self.window.show_error("Cannot restore", f"The recovered work could not be read:\n\n{exc}")
            self.store.discard(orphan)
            return False
        if getattr(session, "mode", "rephoto") == "perspective":
            from .perspective_autosave import restore

            return restore(self.window, orphan, session)
        self._opening = True
        try:
            self.window.start_session(session, orphan.session_path, saved=False)
        finally:
            self._opening = False
        self.store.attach(orphan.session_path)
        self._base_edits = orphan.edits
        self.take_over(orphan)
        return True

    def warn_if_open_elsewhere(self, path: str) -> None:
        pids = self.store.others_holding(path)
        if pids:
            self.window.statusBar().showMessage(
                f"{os.path.basename(path)} is also open in another Rephoto window (process {pids[0]}): "
                "saving in both would overwrite one another's work.", 15000)
