"""The perspective window's files: its questions to the person (tests replace them), save, the
export of the corrected photo at full resolution (a background job through the one output
guard), and the way to the other sessions."""
from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFileDialog, QMessageBox

from asapcore.io.export import write_warped
from asapcore.perspective import correct as P

from ..model import core
from ..model.perspective_state import PerspectiveState
from . import filedialogs
from .window_part import WindowPart
from .worker import Job

__all__ = ["PerspectiveFiles", "default_export_path"]


def default_export_path(session) -> str:
    p = Path(session.moving_path)
    return str(p.with_name(p.stem + "-corrected.png"))


class PerspectiveFiles(WindowPart):
    """Part of :class:`app.qt.perspective_window.PerspectiveWindow` (a mixin)."""

    state: PerspectiveState
    path: str | None  #: the session file, None until saved
    saved_state: PerspectiveState | None  #: the state last written there (None: never saved)

    # =================================================================== files
    def show_error(self, title: str, text: str) -> None:
        """A plain-words error dialog (tests replace it to collect the messages)."""
        self.errors_shown.append((title, text))
        QMessageBox.warning(self, title, text)

    def ask_path(self, kind: str, caption: str, start: str = "", flt: str = "") -> str:
        """A file dialog ('open' or 'save'); '' when cancelled (tests replace it)."""
        if kind == "save":
            path, _ = QFileDialog.getSaveFileName(self, caption, start, flt)
        else:
            path, _ = QFileDialog.getOpenFileName(self, caption, start, flt)
        return path

    def ask_unsaved(self) -> str:
        box = QMessageBox(QMessageBox.Icon.Question, "Unsaved changes",
                          "Save the changes to this perspective correction before closing it?", parent=self)
        box.setStandardButtons(QMessageBox.StandardButton.Save | QMessageBox.StandardButton.Discard
                               | QMessageBox.StandardButton.Cancel)
        answer = box.exec()
        return {QMessageBox.StandardButton.Save: "save", QMessageBox.StandardButton.Discard: "discard"}.get(
            QMessageBox.StandardButton(answer), "cancel")

    def _protected(self) -> tuple:
        return (str(self.state.session.moving_path),)

    def save(self) -> bool:
        if not self.path:
            return self.save_as()
        return self._save_to(self.path)

    def save_as(self) -> bool:
        start = str(Path(self.state.session.moving_path).with_suffix("")) + "-perspective.rephoto.json"
        path = self.ask_path("save", "Save perspective correction", start, "Rephoto sessions (*.rephoto.json *.rephoto *.json)")
        return bool(path) and self._save_to(path)

    def _save_to(self, path: str) -> bool:
        if os.path.realpath(path) in {os.path.realpath(p) for p in self._protected()}:
            self.show_error("Cannot save", "That is the photo itself: choose another name for the session.")
            return False
        session = self.state.session
        view = dict(session.view)
        view["perspective_method"] = self.method
        session = replace(session, view=view)
        try:
            core.save_session(session, path)
        except (core.SessionError, OSError) as exc:
            self.show_error("Cannot save", str(exc))
            return False
        self.state = PerspectiveState(session, self.state.suggestions)
        self.path = path
        self.saved_state = self.state
        self._update_title()
        self.statusBar().showMessage(f"Saved {path}", 6000)
        self.saved.emit(path)  # the window's autosave: the recovery file goes
        main = self.parent_main
        if main is not None and hasattr(main, "add_recent"):
            main.add_recent(os.path.abspath(path))  # the welcome page lists it with the others
        return True

    def maybe_save(self) -> bool:
        if not self.dirty or not self.state.session.pairs:
            return True
        answer = self.ask_unsaved()
        if answer == "save":
            return self.save()
        return answer == "discard"

    def export(self, path: str | None = None) -> Job | None:
        """Render the correction at full resolution with its framing and write it (a background job)."""
        if self.photo is None:
            return None
        if path is None:
            path = self.ask_path("save", "Export corrected photo", default_export_path(self.state.session),
                                 filedialogs.IMAGE_FILTER)
        if not path:
            return None
        from asapcore.io.outputs import OutputError, check_output

        try:  # the shared output guard; the file dialog has already asked about replacing a file
            check_output(path, overwrite=True, protected=(*self._protected(), self.path), kinds="image")
        except OutputError as exc:
            self.show_error("Export refused", f"{exc}.")
            return None
        session = self.state.session
        photo = self.photo
        method = self.method
        session_path = self.path

        def work(progress, cancelled):
            transform, warper = P.solve_session(session, method=method)
            grid = warper.grid if warper is not None else None
            result = P.correct(photo.pixels, transform, session.framing, grid=grid, progress=lambda f: progress(0.9 * f))
            # the core's one export path (as `rephoto warp` of this session); the guard again just before
            write_warped(path, result.image, result.mask, photo, transparent=True, overwrite=True,
                         protected=(session.moving_path, session_path))
            progress(1.0)
            return path

        job = Job(work, "export")
        job.progressed.connect(self._on_export_progress, Qt.ConnectionType.QueuedConnection)
        self._start_job(job)
        self.statusBar().showMessage(f"Exporting {os.path.basename(path)}\u2026")
        return job

    def new_correction(self) -> None:
        from .perspective_entry import new_perspective

        new_perspective(self.parent_main, self)

    def open_dialog(self) -> None:
        from .perspective_entry import open_any

        path = self.ask_path("open", "Open session", "", "Rephoto sessions (*.rephoto.json *.rephoto *.json)")
        if path:
            open_any(self.parent_main, path, self)
