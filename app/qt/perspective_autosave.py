"""Autosave for the perspective-correction windows: the same recovery files and locks as the main window.

Each :class:`~app.qt.perspective_window.PerspectiveWindow` gets its own
:class:`~app.model.recovery.RecoveryStore` (its own lock, its own recovery file: beside the
session, or in the app data folder when untitled), written ``idle_s`` after its edits stop and at
the latest ``max_wait_s`` after the first unsaved one, exactly as :mod:`app.qt.autosave` does for
the main window. The window's undo stack is the source of edits (every edit there is one
command); saving removes the file, a clean close removes file and lock.

After a crash, the main window's restore offer lists perspective work too (the recovery file
records the session's mode); :func:`restore` reopens it in a perspective window, unsaved.
"""
from __future__ import annotations

import logging
from dataclasses import replace

from ..model.recovery import Orphan, RecoveryStore
from .autosave import RecoveryWriter

__all__ = ["PerspectiveAutosaver", "install", "restore"]

_log = logging.getLogger(__name__)


class PerspectiveAutosaver(RecoveryWriter):
    """Keeps a recovery file of ``window``'s unsaved perspective correction."""

    def __init__(self, window, store: RecoveryStore | None = None):
        super().__init__(window, store)
        self.base_edits = 0  # edits restored from a recovery file
        self._saved_index = window.undo_stack.index()
        self.store.attach(window.path)
        window.undo_stack.indexChanged.connect(self._on_edit)
        window.saved.connect(self._on_saved)
        window.closed.connect(self._on_closed)

    # --- following the window ------------------------------------------------------------------
    def has_work(self) -> bool:
        """Unsaved work worth keeping: a changed session, or any constraint on an untitled one."""
        w = self.window
        return bool(w.dirty and (w.path or w.state.session.pairs))

    def _on_edit(self, *_) -> None:
        if self.has_work():
            self._schedule()
        else:  # undone back to the saved state
            self._forget()

    def session_path(self):
        return self.window.path

    def _on_saved(self, path: str) -> None:
        self.base_edits = 0
        self._saved_index = self.window.undo_stack.index()
        self.store.attach(path)  # a Save As moves the recovery file beside the new name
        self._forget()

    def _on_closed(self, *_) -> None:
        self._timer.stop()
        if not self._keep:
            self.store.release()

    @property
    def edits(self) -> int:
        """Edits since the correction was opened or saved (undo steps away from that state)."""
        return self.base_edits + abs(self.window.undo_stack.index() - self._saved_index)

    def write_now(self, keep: bool = False) -> bool:
        """Write the recovery file now (when there is unsaved work); True when written."""
        self._timer.stop()
        self._keep = self._keep or keep
        if not self.has_work():
            return False
        w = self.window
        view = dict(w.state.session.view)
        view["perspective_method"] = w.method  # what saving records, so that a restore shows the same
        session = replace(w.state.session, view=view)
        return self._write(session, self.edits)


def install(window) -> PerspectiveAutosaver:
    """Give ``window`` its autosave (``window.autosave``)."""
    window.autosave = PerspectiveAutosaver(window)
    return window.autosave


def restore(main, orphan: Orphan, session) -> bool:
    """Reopen crashed perspective work in a perspective window, unsaved; True when it opened."""
    from .perspective_entry import open_window

    win = open_window(main, session, orphan.session_path)
    win.saved_state = None  # the work is not in the session file: closing asks, Save writes it
    win._update_title()
    win.autosave.base_edits = orphan.edits
    win.autosave.take_over(orphan)
    return True
