"""The background jobs of one window (photo loads, segment detection, export), kept and stopped
together; their results come back on the GUI thread."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from PySide6.QtCore import QObject, Qt, Slot

from .worker import Job

__all__ = ["JobPool"]


class JobPool(QObject):
    """Starts :class:`app.qt.worker.Job` threads and keeps them until they finish.

    ``run(fn, name, tag, on_ok, on_fail)`` is the callable :class:`app.model.document.Document`
    takes: ``on_ok(tag, value)`` / ``on_fail(tag, message)`` are called on the GUI thread.
    """

    def __init__(self, parent: QObject | None = None):
        super().__init__(parent)
        self._jobs: list[Job] = []

    def run(self, fn: Callable, name: str, tag: Any = None, on_ok: Callable | None = None,
            on_fail: Callable | None = None) -> Job:
        # the callbacks travel with the job: its queued results may arrive after it left the list
        job = Job(fn, name, tag=(tag, on_ok, on_fail))
        job.succeeded.connect(self._succeeded, Qt.ConnectionType.QueuedConnection)
        job.failed.connect(self._failed, Qt.ConnectionType.QueuedConnection)
        self.start(job)
        return job

    def start(self, job: Job) -> None:
        """Keep and start a job whose signals the caller connected itself (the export's)."""
        self._jobs.append(job)
        job.finished.connect(self.prune, Qt.ConnectionType.QueuedConnection)
        job.start()

    @Slot(object, object)
    def _succeeded(self, job: Job, value: Any) -> None:
        tag, on_ok, _ = job.tag
        if on_ok is not None:
            on_ok(tag, value)

    @Slot(object, str)
    def _failed(self, job: Job, message: str) -> None:
        tag, _, on_fail = job.tag
        if on_fail is not None:
            on_fail(tag, message)

    @Slot()
    def prune(self) -> None:
        self._jobs = [j for j in self._jobs if not j.isFinished()]

    def running(self, name: str | None = None) -> list[Job]:
        """The jobs still running (``name``: only those, e.g. "export")."""
        return [j for j in self._jobs if j.isRunning() and (name is None or j.objectName() == f"rephoto-{name}")]

    def stop_all(self) -> None:
        for job in list(self._jobs):
            job.stop()
        self._jobs.clear()
