"""The live solve in a process of its own: the drag's solve and preview render out of the GUI's GIL.

On two cores the worker thread's solve and render (~5 ms of CPU alone) took 2-3x as long inside
the app: the GUI thread's Python took the interpreter's lock every switch interval, and every
hand-over is a context switch, which costs a lot on this kind of virtual machine (measured: a
main thread running Python 30% of the time raised the worker's *CPU* time from 1.7 + 3.8 ms to
3.2 + 5.7 ms).  A child process has its own interpreter, so nothing there waits for the GUI.

:class:`ProcessSolver` has the interface of :class:`~app.model.solving.Solver` that the worker
thread uses (``run(request, skipped, cancel)``, the counters and the live-path flags).  It
sends each request (the frozen session, sizes, frame; a few kB pickled) to a child running a
plain :class:`Solver`, and waits on the pipe, which releases the GIL.  The moving photo's
display copy is put once per photo in shared memory; the child writes the premultiplied BGRA
overlay into a second shared segment, copied out when the reply arrives (0.2 ms for the demo's
583 x 387 frame).  The warp comes back pickled (61 x 61 vertices: 60 kB); a result that repeats
the warp or the overlay the child sent last (a zoom's redraw, a release answered from the last
drag frame) comes back as the very objects the parent got then, as from the in-thread solver.

What stays in the thread (the :attr:`ProcessSolver.local` solver): methods whose transforms
the child cannot send back (MLS, TPS and APAP keep closures: the first such request fails in
the child, and the method stays in the thread from then on), requests without a photo to
draw, every request until the child is ready (it starts with the first request and imports
for about a second, during which nothing waits for it), and everything after the child died
or could not start (logged once; the app goes on in the thread).  The child is started with the
``spawn`` method (a fork of a process running Qt's threads is unsafe), stopped by
:meth:`ProcessSolver.close` (the worker's ``stop``), and ends by itself when its pipe closes.
"""
from __future__ import annotations

import copyreg
import io
import logging
import multiprocessing
import pickle
import traceback
from collections.abc import Callable
from dataclasses import replace
from multiprocessing import shared_memory
from types import MappingProxyType
from typing import Any

import numpy as np

from asapcore import Warp

from .overlay_frame import whole_photo
from .solving import Solver, SolveRequest, SolveResult, uses_engine

__all__ = ["ProcessSolver", "serve", "dumps", "FLAGS"]

_log = logging.getLogger(__name__)

#: the live-path flags of a Solver (:func:`app.qt.worker.use_live_path`), sent with each request
FLAGS = ("reuse_settled", "display_frames", "skip_unchanged_limits")
#: seconds :meth:`ProcessSolver.close` waits for the child to leave when asked (an idle child
#: leaves in milliseconds; the margin is for a loaded machine), and then for each of SIGTERM and
#: SIGKILL: a child that no longer answers holds the quit up for 3 + 1 + 1 s at most
STOP_WAIT_S = 3.0
KILL_WAIT_S = 1.0
#: seconds between checks of ``cancel`` while a reply is awaited
_POLL_S = 0.05


def _mapping_proxy(d: dict) -> MappingProxyType:
    return MappingProxyType(d)


def _reduce_mapping_proxy(m: MappingProxyType):
    return _mapping_proxy, (dict(m),)


# the session's and the warp's read-only mappings are MappingProxyType, which pickle refuses:
# a private dispatch table pickles them as the dict they show (no global copyreg change)
_DISPATCH = copyreg.dispatch_table.copy()
_DISPATCH[MappingProxyType] = _reduce_mapping_proxy


def dumps(obj: Any) -> bytes:
    """``pickle.dumps`` that also takes read-only mappings (``types.MappingProxyType``)."""
    buf = io.BytesIO()
    p = pickle.Pickler(buf, protocol=pickle.HIGHEST_PROTOCOL)
    p.dispatch_table = _DISPATCH  # type: ignore[misc]
    p.dump(obj)
    return buf.getvalue()


class _ChildLost(RuntimeError):
    """The child process ended or its pipe broke."""


# --- the child --------------------------------------------------------------------------------
def serve(conn) -> None:
    """The child's loop: solve and render each request it is sent, until "stop" or the pipe closes."""
    from asapcore.rendering import preview

    solver = Solver()
    images: dict[str, tuple[Any, np.ndarray]] = {}  # segment name -> (segment, read-only photo)
    outputs: dict[str, Any] = {}
    sent_warp: Any = None
    sent_overlay: Any = None
    conn.send_bytes(dumps(("ready",)))
    while True:
        try:
            msg = pickle.loads(conn.recv_bytes())
        except (EOFError, OSError):
            break
        if msg[0] == "stop":
            break
        _, request, skipped, image, out, flags = msg
        try:
            for flag in FLAGS:
                setattr(solver, flag, flags[flag])
            preview.set_lattice(flags["lattice"])
            photo = _attached_image(images, image)
            result = solver.run(replace(request, moving_display=photo), skipped)
            warp_tag: Any = None
            if result.warp is not None:
                warp_tag = "same" if result.warp is sent_warp else _plain(result.warp)
                sent_warp = result.warp
            overlay_tag: Any = None
            if result.overlay is not None:
                if result.overlay is sent_overlay:
                    overlay_tag = "same"
                else:
                    _write_overlay(outputs, out, result.overlay)
                    overlay_tag = (result.overlay.shape, result.overlay.dtype.str)
                sent_overlay = result.overlay
            bare = replace(result, session=None, warp=None, overlay=None)
            reply = ("result", request.request_id, bare, warp_tag, overlay_tag,
                     (solver.solves, solver.renders, solver.rebuilds))
            conn.send_bytes(dumps(reply))
        except (EOFError, OSError, BrokenPipeError):
            break
        except Exception:
            # (a transform that cannot be pickled, a bug): the parent solves this one itself, so
            # nothing sent from now on may say "same" as something it never got
            sent_warp = sent_overlay = None
            conn.send_bytes(dumps(("failed", request.request_id, traceback.format_exc())))
    for segment, _ in images.values():
        segment.close()
    for segment in outputs.values():
        segment.close()


def _plain(warp):
    """``warp`` without what it caches (its quads: 5x the vertices' bytes); the parent's copy
    computes them again if it needs them."""
    if isinstance(warp, Warp):
        return Warp(warp.grid, warp.vertices, energy=warp.energy, residuals=warp.residuals,
                    solve_time_ms=warp.solve_time_ms, info=warp.info, conflicts=warp.conflicts)
    return warp


def _child_main(conn) -> None:
    """The child process: :func:`serve`, then leave at once (nothing to flush; the interpreter's
    own teardown of numpy, scipy and OpenCV would only delay the app's quit)."""
    import os

    serve(conn)
    os._exit(0)


def _attached_image(images: dict, spec) -> np.ndarray:
    """The photo of segment ``spec`` = (name, shape, dtype), attached once (the same array
    object for every request of one photo: the solver tells photos apart by identity)."""
    name, shape, dtype = spec
    if name not in images:
        for old, _ in images.values():  # the parent made a new segment for another photo
            old.close()
        images.clear()
        segment = shared_memory.SharedMemory(name=name)
        photo = np.ndarray(shape, dtype=dtype, buffer=segment.buf)
        photo.flags.writeable = False
        images[name] = (segment, photo)
    return images[name][1]


def _write_overlay(outputs: dict, spec, overlay: np.ndarray) -> None:
    name, capacity = spec
    if overlay.nbytes > capacity:  # the parent sizes it for the request's frame: never expected
        raise RuntimeError(f"overlay of {overlay.nbytes} bytes does not fit the {capacity} of the segment")
    if name not in outputs:
        for old in outputs.values():
            old.close()
        outputs.clear()
        outputs[name] = shared_memory.SharedMemory(name=name)
    target = np.ndarray(overlay.shape, dtype=overlay.dtype, buffer=outputs[name].buf)
    np.copyto(target, overlay)


# --- the parent's side ---------------------------------------------------------------------
class ProcessSolver:
    """A :class:`~app.model.solving.Solver` whose engine solves and renders run in a child process.

    Not thread-safe: :meth:`run` is called from the worker thread only, :meth:`close` after that
    thread stopped (or from it).

    Attributes
    ----------
    local : the in-thread solver for what the child does not do (see the module's text).
    use_process : False runs everything in the thread (a live path's ``live_process``).
    reuse_settled, display_frames, skip_unchanged_limits : as :class:`Solver`'s, applied to both.
    remote_runs : requests the child answered (for tests and the bench).
    """

    def __init__(self, use_process: bool = True):
        self.local = Solver()
        self.use_process = use_process
        self.reuse_settled = True
        self.display_frames = True
        self.skip_unchanged_limits = True
        self.remote_runs = 0
        #: methods the child could not answer (their transforms do not pickle): solved in the thread
        self.thread_methods: set[str] = set()
        #: exit code of the last child stopped (0: it left when asked; negative: a signal's number)
        self.exitcode: int | None = None
        self._context = multiprocessing.get_context("spawn")
        self._process: Any = None
        self._conn: Any = None
        self._ready = False
        self._failed = False  # the child died or could not start: the thread does everything
        self._child_counts = (0, 0, 0)
        self._image: tuple[np.ndarray, Any] | None = None  # (the parent's photo array, its segment)
        self._output: Any = None
        self._warp: Any = None  # the last warp and overlay the child sent
        self._overlay: np.ndarray | None = None

    # counters of both solvers, as the worker's solver shows them
    @property
    def solves(self) -> int:
        return self.local.solves + self._child_counts[0]

    @property
    def renders(self) -> int:
        return self.local.renders + self._child_counts[1]

    @property
    def rebuilds(self) -> int:
        return self.local.rebuilds + self._child_counts[2]

    @property
    def process(self):
        """The child process (a ``multiprocessing`` process), or None when none runs."""
        return self._process

    @property
    def failed(self) -> bool:
        """True when the child died or could not start: everything runs in the thread from then on."""
        return self._failed

    @property
    def ready(self) -> bool:
        """True once the child has started and answers requests."""
        return self._ready and not self._failed

    def run(self, request: SolveRequest, skipped: int = 0, cancel: Callable[[], bool] | None = None) -> SolveResult:
        if self._remote(request):
            try:
                result = self._run_remote(request, skipped, cancel)
                if result is not None:
                    return result
            except _ChildLost as exc:
                self._give_up(f"the live solve's process stopped ({exc}); solving in the app from now on")
        for flag in FLAGS:
            setattr(self.local, flag, getattr(self, flag))
        return self.local.run(request, skipped, cancel)

    def _remote(self, request: SolveRequest) -> bool:
        """Whether the child answers ``request`` (starting it if needed; never waiting for it)."""
        if not self.use_process or self._failed or request.moving_display is None \
                or request.session.method.name in self.thread_methods:
            return False
        if self._process is None:
            self._start()
            return False
        if not self._ready:
            try:
                if self._conn.poll(0):
                    self._ready = pickle.loads(self._conn.recv_bytes())[0] == "ready"
                elif not self._process.is_alive():
                    self._give_up("the live solve's process ended before it was ready; solving in the app")
            except (EOFError, OSError) as exc:
                self._give_up(f"the live solve's process could not start ({exc}); solving in the app")
        return self._ready and not self._failed

    def _start(self) -> None:
        try:
            parent, child = self._context.Pipe(duplex=True)
            process = self._context.Process(target=_child_main, args=(child,), name="rephoto-live", daemon=True)
            process.start()
        except Exception as exc:  # no process for us (a sandbox, a frozen app without support)
            self._give_up(f"cannot start the live solve's process ({exc}); solving in the app")
            return
        child.close()  # the child holds its end: the parent's copy would keep the pipe open
        self._process, self._conn = process, parent

    def _give_up(self, why: str) -> None:
        if not self._failed:
            _log.warning(why)
        self._failed = True
        self._stop_process()

    def _segment_for_image(self, photo: np.ndarray):
        """The shared segment holding ``photo`` (copied in once per photo array)."""
        if self._image is not None and self._image[0] is photo:
            return self._image[1]
        segment = shared_memory.SharedMemory(create=True, size=max(1, photo.nbytes))
        np.copyto(np.ndarray(photo.shape, dtype=photo.dtype, buffer=segment.buf), photo)
        self._drop_image()  # the child keeps its own mapping of the old one while it needs it
        self._image = (photo, segment)
        return segment

    def _drop_image(self) -> None:
        if self._image is not None:
            _unlink(self._image[1])
            self._image = None

    def _output_for(self, nbytes: int):
        if self._output is None or self._output.size < nbytes:
            if self._output is not None:
                _unlink(self._output)
            self._output = shared_memory.SharedMemory(create=True, size=max(1, nbytes))
        return self._output

    def _run_remote(self, request: SolveRequest, skipped: int, cancel) -> SolveResult | None:
        photo = request.moving_display
        assert photo is not None
        # the frame the child renders into: the view's, or the whole photo (display_frames off)
        frames = [whole_photo(request.reference_size, request.preview_pixels)] + \
            ([request.frame] if request.frame is not None else [])
        # 4 channels of the photo's type (BGRA uint8 in the app; any picture the renderer takes)
        out = self._output_for(max(h * w for h, w in (f.shape for f in frames)) * 4 * max(1, photo.itemsize))
        image = self._segment_for_image(photo)
        flags = {flag: getattr(self, flag) for flag in FLAGS}
        from asapcore.rendering import preview

        flags["lattice"] = preview.lattice()
        bare = replace(request, moving_display=None, reference_display=None, moving_full=None)
        try:
            self._conn.send_bytes(dumps(("run", bare, skipped, (image.name, photo.shape, photo.dtype.str),
                                         (out.name, out.size), flags)))
        except (OSError, EOFError) as exc:
            raise _ChildLost(exc) from exc
        while True:
            reply = self._receive(cancel)
            if reply is None:  # cancelled: shutting down, nobody waits for this result
                return SolveResult(request.request_id, request.generation, request.session, skipped=skipped,
                                   error="cancelled", submitted_at=request.submitted_at)
            if reply[1] == request.request_id:
                break
        if reply[0] == "failed":
            name = request.session.method.name
            if not uses_engine(request.session.method):
                # a method of asapcore.methods whose transform is no plain value (MLS, TPS and
                # APAP keep closures): the thread solves it from now on, the child the others
                self.thread_methods.add(name)
                _log.info("the live solve's process cannot send %s's warps back; solving them in the app:\n%s",
                          name, reply[2])
            else:
                _log.error("the live solve's process failed on a request:\n%s", reply[2])
            return None  # the thread's solver answers this one (and says what went wrong)
        _, _, bare_result, warp_tag, overlay_tag, counts = reply
        self._child_counts = counts
        if self.remote_runs == 0:
            self.local.forget()  # the child holds the engine's factor now: not twice in memory
        self.remote_runs += 1
        if warp_tag is not None and warp_tag != "same":
            self._warp = warp_tag
        if overlay_tag is not None and overlay_tag != "same":
            view = np.ndarray(overlay_tag[0], dtype=overlay_tag[1], buffer=out.buf)
            self._overlay = view.copy()  # the next request overwrites the segment
        return replace(bare_result, session=request.session, warp=self._warp if warp_tag is not None else None,
                       overlay=self._overlay if overlay_tag is not None else None)

    def _receive(self, cancel):
        """The child's next reply, waiting on the pipe (the GIL is released meanwhile); None when
        ``cancel()`` said so first."""
        conn = self._conn
        try:
            while not conn.poll(_POLL_S):
                if cancel is not None and cancel():
                    return None
                if not self._process.is_alive():
                    raise _ChildLost(f"exit code {self._process.exitcode}")
            return pickle.loads(conn.recv_bytes())
        except (EOFError, OSError) as exc:
            raise _ChildLost(exc) from exc

    def _stop_process(self) -> None:
        process, conn = self._process, self._conn
        self._process, self._conn, self._ready = None, None, False
        if process is not None:
            try:
                conn.send_bytes(dumps(("stop",)))
            except (OSError, EOFError, ValueError):
                pass
            process.join(STOP_WAIT_S)
            if process.is_alive():
                process.terminate()
                process.join(KILL_WAIT_S)
            if process.is_alive():
                process.kill()
                process.join(KILL_WAIT_S)
            self.exitcode = process.exitcode
            try:
                process.close()
            except ValueError:  # still running after a kill: nothing more to do here
                pass
        if conn is not None:
            conn.close()

    def close(self) -> None:
        """Stop the child (at most ~1 s when it does not answer) and free the shared memory.
        Idempotent; the solver then answers in the thread if it is asked again."""
        self._stop_process()
        self._drop_image()
        if self._output is not None:
            _unlink(self._output)
            self._output = None
        self._warp = self._overlay = None

    def __del__(self):  # a window that was never shut down: do not leave the child behind
        try:
            self.close()
        except Exception:
            pass


def _unlink(segment) -> None:
    try:
        segment.close()
        segment.unlink()
    except (FileNotFoundError, OSError):
        pass

