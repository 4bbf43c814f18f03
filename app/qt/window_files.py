"""The main window's File menu and its questions to the person: new, open, demo, recent, save,
relink, close.  The document (:mod:`app.model.document`) does the work; this part asks (file
dialogs, yes/no questions, which tests and scripted runs replace) and says what happened."""
from __future__ import annotations

import os
from pathlib import Path

from PySide6.QtWidgets import QMessageBox

from ..assets import demo_session
from ..model import core
from ..model.document import SIDES, side_label
from ..model.model import ViewOptions
from ..model.rescale import rescaled, same_picture_resized
from ..model.view_state import session_options, session_view
from . import perspective_entry
from .dialogs import PHOTO_FILTER, PHOTO_SUFFIXES, SESSION_FILTER, NewSessionDialog
from .filedialogs import get_path
from .window_part import WindowPart

__all__ = ["FileMenu", "demo_session_path"]


def demo_session_path() -> Path:
    return demo_session()


class FileMenu(WindowPart):
    """Part of :class:`app.qt.main_window.MainWindow` (a mixin: it uses the window's model,
    document, preferences, views and undo stack)."""

    _split_set: bool  # the views' splitter was placed (restored, or halved at the first session)

    def last_folder(self) -> str:
        return self.prefs.last_folder()

    def remember_folder(self, path: str) -> None:
        self.prefs.remember_folder(path)

    def recent_sessions(self) -> list[str]:
        return self.prefs.recent_sessions()

    def add_recent(self, path: str) -> None:
        self.prefs.add_recent(path)
        self._refresh_recent()

    def _refresh_recent(self) -> None:
        items = [p for p in self.prefs.recent_sessions() if os.path.exists(p)]
        self.recent_menu.clear()
        for p in items:
            a = self.recent_menu.addAction(os.path.basename(p))
            a.setToolTip(p)
            a.triggered.connect(lambda checked=False, path=p: self.open_session(path))
        self.recent_menu.setEnabled(bool(items))
        self.welcome.set_recent(items)
        self.welcome.set_demo_available(demo_session_path().exists())
        self.act_demo.setEnabled(demo_session_path().exists())

    # =================================================================== questions to the person
    def show_error(self, title: str, text: str) -> None:
        """A plain-words error dialog (tests replace it to collect the messages)."""
        self.errors_shown.append((title, text))
        QMessageBox.warning(self, title, text)

    def ask_unsaved(self) -> str:
        """'save', 'discard' or 'cancel' (tests replace it)."""
        name = os.path.basename(self.model.path) if self.model.path else "this new session"
        box = QMessageBox(QMessageBox.Icon.Question, "Unsaved changes",
                          f"Save the changes to {name} before closing it?", parent=self)
        box.setStandardButtons(QMessageBox.StandardButton.Save | QMessageBox.StandardButton.Discard
                               | QMessageBox.StandardButton.Cancel)
        box.setDefaultButton(QMessageBox.StandardButton.Save)
        answer = box.exec()
        return {QMessageBox.StandardButton.Save: "save", QMessageBox.StandardButton.Discard: "discard"}.get(
            QMessageBox.StandardButton(answer), "cancel")

    def ask_path(self, kind: str, caption: str, start: str = "", flt: str = "") -> str:
        """A file dialog: kind 'open' or 'save'; '' when cancelled (tests replace it)."""
        return get_path(self, kind, caption, start or self.last_folder(), flt)

    def ask_overwrite(self, path: str) -> bool:
        """Yes/no: replace an existing file? (scripted runs and tests replace it)."""
        return self._yes("Replace the file?", f"{path} exists. Replace it?", QMessageBox.StandardButton.No)

    def ask_locate(self, side: str, text: str) -> bool:
        """Yes/no: locate a missing photo now? (tests replace it)."""
        return self._yes("Photo not found", text)

    def _yes(self, title: str, text: str, default=QMessageBox.StandardButton.NoButton) -> bool:
        buttons = QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No
        return QMessageBox.question(self, title, text, buttons, default) == QMessageBox.StandardButton.Yes

    def maybe_save(self) -> bool:
        """Before the session is closed: True to go on, False to stay (the user cancelled)."""
        if not self.model.dirty:
            return True
        answer = self.ask_unsaved()
        return self.save() if answer == "save" else answer == "discard"

    # =================================================================== files
    def _photo_failed(self, side: str, message: str) -> None:
        self.show_error("Photo not available",
                        f"The {side_label(side)} photo could not be opened:\n\n{message}\n\n"
                        f"Use File \u2192 Relink {side.capitalize()} Photo to point the session at it. "
                        "Your line pairs are kept.")

    def relink(self, side: str, path: str | None = None) -> None:
        if self.model.session is None:
            return
        path = path or self.ask_path("open", f"Locate the {side} photo", flt=PHOTO_FILTER)
        if not path:
            return
        self.remember_folder(path)
        self._relinked_side = side  # the photo read next for this side was the person's choice
        self.commit(self.model.session, self.document.relinked(side, path), f"Relink {side} photo")
        if self.model.photos.get(side) is None:  # otherwise the session change reloads it
            self.document.load_photo(side, os.path.abspath(path))

    _relinked_side: str | None = None

    def ask_rescale(self, side: str, old_size: tuple[int, int], new_size: tuple[int, int]) -> bool:
        """Yes/no: move the pairs with a photo replaced by the same picture at another size? (tests
        replace it)."""
        return self._yes("Photo of another size",
                         f"The new {side_label(side)} photo is {new_size[0]} x {new_size[1]} pixels, the one it "
                         f"replaces {old_size[0]} x {old_size[1]}: the same picture at another size?\n\n"
                         f"Yes moves the line pairs and points with it (one step, Edit \u2192 Undo takes it "
                         f"back); No keeps their pixel positions.", QMessageBox.StandardButton.Yes)

    def _photo_resized(self, side: str, old_size: tuple[int, int], new_size: tuple[int, int]) -> None:
        """A photo the person chose replaced one of another size: offer to move the pairs with it
        (undo and redo of the relink change the size too, and leave the pairs as the steps had them)."""
        chosen, self._relinked_side = self._relinked_side == side, None
        session = self.model.session
        if not chosen or session is None or not session.pairs:
            return
        if not same_picture_resized(old_size, new_size):
            self.statusBar().showMessage(
                f"The new {side} photo ({new_size[0]} x {new_size[1]}) is not the old one "
                f"({old_size[0]} x {old_size[1]}) resized: the pairs keep their pixel positions.", 10000)
            return
        if self.ask_rescale(side, old_size, new_size):
            self.commit(session, rescaled(session, side, old_size, new_size), f"Scale the pairs to the new {side} photo")

    def _photos_dropped(self, paths: list, side: str | None = None) -> None:
        photos = [p for p in paths if p.lower().endswith(PHOTO_SUFFIXES)]
        sessions = [p for p in paths if p.endswith(".json")]
        if sessions and not photos:
            self.open_session(sessions[0])
        elif photos and (self.model.session is None or side is None):
            self.new_session(photos[0], photos[1] if len(photos) > 1 else "")
        elif photos and side is not None:
            self.relink(side, photos[0])

    def new_session(self, reference: str = "", moving: str = "") -> bool:
        if not self.maybe_save():
            return False
        if not (reference and moving and os.path.isfile(reference) and os.path.isfile(moving)):
            dlg = NewSessionDialog(self.last_folder, reference or "", moving or "", self)
            if dlg.exec() != NewSessionDialog.DialogCode.Accepted:
                return False
            reference, moving = dlg.paths()
        self.remember_folder(moving)
        self.start_session(self.document.new_session(reference, moving), None)
        return True

    def open_session_dialog(self) -> None:
        path = self.ask_path("open", "Open session", flt=SESSION_FILTER)
        if path:
            self.open_session(path)

    def open_demo(self) -> None:
        p = demo_session_path()
        if not p.exists():
            self.show_error("Demo not installed", f"The demo session {p} is not there.")
            return
        self.open_session(str(p), as_template=True)

    def open_session(self, path: str, as_template: bool = False) -> bool:
        """Open a session file; ``as_template`` opens it untitled (Save asks where), as for the demo."""
        if not self.maybe_save():
            return False
        try:
            session = self.document.read(path)
        except (core.SessionError, OSError, ValueError) as exc:
            self.show_error("Cannot open the session", f"{path} could not be opened:\n\n{exc}")
            return False
        if perspective_entry.route(self, session, path, as_template):  # one photo: its own window
            if not as_template:
                self.add_recent(path)
            return True
        if as_template:
            self.start_session(session, None, saved=True)
            return True
        self.remember_folder(path)
        self.add_recent(path)
        self.start_session(session, os.path.abspath(path))
        self.autosave.warn_if_open_elsewhere(path)
        return True

    def start_session(self, session, path: str | None, saved: bool | None = None) -> None:
        self.live.new_generation()
        self.options.new_kind = ViewOptions.DEFAULTS["new_kind"]  # every session starts with flexible lines
        for name, value in session_options(session.view).items():  # the session's own comparison
            setattr(self.options, name, value)
        self.undo_stack.clear()
        missing = self.document.start(session, path, saved)
        self.stack.setCurrentWidget(self.splitter)
        if not self._split_set:  # both photos get the same width at first (the moving view had a third)
            self._split_set = True
            total = sum(self.splitter.sizes()) or self.splitter.width()
            self.splitter.setSizes([total // 2, total - total // 2])
        for warning in getattr(session, "warnings", ()):
            self.statusBar().showMessage(str(warning), 10000)
        for side in SIDES:
            if side in missing and self.ask_locate(side, (
                    f"The {side_label(side)} photo of this session is not at\n{missing[side]}\n\n"
                    "Would you like to locate it? Your line pairs are kept either way; you can also "
                    f"do it later with File \u2192 Relink {side.capitalize()} Photo.")):
                self.relink(side)

    def _view_state(self) -> dict:
        places = {}
        for side, v in self.views.items():
            c = v.centre_scene()
            places[side] = (v.zoom(), (c.x(), c.y()))
        return session_view(self.options, places)

    def save(self) -> bool:
        if self.model.session is None:
            return False
        return self._save_to(self.model.path) if self.model.path else self.save_as()

    def save_as(self) -> bool:
        if self.model.session is None:
            return False
        start = self.model.path or os.path.join(self.last_folder(), "untitled.rephoto.json")
        path = self.ask_path("save", "Save session as", start, SESSION_FILTER)
        if not path:
            return False
        return self._save_to(path if path.endswith(".json") else path + ".rephoto.json")

    def _save_to(self, path: str) -> bool:
        try:
            self.document.save(path, self._view_state())
        except (core.SessionError, OSError, ValueError, TypeError) as exc:
            self.show_error("Cannot save", f"The session could not be written to {path}:\n\n{exc}\n\n"
                                           "Nothing was lost: the session is still open. Try another folder.")
            return False
        self.undo_stack.setClean()
        self.remember_folder(path)
        self.add_recent(path)
        self.statusBar().showMessage(f"Saved {path}", 4000)
        return True

    def close_session(self) -> bool:
        if not self.maybe_save():
            return False
        self.live.new_generation()
        self.undo_stack.clear()
        self.document.close()
        self._show_welcome()
        return True
