"""What the application remembers between runs (QSettings): window layout, folders, recent
sessions and the person's view preferences (:mod:`app.model.view_state` says which options)."""
from __future__ import annotations

import os

from PySide6.QtCore import QSettings

from ..model.model import ViewOptions
from ..model.view_state import read_preferences, write_preferences

__all__ = ["Preferences", "MAX_RECENT"]

MAX_RECENT = 10


class Preferences:
    """A thin, typed front of the window's QSettings."""

    def __init__(self, settings: QSettings):
        self.settings = settings

    # --- view preferences -------------------------------------------------------------------
    def view_options(self) -> dict:
        return read_preferences(self.settings.value)

    def save_view_options(self, options: ViewOptions) -> None:
        write_preferences(options, self.settings.setValue)

    # --- folders and recent sessions --------------------------------------------------------
    def last_folder(self) -> str:
        return str(self.settings.value("paths/last_folder", os.path.expanduser("~")))

    def remember_folder(self, path: str) -> None:
        self.settings.setValue("paths/last_folder", os.path.dirname(os.path.abspath(path)))

    def export_folder(self, fallback: str) -> str:
        return str(self.settings.value("paths/export_folder", fallback))

    def remember_export_folder(self, path: str) -> None:
        self.settings.setValue("paths/export_folder", os.path.dirname(os.path.abspath(path)))

    def recent_sessions(self) -> list[str]:
        v = self.settings.value("recent/sessions", [])
        items = [v] if isinstance(v, str) else list(v) if isinstance(v, (list, tuple)) else []
        return [p for p in items if isinstance(p, str)]

    def add_recent(self, path: str) -> None:
        path = os.path.abspath(path)
        items = [path] + [p for p in self.recent_sessions() if p != path]
        self.settings.setValue("recent/sessions", items[:MAX_RECENT])

    # --- window layout ----------------------------------------------------------------------
    def layout(self) -> tuple:
        """(geometry, state, splitter) as saved, each None when never saved."""
        s = self.settings
        return s.value("window/geometry"), s.value("window/state"), s.value("window/splitter")

    def save_layout(self, geometry, state, splitter) -> None:
        s = self.settings
        s.setValue("window/geometry", geometry)
        s.setValue("window/state", state)
        s.setValue("window/splitter", splitter)
        s.sync()
