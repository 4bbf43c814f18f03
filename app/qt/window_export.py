"""The main window's export: the dialog, the output guard, and a background job that solves,
renders at full resolution and writes the warped photo or a composite, with a progress dialog."""
from __future__ import annotations

import os

import numpy as np
from PySide6.QtCore import QObject, Qt
from PySide6.QtWidgets import QProgressDialog

from ..model import core
from ..model.composites import composite
from ..model.exporting import OutputRefused, check_warp, guard_export
from ..model.solving import Solver, SolveRequest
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
        if not self.model.ready:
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

        def work(progress, cancelled):
            request = SolveRequest(0, 0, session, (mov.width, mov.height), (ref.width, ref.height), None)
            solved = Solver().run(request)
            if not solved.ok:
                raise RuntimeError(f"the warp cannot be solved: {solved.error}")
            progress(0.02)
            pixels = mov.photo.pixels
            image, mask = core.render(pixels, solved.warp, (ref.height, ref.width), quality="exact",
                                      interpolation=choice.interpolation,
                                      progress=lambda f: progress(0.02 + 0.9 * f), cancel=cancelled)
            if image is None or cancelled():
                return None
            check_warp(solved.warp, mask)
            photo = mov.photo
            if choice.what == "warped":
                out = image
                if choice.transparent:
                    out = _with_alpha(image, mask)
                icc, exif = photo.icc_profile, photo.exif
            else:
                out = composite(choice.what, ref.photo.pixels, image, mask, opacity=choice.opacity)
                icc, exif = ref.photo.icc_profile, ref.photo.exif
            if choice.path.lower().endswith((".jpg", ".jpeg")):
                out = core.photo_io.to_uint8(out[:, :, :3] if out.ndim == 3 else out)
            progress(0.95)
            core.write_image(choice.path, out, quality=choice.quality, icc_profile=icc, exif=exif,
                             protected=(session.reference_path, session.moving_path))
            progress(1.0)
            return choice.path

        job = Job(work, "export")
        dlg = QProgressDialog("Exporting at full resolution\u2026", "Cancel", 0, 1000, self)
        dlg.setObjectName("export_progress")
        dlg.setWindowTitle("Export")
        dlg.setWindowModality(Qt.WindowModality.WindowModal)
        dlg.setMinimumDuration(300)
        dlg.setAutoClose(False)
        dlg.setAutoReset(False)
        dlg.setValue(0)
        relay = _JobRelay(self)
        relay.dialog = dlg
        job.progressed.connect(relay.on_progress, Qt.ConnectionType.QueuedConnection)
        job.succeeded.connect(relay.on_success, Qt.ConnectionType.QueuedConnection)
        job.failed.connect(relay.on_failure, Qt.ConnectionType.QueuedConnection)
        job.finished.connect(relay.on_finished, Qt.ConnectionType.QueuedConnection)
        dlg.canceled.connect(job.cancel)
        self.export_job, self.export_relay = job, relay
        self._start_job(job)
        return job

    def _export_done(self, path) -> None:
        if path:
            self.statusBar().showMessage(f"Exported {path}", 6000)

    def _export_failed(self, message: str) -> None:
        self.show_error("Export failed", f"The export did not complete:\n\n{message}\n\nThe session is unchanged.")


def _with_alpha(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    peak = np.iinfo(image.dtype).max if np.issubdtype(image.dtype, np.integer) else 1.0
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    alpha = (mask.astype(image.dtype) * peak)[:, :, None]
    return np.concatenate([image[:, :, :3], alpha], axis=2)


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
