"""The work one live update needs, as Qt-free values: a request in, a result out.

:class:`Solver` keeps an :class:`asapcore.Warper` and rebuilds it only when the grid, alpha, beta,
the border condition or the sampling density change; every request then costs one
prefactored solve plus a preview render of about a megapixel.  :mod:`app.qt.worker` runs it on a
thread.
"""
from __future__ import annotations

import logging
import math
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from asapcore import Grid, Warp, Warper, methods
from asapcore.errors import RephotoError
from asapcore.io.session import warper_key
from asapcore.methods.for_session import registry_call
from asapcore.methods.transform import ScaledTransform

from . import core
from .overlay_frame import PREVIEW_PIXELS, OverlayFrame, preview_scale, shifted, whole_photo

__all__ = ["SolveRequest", "SolveResult", "Solver", "preview_scale", "PREVIEW_PIXELS"]

_log = logging.getLogger(__name__)



@dataclass(frozen=True, eq=False)
class SolveRequest:
    """A frozen snapshot of everything one solve and preview render need.

    Attributes
    ----------
    request_id : increasing number; results carry it back.
    generation : changes when another session is opened (results of older ones are dropped).
    session : the (immutable) Session value.
    moving_size, reference_size : (width, height) of the two photos.
    moving_display : ndarray of shape (h, w, 3) RGB or (h, w, 4) B, G, R, 255; uint8, read-only; or
        None to skip the render.
    moving_factor : size of ``moving_display`` relative to the moving photo (a shrunk copy of a
        large photo renders through the same warp expressed on a grid shrunk alike).
    preview_pixels : pixel budget of the overlay.
    submitted_at : ``time.perf_counter()`` when the edit happened (for latency figures).
    reference_display, moving_full : the two photos' display copies (h, w, 3) uint8, read-only, for
        the image-agreement figure (None: not measured).
    settled : the session is not in the middle of a drag (only settled states are measured).
    frame : where the overlay's pixels lie (:class:`~app.model.overlay_frame.OverlayFrame`: the
        part of the reference a view shows, at its scale); None: the whole reference photo
        within ``preview_pixels``.
    """

    request_id: int
    generation: int
    session: Any
    moving_size: tuple[int, int]
    reference_size: tuple[int, int]
    moving_display: np.ndarray | None = None
    preview_pixels: int = PREVIEW_PIXELS
    submitted_at: float = field(default_factory=time.perf_counter)
    moving_factor: float = 1.0
    reference_display: np.ndarray | None = None
    moving_full: np.ndarray | None = None
    settled: bool = False
    frame: OverlayFrame | None = None

    @property
    def overlay_frame(self) -> OverlayFrame:
        """The frame the overlay is rendered in."""
        return self.frame if self.frame is not None else whole_photo(self.reference_size, self.preview_pixels)


@dataclass(frozen=True, eq=False)
class SolveResult:
    """What came back for one request.

    Attributes
    ----------
    warp : the solved Warp, or None when the solve failed (see ``error``).
    overlay : ndarray of shape (h, w, 4), uint8, premultiplied B, G, R, A (Qt's
        ARGB32_Premultiplied byte order); alpha 0 where the warped photo does not reach.
    overlay_scale : overlay pixels per reference pixel.
    frame : where the overlay's pixels lie in the reference frame (None without an overlay).
    skipped : requests superseded (never solved) since the previous result.
    error, error_ids : a plain-words message and the ids of the pairs involved.
    """

    request_id: int
    generation: int
    session: Any
    warp: Any = None
    overlay: np.ndarray | None = None
    overlay_scale: float = 1.0
    frame: OverlayFrame | None = None
    solve_ms: float = math.nan
    render_ms: float = math.nan
    rebuilt: bool = False
    cpu_ms: tuple = (math.nan, math.nan)  # thread CPU time of the solve and of the render
    skipped: int = 0
    error: str | None = None
    error_ids: tuple = ()
    submitted_at: float = 0.0
    picked_at: float = 0.0  # the worker took the request (perf_counter; set by the worker)
    solved_at: float = 0.0  # the solve finished, the render starts
    finished_at: float = 0.0  # the render finished
    emitted_at: float = 0.0  # the worker sent it to the GUI thread (set by the worker)
    image: Any = None  # a QImage over ``overlay``, attached by the worker
    reused: bool = False  # the settled answer to the state the last drag frame solved and drew
    redrawn: bool = False  # the warp on screen rendered into another frame (a zoom or a pan): no solve

    @property
    def overlay_rect(self) -> tuple[float, float, float, float]:
        """(x, y, width, height) of the overlay in reference-frame coordinates."""
        if self.frame is not None:
            return self.frame.rect
        h, w = self.overlay.shape[:2] if self.overlay is not None else (0, 0)
        return -0.5, -0.5, w / self.overlay_scale, h / self.overlay_scale

    @property
    def ok(self) -> bool:
        return self.error is None

    @property
    def conflict_ids(self) -> set:
        """Pairs to mark: those a failed solve names, or those the warp meets only in least squares."""
        ids = set(self.error_ids) if not self.ok else set()
        if self.warp is not None:
            ids |= set(getattr(self.warp, "conflicts", {}))
        return ids

    @property
    def max_residual(self) -> float:
        return self.warp.max_residual if self.warp is not None else math.nan

    @property
    def folded(self) -> int:
        return int(len(self.warp.folded_cells)) if self.warp is not None else 0


def uses_engine(method) -> bool:
    """True for the engine's own quad-grid presets with no method parameters: solved by the kept
    Warper (its incremental drag path); every other method goes through the registry."""
    from asapcore.mesh.energy import PRESET_NAMES

    return (method.name in PRESET_NAMES or method.name not in methods.names()) \
        and not method.params


def scaled_warp(warp, factor: float):
    """The same deformation, for the moving photo resized by ``factor`` (pixel centres kept)."""
    if factor == 1.0:
        return warp
    if not isinstance(warp, Warp):  # a transform of asapcore.methods
        inner = warp.grid_warp
        return ScaledTransform(warp, factor, None if inner is None else scaled_warp(inner, factor))
    g = warp.grid
    grid = Grid(g.nx, g.ny, g.cell_size * factor,
                ((g.origin[0] + 0.5) * factor - 0.5, (g.origin[1] + 0.5) * factor - 0.5))
    return Warp(grid, warp.vertices)


def to_premultiplied_bgra(image: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """RGB uint8 image + bool mask -> premultiplied BGRA (alpha 255 inside, all zero outside)."""
    import cv2

    if image.ndim == 2:
        bgra = cv2.cvtColor(image, cv2.COLOR_GRAY2BGRA)
    else:
        bgra = cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2BGRA)
    bgra[~mask] = 0
    return bgra


def load_key(session, grid) -> tuple:
    """Everything :meth:`Session.check_limits` reads with ``photos=False``
    (:func:`asapcore.limits.check_load`): the enabled pairs in order, each with its kind of
    pair, its moving side and its own sampling density; the grid; the method's sampling
    density.  Compared with ``==`` only (the values need not be hashable)."""
    pairs = [*(p for p in session.line_pairs if p.enabled), *(p for p in session.point_pairs if p.enabled)]
    return (tuple((type(p), p.moving, getattr(p, "samples_per_cell", None)) for p in pairs),
            (grid.nx, grid.ny, grid.cell_size, tuple(grid.origin)), session.method.samples_per_cell)


def prepared_key(session, moving_size) -> tuple:
    """When the solver's prepared method can be reused: the core's :func:`warper_key` for the
    engine's own presets (one rule, shared with :meth:`Session.warper`), the registry name and
    parameters for the other methods."""
    m = session.method
    if uses_engine(m):
        return ("engine", warper_key(Grid.for_image(moving_size[0], moving_size[1], cells=m.cells), m))
    name, params = registry_call(m)
    return ("registry", tuple(moving_size), name, tuple(sorted(params.items())))


@dataclass(frozen=True, eq=False)
class _Shown:
    """The last request solved and rendered, kept to answer a release that settles the same state."""

    request: SolveRequest
    warp: Any
    overlay: np.ndarray | None
    frame: OverlayFrame
    solve_ms: float
    render_ms: float


def _same_warp(a: SolveRequest, b: SolveRequest) -> bool:
    """True when ``b`` asks for the very warp ``a`` got, and of the same photo (only ``settled``
    and the overlay's frame may differ)."""
    return (a.session == b.session and a.moving_size == b.moving_size and a.reference_size == b.reference_size
            and a.moving_display is b.moving_display and a.moving_factor == b.moving_factor)


class Solver:
    """Solves requests with a kept Warper and renders the preview overlay.  Not thread-safe.

    Attributes
    ----------
    rebuilds : how often the method was prepared anew (a factorisation, for the engine).
    solves, renders : how many solves and preview renders were run; a release that settles the
        state of the last solved drag frame adds none (issue 9), except ``auto``'s settled choice.
    reuse_settled : answer such a release from the drag frame (True); False solves and renders it
        again, as before issue 9 (for a before/after benchmark).
    """

    def __init__(self):
        self._warper: Any = None
        self._key: tuple | None = None
        self.rebuilds = 0
        self.solves = 0
        self.renders = 0
        self._shown: _Shown | None = None
        self.reuse_settled = True
        #: render the overlay into the request's frame (the view's pixels) and redraw the warp
        #: on screen for a new frame without solving; False: the whole photo in the pixel
        #: budget, every request solved (the loop before; for the bench)
        self.display_frames = True
        #: skip the per-frame load check while what it reads is unchanged (see _check_load)
        self.skip_unchanged_limits = True
        self._load_checked: tuple | None = None
        #: ``auto``'s candidate chosen at the last settled edit, kept during a drag (choosing
        #: costs 0.1-0.9 s, a drag frame must not)
        self.auto_choice: int | None = None

    def solve(self, session, moving_size, settled: bool = True) -> tuple[Any, bool]:
        """The session's warp (a Warp, or a transform of asapcore.methods) and whether the
        method had to be prepared anew.  ``settled``: not in a drag (``auto`` chooses anew).

        The grid comes from ``moving_size`` (the snapshot's): no photo header is read here.
        """
        pairs = [*session.line_pairs, *session.point_pairs]
        key = prepared_key(session, moving_size)
        rebuilt = key != self._key
        if rebuilt:
            self._warper, self._key = None, None
            if key[0] == "engine":
                self._warper = session.warper(grid=key[1][0])
            else:
                self._warper = methods.prepare(key[2], moving_size, **dict(key[3]))
            self._key = key
            self.rebuilds += 1
            self.auto_choice = None
        self.solves += 1
        grid = getattr(self._warper, "grid", None)
        if grid is not None:
            self._check_load(session, grid)  # memory of the solve, before it
        # not strict (issue 8): contradicting pairs are met in least squares and that warp is
        # shown, never a blank one; warp.conflicts marks them in red and the status bar says so
        if key[0] == "engine":
            # a drag frame leaves the fold rule (4-6 more solves, ~100 ms at 60 cells) to the
            # settled solve after the release (asapcore/solve/fold_rule.py)
            return self._warper.solve(pairs, fold_rule=None if settled else False), rebuilt
        if key[2] != "auto":
            return self._warper.solve(pairs), rebuilt
        keep = not settled and self.auto_choice is not None
        warp = self._warper.solve(pairs, choice=self.auto_choice if keep else None)
        self.auto_choice = warp.info["auto"]["index"]
        return warp, rebuilt

    def _check_load(self, session, grid) -> None:
        """The session's load check (:meth:`Session.check_limits` without the photos), skipped
        when what it reads is what it last passed.

        Safe because the check is a pure function of :func:`load_key` (it reads nothing else),
        so the same key passes again; a drag of a *reference* endpoint, or a point or line
        edited on the reference side, leaves the key as it was (1.65 ms a frame saved on the
        demo).  A refused key is never kept, so a refusal is raised on every frame.
        """
        key = load_key(session, grid)
        if self.skip_unchanged_limits and key == self._load_checked:
            return
        self._load_checked = None
        session.check_limits(grid, photos=False)
        self._load_checked = key

    def forget(self) -> None:
        """Drop the prepared method and the last frame (their memory: a 201^2 grid's factor is
        ~0.6 GB); the next request prepares anew.  The counters stay."""
        self._warper, self._key, self._shown = None, None, None
        self._load_checked = None
        self.auto_choice = None

    def warper_for(self, session, moving_size) -> tuple[Warper, bool]:
        """The kept engine Warper for ``session`` (prepared anew when its key changed)."""
        key = prepared_key(session, moving_size)
        if key != self._key:
            self._warper, self._key = None, None
            self._warper = session.warper(grid=key[1][0])
            self._key = key
            self.rebuilds += 1
            return self._warper, True
        return self._warper, False

    def _settle(self, request: SolveRequest, base: dict) -> SolveResult | None:
        """A settled request for the state the last drag frame already solved and drew: the same
        warp and picture (``auto`` makes its settled choice; only a different choice is drawn)."""
        shown = self._shown
        if not self.reuse_settled or not request.settled or shown is None or not _same_warp(shown.request, request) \
                or shown.frame != self._frame(request):
            return None
        if (getattr(shown.warp, "info", None) or {}).get("fold_rule", {}).get("deferred"):
            return None  # the drag frame's warp folds and left the fold rule to this settled solve
        warp = shown.warp
        solve_ms = shown.solve_ms  # the figures of the picture on screen
        t0 = time.perf_counter()
        if request.session.method.name == "auto" and not shown.request.settled:
            try:
                warp, _ = self.solve(request.session, request.moving_size, settled=True)
            except Exception:
                return None  # the full path reports it
            solve_ms = (time.perf_counter() - t0) * 1e3
            if getattr(warp, "info", {}).get("auto", {}).get("index") != \
                    getattr(shown.warp, "info", {}).get("auto", {}).get("index"):
                return None  # another candidate: solve and draw it in full
        return SolveResult(**base, warp=warp, overlay=shown.overlay, overlay_scale=shown.frame.scale,
                           frame=shown.frame, solve_ms=solve_ms, render_ms=shown.render_ms, reused=True, finished_at=time.perf_counter())

    def run(self, request: SolveRequest, skipped: int = 0, cancel: Callable[[], bool] | None = None) -> SolveResult:
        base = dict(request_id=request.request_id, generation=request.generation, session=request.session,
                    skipped=skipped, submitted_at=request.submitted_at)
        settled = self._settle(request, base)
        if settled is not None:
            assert self._shown is not None
            self._shown = replace(self._shown, request=request, warp=settled.warp)
            return settled
        session = request.session
        t0, c0 = time.perf_counter(), time.thread_time()
        warp, rebuilt = self._redraw(request), False
        redrawn = warp is not None
        # a redraw shows the solve time of the warp it draws again
        solved_ms = self._shown.solve_ms if redrawn and self._shown is not None else math.nan
        try:
            if warp is None:
                warp, rebuilt = self.solve(session, request.moving_size, settled=request.settled)
        except MemoryError:
            return SolveResult(**base, error="Not enough memory to solve these lines; use fewer cells or lines.",
                               solve_ms=(time.perf_counter() - t0) * 1e3, finished_at=time.perf_counter())
        except RephotoError as exc:
            return SolveResult(**base, error=str(exc), error_ids=tuple(getattr(exc, "ids", ())),
                               solve_ms=(time.perf_counter() - t0) * 1e3, finished_at=time.perf_counter())
        except ValueError as exc:  # bad method parameters (beta <= 0, ...): the message is for users
            return SolveResult(**base, error=str(exc), solve_ms=(time.perf_counter() - t0) * 1e3,
                               finished_at=time.perf_counter())
        except Exception as exc:  # a bug: keep the worker alive, say what happened
            _log.error("solve failed:\n%s", traceback.format_exc())
            return SolveResult(**base, error=f"internal error while solving: {exc!r}", finished_at=time.perf_counter())
        t1, c1 = time.perf_counter(), time.thread_time()
        overlay = None
        frame = self._frame(request)
        if request.moving_display is not None:
            self.renders += 1
            try:
                image, mask = core.render(request.moving_display,
                                          shifted(scaled_warp(warp, request.moving_factor), frame.shift),
                                          frame.shape, quality="preview", scale=frame.scale, cancel=cancel)
            except RephotoError as exc:
                if core.RenderCancelled is not None and isinstance(exc, core.RenderCancelled):
                    image = None  # shutting down
                else:
                    return SolveResult(**base, warp=warp, solve_ms=(t1 - t0) * 1e3, rebuilt=rebuilt,
                                       error=str(exc), finished_at=time.perf_counter())
            except Exception as exc:
                _log.error("preview render failed:\n%s", traceback.format_exc())
                return SolveResult(**base, warp=warp, solve_ms=(t1 - t0) * 1e3, rebuilt=rebuilt,
                                   error=f"could not draw the preview: {exc}", finished_at=time.perf_counter())
            if image is not None:
                if image.ndim == 3 and image.shape[2] == 4:
                    overlay = image  # BGRA source: the render is already premultiplied (0 outside)
                else:
                    overlay = to_premultiplied_bgra(image, mask)
        t2, c2 = time.perf_counter(), time.thread_time()
        solve_ms = solved_ms if redrawn else (t1 - t0) * 1e3
        self._shown = None if overlay is None else _Shown(request, warp, overlay, frame, solve_ms, (t2 - t1) * 1e3)
        return SolveResult(**base, warp=warp, overlay=overlay, overlay_scale=frame.scale,
                           frame=frame if overlay is not None else None, solve_ms=solve_ms,
                           render_ms=(t2 - t1) * 1e3 if request.moving_display is not None else math.nan,
                           cpu_ms=((c1 - c0) * 1e3, (c2 - c1) * 1e3), redrawn=redrawn,
                           rebuilt=rebuilt, solved_at=t1, finished_at=t2)

    def _frame(self, request: SolveRequest) -> OverlayFrame:
        """Where this request's overlay is rendered: the view's frame, or (``display_frames``
        off, the loop before) the whole photo within the pixel budget."""
        if self.display_frames and request.frame is not None:
            return request.frame
        return whole_photo(request.reference_size, request.preview_pixels)

    def _redraw(self, request: SolveRequest):
        """The warp on screen when ``request`` asks for it again only in another frame (a zoom
        or a pan of the view): it is rendered, not solved.  None: solve (a settled ``auto``
        request after a drag frame makes its settled choice)."""
        shown = self._shown
        if shown is None or not self.display_frames or not _same_warp(shown.request, request) \
                or shown.frame == self._frame(request):
            return None  # (the same state in the same frame is solved, or reused on release)
        if request.settled and not shown.request.settled and request.session.method.name == "auto":
            return None
        return shown.warp
