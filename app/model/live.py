"""The live solve, Qt-free: numbered snapshots into one worker slot, stale results dropped.

Both windows (two photos, and the perspective mode) keep one :class:`LiveSolve`.  It numbers each
request, hands it to the worker's ``submit`` (one slot: a newer request supersedes a pending one,
:class:`app.qt.worker.SolverWorker`), and decides on the GUI thread which results may be shown:
only the newest answered so far, and only of the session that is open (its *generation*).  The
warper cache itself lives with the solver on the worker thread, keyed once by
:func:`asapcore.io.session.warper_key`.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from .model import SessionModel
from .overlay_frame import OverlayFrame
from .solving import PREVIEW_PIXELS, SolveRequest

__all__ = ["LiveSolve", "snapshot"]


class LiveSolve:
    """Request numbering and the stale-result rule of one window's live solve.

    Parameters
    ----------
    submit : called with each request (the worker's ``submit``: one slot, newest wins).
    """

    def __init__(self, submit: Callable[[Any], None]):
        self._submit = submit
        self.generation = 0
        self.last_request_id = 0
        self.shown_id = -1
        self.closed = False

    def new_generation(self) -> None:
        """Another session is open: results of the previous one are never shown."""
        self.generation += 1
        self.shown_id = -1

    def submit(self, build: Callable[[int, int], Any]) -> int | None:
        """``build(request_id, generation)`` makes the frozen request, which goes to the worker."""
        if self.closed:
            return None
        self.last_request_id += 1
        self._submit(build(self.last_request_id, self.generation))
        return self.last_request_id

    def accept(self, result: Any) -> bool:
        """True when ``result`` is to be shown (GUI thread): newer than the one shown, and of
        this generation; it then becomes the one shown."""
        if self.closed or getattr(result, "generation", self.generation) != self.generation:
            return False
        if result.request_id <= self.shown_id:
            return False
        self.shown_id = result.request_id
        return True

    def is_shown(self, request_id: int, generation: int) -> bool:
        """True for figures computed from the result on screen (agreement after a settled solve)."""
        return not self.closed and generation == self.generation and request_id == self.shown_id

    def close(self) -> None:
        self.closed = True


def snapshot(model: SessionModel, request_id: int, generation: int,
             preview_pixels: int = PREVIEW_PIXELS, frame: OverlayFrame | None = None) -> SolveRequest:
    """The frozen request for the model's session and photos (both loaded); ``frame``: where the
    overlay is to be rendered (the reference view's pixels; None: the whole photo)."""
    ref, mov = model.photos["reference"], model.photos["moving"]
    assert ref is not None and mov is not None
    return SolveRequest(
        request_id=request_id, generation=generation, session=model.session,
        moving_size=(mov.width, mov.height), reference_size=(ref.width, ref.height),
        moving_display=mov.bgra if mov.bgra is not None else mov.display, preview_pixels=preview_pixels,
        moving_factor=mov.bgra_factor if mov.bgra is not None else 1.0,
        reference_display=ref.display, moving_full=mov.display, settled=model.phase == "changed", frame=frame,
    )
