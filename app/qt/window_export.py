"""The main window's export: the dialog, the output guard, and a background job that solves,
renders at full resolution and writes the warped photo or a composite, with a progress dialog.
The job is :func:`app.model.exporting.run_export`: the path ``rephoto warp`` / ``composite`` take."""
from __future__ import annotations

import os

from PySide6.QtCore import QObject, Qt
from PySide6.QtWidgets import QProgressDialog

from ..model.exporting import OutputRefused, guard_export, run_export
from .dialogs import ExportDialog
from .window_part import WindowPart
from .worker import Job

__all__ = ["ExportMenu"]


class ExportMenu(WindowPart):
    """Part of :class:`app.qt.main_window.MainWindow` (a mixin: it uses the window's model,
    options, preferences and job pool)."""

    # =================================================================== export
    def _export_default(self, suffix: str) -> str:
        base = os.path.splitext(os.path.basename(self.model.session.moving_path))[0]
        folder = str(self.settings.value("paths/export_folder", os.path.dirname(self.model.session.moving_path)))
        return os.path.join(folder, f"{base}{suffix}.png")

    def export_warped(self, choice=None) -> Job | None:
        return self._export(False, choice)

    def export_composite(self, choice=None) -> Job | None:
        return self._export(True, choice)

    def _export(self, composite_kind: bool, choice=None) -> Job | None:
        if not self.model.solvable:
            return None
        if choice is None:
            dlg = ExportDialog(self._export_default("_composite" if composite_kind else "_warped"), composite_kind,
                               self.options.opacity, self)
            if dlg.exec() != ExportDialog.DialogCode.Accepted:
                return None
            choice = dlg.choice()
        if not choice.path:
            return None
        session = self.model.session
        try:
            guard_export(choice.path, session, self.model.path, self.ask_overwrite)
        except OutputRefused as exc:
            if exc.message:
                self._export_failed(exc.message)
            return None
        self.settings.setValue("paths/export_folder", os.path.dirname(os.path.abspath(choice.path)))
        ref, mov = self.model.photos["reference"], self.model.photos["moving"]
        session_path = self.model.path

        def work(progress, cancelled):  # the core's export path, as `rephoto warp` / `composite`
            done = run_export(choice, session, session_path, ref.photo, mov.photo, progress, cancelled)
            return None if done is None else choice.path

        job = Job(work, "export")
        progress = QProgressDialog("Exporting at full resolution\u2026", "Cancel", 0, 1000, self)
        progress.setObjectName("export_progress")
        progress.setWindowTitle("Export")
        progress.setWindowModality(Qt.WindowModality.WindowModal)
        progress.setMinimumDuration(300)
        progress.setAutoClose(False)
        progress.setAutoReset(False)
        progress.setValue(0)
        relay = _JobRelay(self)
        relay.dialog = progress
        job.progressed.connect(relay.on_progress, Qt.ConnectionType.QueuedConnection)
        job.succeeded.connect(relay.on_success, Qt.ConnectionType.QueuedConnection)
        job.failed.connect(relay.on_failure, Qt.ConnectionType.QueuedConnection)
        job.finished.connect(relay.on_finished, Qt.ConnectionType.QueuedConnection)
        progress.canceled.connect(job.cancel)
        self.export_job, self.export_relay = job, relay
        self._start_job(job)
        return job

    def _export_done(self, path) -> None:
        if path:
            self.statusBar().showMessage(f"Exported {path}", 6000)

    def _export_failed(self, message: str) -> None:
        self.show_error("Export failed", f"The export did not complete:\n\n{message}\n\nThe session is unchanged.")


class _JobRelay(QObject):
    """GUI-thread receiver of an export job's signals (queued), driving its progress dialog."""

    def __init__(self, window):
        super().__init__(window)
        self.window = window
        self.dialog: QProgressDialog | None = None
        self.outcome = None

    def on_progress(self, fraction: float) -> None:
        if self.dialog is not None:
            self.dialog.setValue(int(fraction * 1000))

    def on_success(self, job, path) -> None:
        self.outcome = ("ok", path)
        self.window._export_done(path)

    def on_failure(self, job, message: str) -> None:
        self.outcome = ("error", message)
        self.window._export_failed(message)

    def on_finished(self) -> None:
        if self.outcome is None:
            self.outcome = ("cancelled", None)
        if self.dialog is not None:
            self.dialog.reset()
            self.dialog.close()
            self.dialog.deleteLater()
            self.dialog = None
        self.window._prune_jobs()
