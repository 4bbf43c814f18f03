"""The transform interface: what every warp of the program is, whoever made it.

A transform maps moving-photo points to the reference frame (``__call__``) and back
(``inverse``), in scikit-image's spirit.  It also carries what a solve reports: ``residuals``
(constraint id -> largest miss in px), ``conflicts`` (constraint id -> miss in px of the hard
constraints that could not all hold; empty when consistent), and gives a sampling map for a
band of output pixels (``sample_map``) to the renderer.

One optional capability: ``grid_warp``, the quad-grid :class:`~asapcore.transforms.grid_warp.Warp`
behind a transform (None when there is none).  :mod:`asapcore.rendering.render` takes its exact,
banded grid path through it; a :class:`Warp` is its own ``grid_warp``.  :class:`TransformLike`
states the interface for type checks; :class:`Transform` is the base of the registry's
transforms, :class:`HomographyTransform` the one homography class (the perspective tool's
upright homography subclasses it).

The interface lives here, below the methods and the perspective tool that both make
transforms; :mod:`asapcore.methods.transform` re-exports it.
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Protocol, runtime_checkable

import numpy as np

from .grid_warp import Warp

__all__ = [
    "TransformLike",
    "Transform",
    "ScaledTransform",
    "GridTransform",
    "HomographyTransform",
    "apply_homography",
    "pixel_centres",
]


@runtime_checkable
class TransformLike(Protocol):
    """What the renderer and the reports read of any transform (a :class:`Transform`, a
    :class:`~asapcore.transforms.grid_warp.Warp`).

    ``grid_warp`` is the optional capability: the quad-grid Warp behind the transform, or None.
    """

    @property
    def residuals(self) -> Mapping: ...

    @property
    def conflicts(self) -> Mapping: ...

    def __call__(self, points: np.ndarray) -> np.ndarray: ...

    def inverse(self, points: np.ndarray) -> np.ndarray: ...

    def sample_map(self, r0: int, r1: int, width: int, scale: float = 1.0) -> np.ndarray: ...

    @property
    def grid_warp(self) -> Warp | None: ...


def pixel_centres(r0: int, r1: int, width: int, scale: float = 1.0) -> np.ndarray:
    """Reference-frame points shown by output rows ``r0:r1`` (shape (r1 - r0, width, 2)).

    Output pixel ``(x_o, y_o)`` shows ``((x_o + 0.5) / scale - 0.5, (y_o + 0.5) / scale - 0.5)``,
    as in :mod:`asapcore.rendering.render`.
    """
    xs = (np.arange(width) + 0.5) / scale - 0.5
    ys = (np.arange(r0, r1) + 0.5) / scale - 0.5
    out = np.empty((r1 - r0, width, 2))
    out[..., 0] = xs[None, :]
    out[..., 1] = ys[:, None]
    return out


class Transform:
    """Base class: a map from the moving photo to the reference frame.

    Subclasses implement :meth:`_forward` and :meth:`_inverse` on (n, 2) arrays.

    Attributes
    ----------
    method : registry name of the method that made it.
    params : the method's parameters (a read-only mapping).
    residuals : constraint id -> largest distance (px) between where the constraint wants its
        samples and where the transform puts them.
    conflicts : constraint id -> miss (px) of exact constraints that could not all hold.
    solve_time_ms : wall time of the solve.
    info : anything else the method reports (e.g. ``interpolation_error_px``).
    """

    #: the quad-grid warp behind this transform, when there is one (the render's fast path)
    grid_warp: Warp | None = None

    def __init__(self, method: str = "", params: Mapping | None = None, residuals: Mapping | None = None,
                 conflicts: Mapping | None = None, solve_time_ms: float = math.nan, info: Mapping | None = None):
        self.method = method
        self.params = MappingProxyType(dict(params or {}))
        self.residuals = MappingProxyType(dict(residuals or {}))
        self.conflicts = MappingProxyType(dict(conflicts or {}))
        self.solve_time_ms = float(solve_time_ms)
        self.info = MappingProxyType(dict(info or {}))

    def _with_report(self, **changes) -> Transform:
        for key, value in changes.items():
            if key in ("params", "residuals", "conflicts", "info"):
                value = MappingProxyType(dict(value))
            setattr(self, key, value)
        return self

    # --- mapping ---------------------------------------------------------------------------
    def __call__(self, points) -> np.ndarray:
        """Map moving-photo points (..., 2) into the reference frame."""
        p = np.asarray(points, dtype=float)
        return self._forward(p.reshape(-1, 2)).reshape(p.shape)

    def inverse(self, points) -> np.ndarray:
        """Map reference-frame points (..., 2) back into the moving photo; NaN where none."""
        p = np.asarray(points, dtype=float)
        return self._inverse(p.reshape(-1, 2)).reshape(p.shape)

    def _forward(self, p: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def _inverse(self, p: np.ndarray) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    @property
    def max_residual(self) -> float:
        return max(self.residuals.values(), default=0.0)

    @property
    def folded_cells(self) -> np.ndarray:
        return self.grid_warp.folded_cells if self.grid_warp is not None else np.zeros(0, dtype=np.int64)

    # --- rendering -------------------------------------------------------------------------
    def sample_map(self, r0: int, r1: int, width: int, scale: float = 1.0) -> np.ndarray:
        """Moving-photo positions sampled by output rows ``r0:r1``: float32 (rows, width, 2).

        NaN where no moving point maps there.  The default inverts every pixel centre.
        """
        q = pixel_centres(r0, r1, width, scale)
        return self.inverse(q).astype(np.float32)

    #: (width, height) of the moving photo the transform was solved for (set by the registry)
    image_size: tuple | None = None

    @property
    def energy(self) -> float:
        if self.grid_warp is not None and "energy" not in self.info:
            return float(self.grid_warp.energy)
        return float(self.info.get("energy", math.nan))

    def bounds(self, image_size=None) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the image of the moving photo's area."""
        image_size = image_size or self.image_size
        if image_size is None:
            if self.grid_warp is None:
                raise ValueError("bounds() needs the image size")
            return self.grid_warp.bounds()
        w, h = image_size
        t = np.linspace(0.0, 1.0, 33)
        x0, y0, x1, y1 = -0.5, -0.5, w - 0.5, h - 0.5
        edge = np.concatenate([
            np.stack([x0 + (x1 - x0) * t, np.full_like(t, y0)], 1),
            np.stack([x0 + (x1 - x0) * t, np.full_like(t, y1)], 1),
            np.stack([np.full_like(t, x0), y0 + (y1 - y0) * t], 1),
            np.stack([np.full_like(t, x1), y0 + (y1 - y0) * t], 1),
        ])
        q = self(edge)
        q = q[np.all(np.isfinite(q), axis=1)]
        lo, hi = q.min(axis=0), q.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


class GridTransform(Transform):
    """A quad-grid :class:`~asapcore.transforms.grid_warp.Warp` (the engine's presets, AAAP-h's deviation)."""

    def __init__(self, warp: Warp, **kwargs):
        kwargs.setdefault("residuals", warp.residuals)
        kwargs.setdefault("solve_time_ms", warp.solve_time_ms)
        kwargs.setdefault("conflicts", getattr(warp, "conflicts", {}))
        super().__init__(**kwargs)
        self.grid_warp = warp
        self._warp: Warp = warp  # the same, typed as never None

    @property
    def vertices(self) -> np.ndarray:
        return self._warp.vertices

    def _forward(self, p):
        return self._warp(p)

    def _inverse(self, p):
        return self._warp.inverse(p)


# --- homographies ---------------------------------------------------------------------------
def apply_homography(H: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``H`` (3 x 3) applied to points (n, 2); NaN where a point maps to infinity."""
    q = p @ H[:, :2].T + H[:, 2]
    w = q[:, 2:3]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = q[:, :2] / w
    out[np.abs(w[:, 0]) < 1e-14] = np.nan
    return out


class HomographyTransform(Transform):
    """One global homography ``H`` (moving -> reference, acting on ``(x, y, 1)``)."""

    def __init__(self, H, **kwargs):
        super().__init__(**kwargs)
        H = np.array(H, dtype=float)
        if H.shape != (3, 3) or not np.all(np.isfinite(H)):
            raise ValueError("a homography is a finite 3 x 3 matrix")
        self.H = H / (np.linalg.norm(H) or 1.0)
        self.H.setflags(write=False)
        self.H_inv = np.linalg.inv(self.H)

    def _forward(self, p):
        return apply_homography(self.H, p)

    def _inverse(self, p):
        return apply_homography(self.H_inv, p)


# --- a transform for a resized moving photo -------------------------------------------------
class ScaledTransform(Transform):
    """``t`` for the moving photo resized by ``factor`` (pixel centres kept): the preview's copy.

    Moving-side coordinates are ``(p + 0.5) * factor - 0.5``; the reference side is unchanged.
    """

    def __init__(self, t: Transform, factor: float, grid_warp: Warp | None = None):
        super().__init__(method=t.method, params=t.params, residuals=t.residuals, conflicts=t.conflicts,
                         solve_time_ms=t.solve_time_ms, info=t.info)
        self.t = t
        self.factor = float(factor)
        self.grid_warp = grid_warp
        if t.image_size is not None:
            self.image_size = tuple(int(round(v * factor)) for v in t.image_size)

    def _to_source(self, p):
        return (p + 0.5) / self.factor - 0.5

    def _from_source(self, p):
        return (p + 0.5) * self.factor - 0.5

    def _forward(self, p):
        return self.t(self._to_source(p))

    def _inverse(self, q):
        return self._from_source(self.t.inverse(q))

    def sample_map(self, r0, r1, width, scale=1.0):
        return self._from_source(np.asarray(self.t.sample_map(r0, r1, width, scale), dtype=float)).astype(np.float32)

    @property
    def folded_cells(self):
        return self.t.folded_cells
