"""Threads: the one live solver worker, and short background jobs (loading, detection, export).

Both are ``QThread`` subclasses that the GUI keeps references to and stops cooperatively:
:meth:`SolverWorker.stop` / :meth:`Job.stop` request interruption, wake the thread, ``quit()``
and ``wait()``.  Results leave the thread only through signals; receivers connect them with
``Qt.QueuedConnection`` to a bound method of a GUI-thread QObject, so they run on the GUI thread.
"""
from __future__ import annotations

import logging
import sys
import threading
import time
import traceback
import weakref
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

from PySide6.QtCore import QThread, Signal
from PySide6.QtGui import QImage

from ..model.live_process import ProcessSolver
from ..model.solving import SolveRequest

__all__ = ["SolverWorker", "Job", "running_threads", "stop_all", "LivePath", "LIVE_PATHS", "use_live_path", "live_path"]

_log = logging.getLogger(__name__)
_started: weakref.WeakSet[QThread] = weakref.WeakSet()
#: strong references to every started thread until it has finished: an owner that drops its
#: reference on a result signal (emitted from inside ``run()``) would otherwise let Python
#: delete the QThread while it is still running, and Qt aborts the process ("QThread:
#: Destroyed while thread is still running", the compare view's crash)
_alive: set[QThread] = set()


@dataclass(frozen=True)
class LivePath:
    """How the live loop shares the interpreter between the GUI thread and the solver thread.

    Attributes
    ----------
    lattice : how the preview finds its lattice (:data:`asapcore.rendering.preview.LATTICES`).
    switch_interval : seconds a thread running Python keeps the GIL while another waits
        (``sys.setswitchinterval``).  Python's 5 ms default lets the solver's Python hold a
        mouse event, a paint or a result's delivery on the GUI thread for up to 5 ms at each
        hand-over; the live loop hands it over every 0.5 ms.
    reuse_settled : a settled request for the state the last drag frame drew (a mouse release)
        is answered from that frame instead of a second solve and render
        (:attr:`app.model.solving.Solver.reuse_settled`, set on each worker's solver).
    display_frames : the overlay is rendered at the view's display scale over the part of the
        photo in view, and a zoom or pan redraws the warp on screen without a solve
        (:attr:`app.model.solving.Solver.display_frames`); else the whole photo within the
        pixel budget.
    skip_unchanged_limits : the per-frame load check is skipped while nothing it reads changed
        (:attr:`app.model.solving.Solver.skip_unchanged_limits`).
    result_repaint_ms : shortest time from a repaint to the one showing a new overlay
        (:attr:`app.qt.canvas.photo_view.PhotoView.RESULT_REPAINT_MS`; 16: the mouse moves' slot).
    status_after_paint : after a drag frame the status bar and scene bounds wait for its paint
        (:attr:`app.qt.main_window.MainWindow.status_after_paint`).
    coalesce_repaints : a paint drops the repaint its limiter still holds (it drew the current
        state already; :attr:`app.qt.canvas.photo_view.PhotoView.coalesce_repaints`).
    live_process : the engine's solves and preview renders run in a child process
        (:class:`app.model.live_process.ProcessSolver`), out of reach of the GUI thread's GIL;
        False: on the worker thread.
    The bench sets result_repaint_ms, status_after_paint and coalesce_repaints on its window
    (:func:`app.qt.bench.run`).
    """

    lattice: str
    switch_interval: float
    reuse_settled: bool
    display_frames: bool = False
    skip_unchanged_limits: bool = False
    result_repaint_ms: float = 16.0
    status_after_paint: bool = False
    live_process: bool = False
    coalesce_repaints: bool = False


_STOP_15 = LivePath(lattice="vectorised", switch_interval=0.0005, reuse_settled=True, display_frames=True,
                    skip_unchanged_limits=True, result_repaint_ms=4.0, status_after_paint=True)
_STOP_16 = replace(_STOP_15, live_process=True, coalesce_repaints=True)
#: "before": the loop as it was before issue 9 (for ``python -m app.qt.bench --compare``);
#: "stop-15": everything on the worker thread, as stop 15 left it; "last-stop": the live
#: process as stop 16 left it; "after": what the app uses (a new overlay is painted as soon as
#: it comes instead of up to 4 ms after the last paint: "updated -> paint" 1.9 -> 1.3 ms mean)
LIVE_PATHS = {
    "before": LivePath(lattice="scan", switch_interval=0.005, reuse_settled=False),
    "stop-15": _STOP_15,
    "last-stop": _STOP_16,
    "after": replace(_STOP_16, result_repaint_ms=0.0),
}
_live_path: str | None = None  # chosen by the first SolverWorker unless the bench chose first


def use_live_path(name: str, *solvers) -> None:
    """Set the process-wide live path (:data:`LIVE_PATHS`; the app starts on "after") and the
    release reuse of the given solvers (:class:`app.model.solving.Solver`)."""
    global _live_path
    from asapcore.rendering import preview

    path = LIVE_PATHS[name]
    preview.set_lattice(path.lattice)
    sys.setswitchinterval(path.switch_interval)
    for solver in solvers:
        for flag in ("reuse_settled", "display_frames", "skip_unchanged_limits"):
            if hasattr(solver, flag):
                setattr(solver, flag, getattr(path, flag))
        if hasattr(solver, "use_process"):
            solver.use_process = path.live_process
    _live_path = name


def live_path() -> str | None:
    """The name of the live path in use (see :func:`use_live_path`); None before any was set."""
    return _live_path


def _keep(thread: QThread) -> None:
    """Hold ``thread`` until it finished (GUI thread); forget threads that already have."""
    _started.add(thread)
    for t in list(_alive):
        try:
            done = t.isFinished() and not t.isRunning()
        except RuntimeError:
            done = True
        if done:
            _alive.discard(t)
    _alive.add(thread)


def running_threads() -> list[QThread]:
    """The app's threads that are still running (tests fail when any is left)."""
    out = []
    for t in list(_started):
        try:
            if t.isRunning():
                out.append(t)
            else:
                _alive.discard(t)
        except RuntimeError:  # C++ side already gone: not running
            _alive.discard(t)
    return out


def stop_all() -> None:
    for t in running_threads():
        if isinstance(t, (SolverWorker, Job)):
            t.stop()


class SolverWorker(QThread):
    """Solves the latest submitted snapshot; a newer submission replaces a pending one.

    Signals
    -------
    result_ready(SolveResult) : emitted on the worker thread for every request that was run.
    """

    result_ready = Signal(object)
    #: (request_id, generation, {pair id: asapcore.rendering.agreement.Agreement}), after a settled solve
    agreement_ready = Signal(object)

    def __init__(self, parent=None, solver=None, name: str = "rephoto-solver"):
        super().__init__(parent)
        self.setObjectName(name)
        self._cond = threading.Condition()
        self._pending: SolveRequest | None = None
        self._superseded = 0
        self.superseded_total = 0
        #: touched only by run() once the thread started; anything with ``run(request, skipped,
        #: cancel)`` (the perspective window gives its PerspectiveSolver); by default the
        #: engine's solves and renders run in a child process (see LivePath.live_process)
        self.solver = solver if solver is not None else ProcessSolver(use_process=False)
        if _live_path is None:
            use_live_path("after")
        if hasattr(self.solver, "use_process"):
            self.solver.use_process = LIVE_PATHS[_live_path or "after"].live_process
        self._greys: dict = {}  # id(display array) -> (array, grey): converted once per photo
        self._agreed_warp = None  # the warp of the last edge offsets sent

    def start(self, *args) -> None:
        _keep(self)
        super().start(*args)

    def submit(self, request: SolveRequest) -> None:
        """Queue ``request`` (GUI thread); a still pending older request is dropped."""
        with self._cond:
            if self._pending is not None:
                self._superseded += 1
                self.superseded_total += 1
            self._pending = request
            self._cond.notify()

    @property
    def busy(self) -> bool:
        with self._cond:
            return self._pending is not None

    def run(self) -> None:
        try:  # the mean-value preset is computed by quadrature once: do it here, not on the GUI thread
            from asapcore.mesh.energy import preset

            preset("mean-value")
        except Exception:
            _log.error("warming the mean-value preset:\n%s", traceback.format_exc())
        while not self.isInterruptionRequested():
            with self._cond:
                while self._pending is None:
                    if self.isInterruptionRequested():
                        return
                    self._cond.wait(0.2)
                request, skipped = self._pending, self._superseded
                self._pending, self._superseded = None, 0
            picked_at = time.perf_counter()
            try:
                result = self.solver.run(request, skipped, cancel=self.isInterruptionRequested)
                if hasattr(result, "picked_at"):
                    object.__setattr__(result, "picked_at", picked_at)
                if getattr(result, "overlay", None) is not None:
                    ov = result.overlay
                    img = QImage(ov.data, ov.shape[1], ov.shape[0], ov.strides[0], QImage.Format.Format_ARGB32_Premultiplied)
                    object.__setattr__(result, "image", img)  # the result keeps ``ov`` alive with it
            except Exception:  # never let the worker die silently
                _log.error("solver worker:\n%s", traceback.format_exc())
                continue
            if self.isInterruptionRequested():
                return
            if hasattr(result, "emitted_at"):
                object.__setattr__(result, "emitted_at", time.perf_counter())
            self.result_ready.emit(result)
            self._measure_agreement(request, result)

    def _newer_waiting(self) -> bool:
        with self._cond:
            return self._pending is not None or self.isInterruptionRequested()

    def _grey(self, display):
        from asapcore.rendering.agreement import to_grey

        hit = self._greys.get(id(display))
        if hit is None or hit[0] is not display:
            if len(self._greys) > 4:
                self._greys.clear()
            hit = self._greys[id(display)] = (display, to_grey(display))
        return hit[1]

    def _measure_agreement(self, request: SolveRequest, result) -> None:
        """After a settled solve, when nothing newer waits: the per-pair edge offsets (a drag never
        waits for them: they are skipped while a drag goes on and abandoned when a request comes)."""
        if (getattr(result, "warp", None) is None or not getattr(request, "settled", False)
                or request.reference_display is None
                or request.moving_full is None or self._newer_waiting()):
            return
        if getattr(result, "redrawn", False) and result.warp is self._agreed_warp:
            return  # a zoom or pan redrew the same warp: its figures are on screen already
        from asapcore.rendering.agreement import pair_agreements

        try:
            values = pair_agreements(self._grey(request.reference_display), self._grey(request.moving_full),
                                     result.warp, request.session.line_pairs, cancelled=self._newer_waiting)
        except Exception:
            _log.error("edge agreement:\n%s", traceback.format_exc())
            return
        if not self._newer_waiting():
            self._agreed_warp = result.warp
            self.agreement_ready.emit((request.request_id, request.generation, values))

    def stop(self) -> None:
        self.requestInterruption()
        with self._cond:
            self._cond.notify_all()
        self.quit()
        self.wait()
        _alive.discard(self)
        close = getattr(self.solver, "close", None)
        if close is not None:  # the live process ends with its worker
            close()


class Job(QThread):
    """Run ``fn(progress, cancelled)`` on a thread; ``progress(fraction)`` and ``cancelled()`` are callables.

    ``tag`` is any value the owner wants back with the results (e.g. which photo is loading).

    Signals
    -------
    progressed(float) : fraction done, 0..1.
    succeeded(job, value) : the function's return value.
    failed(job, message) : a plain-words message (the exception's text).
    """

    progressed = Signal(float)
    succeeded = Signal(object, object)
    failed = Signal(object, str)

    def __init__(self, fn: Callable, name: str = "job", tag=None, parent=None):
        super().__init__(parent)
        self.setObjectName(f"rephoto-{name}")
        self.tag = tag
        self._fn = fn
        self._cancel = threading.Event()
        self.outcome: tuple[str, Any] | None = None  # ("ok", value) | ("error", message) | ("cancelled", None)

    def start(self, *args) -> None:
        _keep(self)
        super().start(*args)

    def cancel(self) -> None:
        self._cancel.set()

    def cancelled(self) -> bool:
        return self._cancel.is_set() or self.isInterruptionRequested()

    def run(self) -> None:
        try:
            value = self._fn(self.progressed.emit, self.cancelled)
        except Exception as exc:
            if self.cancelled():  # e.g. RenderCancelled: the user asked for it
                self.outcome = ("cancelled", None)
                return
            _log.info("job %s failed:\n%s", self.objectName(), traceback.format_exc())
            self.outcome = ("error", str(exc) or type(exc).__name__)
            self.failed.emit(self, self.outcome[1])
            return
        if self.cancelled():
            self.outcome = ("cancelled", None)
            return
        self.outcome = ("ok", value)
        self.succeeded.emit(self, value)

    def stop(self) -> None:
        self.cancel()
        self.requestInterruption()
        self.quit()
        self.wait()
        _alive.discard(self)
