"""The open document, Qt-free: a session file's life (new, open, save, relink, close) and the
loading of its photos and their detected segments.

The window asks the person (file dialogs, questions) and shows messages; everything else about a
document is here.  Background work goes through the ``run`` callable the Qt layer gives
(``run(fn, name, tag, on_ok, on_fail)``, with ``fn(progress, cancelled)`` run on a thread and the
callbacks called back on the GUI thread), so this module never imports Qt.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from . import core, edits
from .events import EmitterGroup
from .model import SessionModel
from .photos import detect_segments, load_photo

__all__ = ["Document", "SIDES", "photo_path", "side_label"]

SIDES = ("reference", "moving")
Run = Callable[[Callable, str, Any, Callable[[Any, Any], None], Callable[[Any, str], None] | None], Any]


def photo_path(session, side: str) -> str:
    """The path of photo ``side`` ("reference" or "moving") of ``session``."""
    return str(session.reference_path if side == "reference" else session.moving_path)


def side_label(side: str) -> str:
    return "reference (vintage)" if side == "reference" else "moving (modern)"


class Document:
    """The session being worked on, its file and its photos.

    Parameters
    ----------
    model : the SessionModel the views draw.
    run : starts background work (see the module's docstring).

    Events
    ------
    photo_failed(side, message) : a photo could not be read (the pairs are kept).
    saved(path) : the session was written to ``path``.
    photo_resized(side, old_size, new_size) : a photo replaced one of another size (width, height);
        sent before the new photo is shown.
    """

    def __init__(self, model: SessionModel, run: Run):
        self.model = model
        self._run = run
        self.events: Any = EmitterGroup("photo_failed", "saved", "photo_resized")
        self.closing = False
        self._loading: dict[str, str] = {}  # side -> path of a photo being read
        self._detected: dict[str, np.ndarray | None] = {"reference": None, "moving": None}
        model.events.session.connect(self._on_session)

    # --- opening and closing ---------------------------------------------------------------
    @staticmethod
    def read(path: str):
        """The session in file ``path`` (raises the core's SessionError, OSError or ValueError)."""
        return core.load_session(path)

    @staticmethod
    def new_session(reference: str, moving: str):
        return core.Session.new(os.path.abspath(reference), os.path.abspath(moving))

    def start(self, session, path: str | None, saved: bool | None = None) -> dict:
        """Work on ``session`` from now on; its photos start loading.  Returns the photos that are
        not where the session says (``{side: path}``), for the window to offer a relink."""
        self._loading = {}
        self._detected = {"reference": None, "moving": None}
        self.model.photos = {"reference": None, "moving": None}
        for side in SIDES:
            self.model.set_photo(side, None)
        self.model.open(session, path, saved)
        missing = dict(getattr(session, "missing", {}))
        for side in SIDES:
            if side not in missing:
                self.load_photo(side, photo_path(session, side))
        return missing

    def close(self) -> None:
        self.model.close()

    def save(self, path: str, view: dict) -> None:
        """Write the session with ``view`` (what the views show) to ``path``; raises on failure and
        then nothing changes."""
        core.save_session(replace(self.model.session, view=view), path)
        self.model.mark_saved(os.path.abspath(path))
        self.events.saved.emit(path)

    def relinked(self, side: str, path: str):
        """The session with photo ``side`` at ``path`` (the caller commits it as an edit)."""
        return edits.relink(self.model.session, side, path)

    # --- photos ----------------------------------------------------------------------------
    def detected(self, side: str) -> np.ndarray | None:
        """Segments found in photo ``side`` ((n, 4) x0, y0, x1, y1), or None while unknown."""
        return self._detected.get(side)

    def loading(self) -> dict[str, str]:
        """The photos being read: ``{side: path}`` (empty when none)."""
        return dict(self._loading)

    def load_photo(self, side: str, path: str) -> None:
        path = str(path)
        if self._loading.get(side) == path:
            return  # already on its way
        self._loading[side] = path
        self._run(lambda progress, cancelled: load_photo(path), f"load-{side}", (side, path),
                  self._photo_loaded, self._photo_failed)

    def _on_session(self, session, phase) -> None:
        """A relink (or its undo) changes a photo's path: read the new one."""
        if session is None:
            return
        for side in SIDES:
            photo = self.model.photos.get(side)
            path = photo_path(session, side)
            if photo is not None and os.path.abspath(photo.path) != os.path.abspath(path):
                self.load_photo(side, path)

    def _photo_loaded(self, tag, photo) -> None:
        side, path = tag
        session = self.model.session
        if session is None or self.closing or os.path.abspath(photo_path(session, side)) != os.path.abspath(photo.path):
            if self._loading.get(side) == path:
                del self._loading[side]
            return  # closed, or a newer photo was asked for meanwhile
        old = self.model.photos.get(side)
        if old is not None and (old.width, old.height) != (photo.width, photo.height):
            # a replaced photo of another size: the window may rescale the pairs (one edit) before
            # the photo is shown and solved; the photo still counts as loading, so that edit does
            # not read it again
            self.events.photo_resized.emit(side, (old.width, old.height), (photo.width, photo.height))
        if self._loading.get(side) == path:
            del self._loading[side]
        if self.model.session is None or self.closing:
            return
        self._detected[side] = None
        self.model.set_photo(side, photo)
        self._run(lambda progress, cancelled, d=photo.display: detect_segments(d, cancelled=cancelled),
                  f"lines-{side}", (side, photo.path), self._lines_detected, None)

    def _lines_detected(self, tag, segments) -> None:
        side, path = tag
        photo = self.model.photos.get(side)
        if photo is not None and photo.path == path:
            self._detected[side] = segments

    def _photo_failed(self, tag, message: str) -> None:
        side, path = tag
        if self._loading.get(side) == path:
            del self._loading[side]
        if not self.closing and self.model.session is not None:
            self.events.photo_failed.emit(side, message)
