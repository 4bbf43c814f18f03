"""The live solve of the perspective mode, Qt-free: a frozen request in, a preview out.

The GUI builds a :class:`PerspectiveRequest` on its own thread (everything the job needs, no
references to widgets); :class:`PerspectiveSolver` runs it on the worker thread, keeping the
factored Warper while only constraints change, and renders a preview of the corrected photo
from a shrunk copy of the photo, with the live crop of the framing.
"""
from __future__ import annotations

import time
import traceback
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from asapcore import Grid, Warper
from asapcore.io.session import warper_key
from asapcore.perspective import correct as P
from asapcore.rendering.framing import Framing, PixelRect, border_outline, fit_rect, output_rect
from asapcore.rendering.render import render
from asapcore.transforms.grid_warp import Warp
from asapcore.transforms.transform import TransformLike

__all__ = ["PerspectiveRequest", "PerspectiveResult", "PerspectiveSolver", "scaled_warp"]

#: the live crop is decided on a mask of at most this many pixels along the long side
LIVE_CROP_PIXELS = 400


@dataclass(frozen=True, eq=False)
class PerspectiveRequest:
    """Everything one live solve needs.

    Attributes
    ----------
    request_id : increasing; only the latest result is shown.
    size : (width, height) of the photo.
    constraints : the enabled constraints.
    alpha, beta, cells, border, samples_per_cell : the grid method.
    framing : Framing of the output.
    method : "grid" or "homography".
    preview : the photo shrunk for display (h', w', 3 or 4) uint8, and its factor ``w' / w``.
    """

    request_id: int
    size: tuple
    constraints: tuple
    alpha: float
    beta: float
    cells: int
    border: str
    samples_per_cell: float
    framing: Framing
    method: str
    preview: np.ndarray
    preview_factor: float
    compare: bool = False  # also solve the global homography, for a view beside the grid warp
    #: the shared worker (app.qt.worker.SolverWorker) measures settled requests' extras and may
    #: answer them from its last result; the perspective mode has neither
    settled: bool = False


@dataclass(frozen=True, eq=False)
class PerspectiveResult:
    """A live solve's outcome.

    Attributes
    ----------
    image : the corrected photo's preview over the ``fit`` frame (rgba uint8), or None on error.
    frame : PixelRect of that frame in full-resolution corrected pixels.
    crop : PixelRect the framing picks (full resolution).
    transform : the Warp or HomographyTransform.
    residuals : constraint id -> px.
    error : a sentence when the solve failed, else "".
    """

    request_id: int
    image: np.ndarray | None
    frame: PixelRect | None
    crop: PixelRect | None
    transform: Any = None
    residuals: dict = field(default_factory=dict)
    error: str = ""
    elapsed_ms: float = 0.0
    folded: int = 0
    compare: PerspectiveResult | None = None  # the homography's result when asked for


def scaled_warp(warp: Warp, factor: float) -> Warp:
    """``warp`` written for a copy of the photo shrunk by ``factor`` (pixel centres kept)."""
    g = warp.grid
    grid = Grid(g.nx, g.ny, g.cell_size * factor, ((g.origin[0] + 0.5) * factor - 0.5, (g.origin[1] + 0.5) * factor - 0.5))
    return Warp(grid, (warp.vertices + 0.5) * factor - 0.5)


class PerspectiveSolver:
    """Runs requests, keeping the factored Warper between them (not thread-safe: one thread)."""

    def __init__(self):
        self._warper: Warper | None = None
        self._key = None

    def warper(self, req: PerspectiveRequest) -> Warper:
        grid = Grid.for_image(req.size[0], req.size[1], cells=req.cells)
        key = warper_key(grid, req)  # the one reuse rule (asapcore.io.session)
        if self._warper is None or self._key != key:
            self._warper = None
            self._warper = Warper(grid, req.alpha, req.beta, border=req.border, samples_per_cell=req.samples_per_cell)
            self._key = key
        return self._warper

    def run(self, req: PerspectiveRequest, skipped: int = 0, cancel=None) -> PerspectiveResult:
        """Solve and render ``req`` (``skipped`` and ``cancel`` as :class:`app.model.solving.Solver`
        takes them, for the shared worker; unused here)."""
        result = self._run(req, req.method)
        if req.compare and req.method != "homography" and not result.error:
            result = replace(result, compare=self._run(req, "homography"))
        return result

    def _run(self, req: PerspectiveRequest, method: str) -> PerspectiveResult:
        t0 = time.perf_counter()
        w, h = req.size
        try:
            warper = self.warper(req)
            transform: TransformLike  # the homography, or the grid warp itself
            if method == "homography":
                transform = P.solve_homography(req.constraints, w, h)
                warp = transform.as_warp(warper.grid)
            else:
                transform = warp = P.solve(req.constraints, warper, w, h)
            outline = border_outline(warp, w, h, warper.grid.cell_size)
            frame = fit_rect(outline)
            if req.framing.mode == "keep":
                crop = PixelRect(0, 0, w, h)
            else:
                live = min(1.0, LIVE_CROP_PIXELS / max(frame.width, frame.height))
                crop = output_rect(warp, w, h, req.framing, step=warper.grid.cell_size, scale=live)
                if req.framing.mode == "fit":
                    crop = frame
            # the preview shows the fit frame (and the keep frame when that is larger)
            view = PixelRect(min(frame.x0, crop.x0), min(frame.y0, crop.y0), max(frame.x1, crop.x1), max(frame.y1, crop.y1))
            f = req.preview_factor
            small = scaled_warp(warp, f)
            x0, y0 = (view.x0 + 0.5) * f - 0.5, (view.y0 + 0.5) * f - 0.5
            shape = (max(1, int(round(view.height * f))), max(1, int(round(view.width * f))))
            image, mask = render(req.preview, P.shifted(small, x0, y0), shape, quality="preview")
            if image.ndim == 3 and image.shape[2] == 3:
                image = np.concatenate([image, np.where(mask, 255, 0).astype(np.uint8)[..., None]], axis=2)
            return PerspectiveResult(
                req.request_id, np.ascontiguousarray(image), view, crop, transform,
                dict(getattr(transform, "residuals", {})), "", (time.perf_counter() - t0) * 1e3,
                len(getattr(transform, "folded_cells", ())),
            )
        except Exception as exc:  # shown in the status bar; the last good preview stays
            msg = str(exc) or type(exc).__name__
            if not str(exc):
                msg += "\n" + traceback.format_exc(limit=3)
            return PerspectiveResult(req.request_id, None, None, None, error=msg,
                                     elapsed_ms=(time.perf_counter() - t0) * 1e3)
