"""Render the moving photo into the reference frame through a :class:`~asapcore.transforms.grid_warp.Warp`.

Each output pixel looks up the deformed cell covering it, inverts that cell's bilinear map to
get ``(u, v)``, and samples the moving photo at the corresponding source position with
``cv2.remap``.

Conventions
-----------
Output pixel ``(x_o, y_o)`` shows the reference-frame point
``((x_o + 0.5) / scale - 0.5, (y_o + 0.5) / scale - 0.5)``; with ``scale = 1`` output pixels are
reference pixels, with ``scale < 1`` the output is a smaller view of the same frame.

``mask`` is True where a cell covers the pixel *and* the source position lies in the moving
photo's area ``[-0.5, w - 0.5] x [-0.5, h - 0.5]`` (and in the grid).  Elsewhere the image is 0.
Interpolation replicates the photo's edge pixels, so nothing outside the photo bleeds in.

Where cells overlap (a fold, or two parts of the grid sliding over each other) the cell with
the lowest index is drawn, as in :meth:`Warp.inverse`; a folded cell covering a pixel twice
shows the preimage :func:`~asapcore.transforms.grid_warp.inverse_bilinear` returns.  A pixel centre exactly on
an edge between two cells is drawn by one of them (a top-left rule for convex cells).
:func:`render_with_info` returns a :class:`RenderInfo` with the number of folded cells and of
output pixels covered more than once.

Quality
-------
``"exact"``: the inverse bilinear map at every pixel (see :mod:`asapcore.rendering._raster`), in bands
of rows run on two threads; a banded render equals an unbanded one bit for bit.
``"preview"``: the exact map on a lattice every ``PREVIEW_STEP`` output pixels, upsampled
bilinearly (:mod:`asapcore.rendering.preview`).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from ..errors import RephotoError
from ..transforms.grid_warp import Warp
from ..transforms.transform import TransformLike
from ._raster import CellSet, rasterise_band
from .preview import PREVIEW_STEP, output_frame, preview_source, transform_preview_source
from .preview import bands as _bands

__all__ = [
    "render",
    "render_with_info",
    "sample_map",
    "RenderCancelled",
    "RenderInfo",
    "Rendering",
    "PREVIEW_STEP",
    "QUALITIES",
    "INTERPOLATIONS",
]

QUALITIES = ("exact", "preview")
INTERPOLATIONS = {"bilinear": cv2.INTER_LINEAR, "bicubic": cv2.INTER_CUBIC}
#: pixels per band of an exact render when ``tile`` is not given
BAND_PIXELS = 1 << 18
#: worker threads of an exact render (numpy and OpenCV release the GIL)
THREADS = 2
_DTYPES = (np.uint8, np.uint16, np.int16, np.float32)
#: cv2.remap wants its source and each destination band narrower and shorter than this
_MAX_SOURCE_SIDE = 32767


class RenderCancelled(RephotoError):
    """The render was stopped because ``cancel()`` returned True."""


@dataclass(frozen=True)
class RenderInfo:
    """What a render did.

    Attributes
    ----------
    folded_cells : number of cells of the warp whose bilinear map folds over
        (``len(warp.folded_cells)``); they are drawn, lowest cell index on top.
    overlap_pixels : output pixels covered by more than one cell (exact quality only; the
        preview reports the count of its lattice).
    covered_pixels : pixels with ``mask`` True.
    bands : number of bands of rows rendered.
    elapsed_ms : wall time.
    """

    folded_cells: int
    overlap_pixels: int
    covered_pixels: int
    bands: int
    elapsed_ms: float


@dataclass(frozen=True)
class Rendering:
    """The result of :func:`render_with_info`: ``image``, ``mask`` and ``info``."""

    image: np.ndarray
    mask: np.ndarray
    info: RenderInfo


# --- geometry -------------------------------------------------------------------------------
def _cells(warp: Warp, shift: float, factor: float) -> CellSet:
    """The warp's cells in raster coordinates; cell ``k`` keeps index ``k``."""
    g = warp.grid
    jj, ii = np.divmod(np.arange(g.n_cells), g.nx)
    origin = np.asarray(g.origin) + g.cell_size * np.stack([ii, jj], axis=1)
    return CellSet((warp.quads - shift) * factor, origin, g.cell_size)


def _photo_box(grid: Warp | None, image_shape) -> tuple[tuple[float, float], tuple[float, float]]:
    """Lower and upper corner of the source area: the photo's pixels and ``grid``'s cells."""
    h, w = image_shape[:2]
    if grid is None:  # a transform without a grid: the photo's area only
        return (-0.5, -0.5), (w - 0.5, h - 0.5)
    x0, y0, x1, y1 = grid.grid.extent
    lo = (max(-0.5, x0), max(-0.5, y0))
    hi = (min(w - 0.5, x1), min(h - 0.5, y1))
    return lo, hi


# --- checks ---------------------------------------------------------------------------------
def _check_args(out_shape, quality, scale, tile):
    try:
        height, width = (int(s) for s in out_shape)
    except (TypeError, ValueError):
        raise ValueError(f"out_shape must be (height, width), got {out_shape!r}") from None
    if height < 1 or width < 1:
        raise ValueError(f"out_shape must be positive, got {out_shape!r}")
    if width >= _MAX_SOURCE_SIDE:
        raise RephotoError(f"the output is {width} pixels wide: it must be narrower than {_MAX_SOURCE_SIDE} pixels")
    if quality not in QUALITIES:
        raise ValueError(f"quality must be one of {QUALITIES}, got {quality!r}")
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise ValueError(f"scale must be a positive number, got {scale!r}") from None
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a positive number, got {scale!r}")
    if tile is not None and (int(tile) != tile or tile < 1):
        raise ValueError(f"tile must be a positive number of rows, got {tile!r}")
    return height, width


def _check_image(image: np.ndarray) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim not in (2, 3) or (image.ndim == 3 and not 1 <= image.shape[2] <= 4):
        raise ValueError(f"the moving image must be (h, w) or (h, w, 1..4), got shape {image.shape}")
    if image.dtype.type not in _DTYPES:
        raise ValueError(f"the moving image must be uint8, uint16, int16 or float32, got {image.dtype}")
    if max(image.shape[:2]) >= _MAX_SOURCE_SIDE:
        raise RephotoError(f"the moving photo ({image.shape[1]} x {image.shape[0]}) is too large to render: each side must be below {_MAX_SOURCE_SIDE} pixels")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    return np.ascontiguousarray(image)


# --- sample maps ----------------------------------------------------------------------------
def _exact_source(warp: Warp, height: int, width: int, scale: float, tile: int | None):
    """Bands of rows and a function giving each band's exact map (float32 (rows, width, 2))
    and the number of its pixels covered more than once."""
    shift, factor = output_frame(scale)
    cells = _cells(warp, shift, factor).prepare()
    rows = int(tile) if tile is not None else max(1, BAND_PIXELS // width)

    def band(r0: int, r1: int):
        maps = rasterise_band(cells, r0, r1, width)
        return maps.map_xy, maps.overlap_pixels, False

    return _bands(height, rows), band


def _grid_warp(transform, quality: str) -> Warp | None:
    """The quad-grid Warp the render takes its fast path through, or None for the transform's
    own ``sample_map``: the interface's optional ``grid_warp`` capability
    (:mod:`asapcore.transforms.transform`; a Warp is its own).  A transform that renders
    "exact" through its own sampling map (``exact_render``: a lattice re-solved against its map
    where the lattice is rough) is asked for it."""
    if quality == "exact" and getattr(transform, "exact_render", False):
        return None
    return getattr(transform, "grid_warp", None)


def _transform_source(transform, height: int, width: int, scale: float, tile: int | None, quality: str = "exact"):
    """As :func:`_exact_source` for any transform: its own sampling map of each band
    (``transform.sample_map(r0, r1, width, scale)``, NaN where nothing maps).  The preview
    inverts only a lattice every ``PREVIEW_STEP`` output pixels and upsamples it."""
    rows = int(tile) if tile is not None else max(1, BAND_PIXELS // width)
    if quality == "preview":
        return transform_preview_source(transform, height, width, scale, rows)

    def band(r0: int, r1: int):
        map_xy = np.asarray(transform.sample_map(r0, r1, width, scale), dtype=np.float32)
        # far outside every photo: masked out, and cv2.remap gets no NaN
        return np.nan_to_num(map_xy, nan=-1e6, posinf=-1e6, neginf=-1e6), 0, False

    return _bands(height, rows), band


def _map_source(transform, grid: Warp | None, height, width, quality, scale, tile, box):
    if grid is None:
        return _transform_source(transform, height, width, float(scale), tile, quality)
    if quality == "preview":
        return preview_source(grid, height, width, float(scale), box)
    return _exact_source(grid, height, width, float(scale), tile)


def _mask_of(map_xy: np.ndarray, box) -> np.ndarray:
    """uint8 mask (rows, width): 255 where the source position lies in ``box``."""
    lo, hi = box
    return cv2.inRange(map_xy, lo, hi)


def sample_map(warp: TransformLike, out_shape, quality: str = "exact", scale: float = 1.0, image_shape=None,
               tile: int | None = None):
    """Where each output pixel samples the moving photo.

    Parameters
    ----------
    warp : the warp (moving -> reference).
    out_shape : (height, width) of the output.
    quality : "exact" or "preview".
    scale : output pixels per reference pixel.
    image_shape : shape of the moving photo; by default the grid's extent is the photo.
    tile : rows per band, as for :func:`render` (the result does not depend on it).

    Returns
    -------
    map_x, map_y : float32 ndarrays of shape (height, width), moving-photo coordinates
        (meaningless where ``mask`` is False).
    mask : bool ndarray of shape (height, width), as for :func:`render`.
    """
    height, width = _check_args(out_shape, quality, scale, tile)
    grid = _grid_warp(warp, quality)
    if image_shape is None and grid is None:
        raise ValueError("sample_map of a transform without a grid needs image_shape")
    if image_shape is not None:
        box = _photo_box(grid, image_shape)
    else:
        assert grid is not None
        box = (grid.grid.extent[:2], grid.grid.extent[2:])
    bands, band_map = _map_source(warp, grid, height, width, quality, scale, tile, box)
    map_x = np.empty((height, width), dtype=np.float32)
    map_y = np.empty((height, width), dtype=np.float32)
    mask = np.empty((height, width), dtype=bool)
    for r0, r1 in bands:
        map_xy, _, _ = band_map(r0, r1)
        map_x[r0:r1] = map_xy[..., 0]
        map_y[r0:r1] = map_xy[..., 1]
        mask[r0:r1] = _mask_of(map_xy, box) > 0
    return map_x, map_y, mask


# --- rendering ------------------------------------------------------------------------------
def _sample(image, map_xy, interpolation, box, out_image, out_mask, inside: bool = False) -> int:
    """Remap ``image`` through ``map_xy`` into ``out_image`` and ``out_mask``.

    Parameters
    ----------
    image : the moving photo.
    map_xy : float32 (rows, width, 2), source positions of the band.
    out_image : the band of the zero-filled output image, written in place.
    out_mask : bool (rows, width), written in place.
    inside : True when every position is known to lie in ``box`` (no test needed).

    Returns
    -------
    The number of covered pixels of the band.
    """
    # interpolation replicates the photo's edge pixels, so nothing from outside bleeds in
    if inside:
        cv2.remap(image, map_xy, None, interpolation, dst=out_image, borderMode=cv2.BORDER_REPLICATE)
        out_mask[:] = True
        return out_mask.size
    mask8 = _mask_of(map_xy, box)
    sampled = cv2.remap(image, map_xy, None, interpolation, borderMode=cv2.BORDER_REPLICATE)
    cv2.copyTo(sampled, mask8, out_image)  # the output is 0 where mask8 is
    np.not_equal(mask8, 0, out=out_mask)
    return int(cv2.countNonZero(mask8))


def _run_bands(bands, job, threads: int, height: int, progress, cancel) -> tuple[int, int]:
    """Run ``job(r0, r1) -> (overlap, covered)`` on every band; returns the sums.

    Bands finish in order, so ``progress`` sees an increasing fraction; ``cancel`` is polled
    before each band is started.  At most ``threads + 1`` bands are in flight, which bounds the
    memory and makes a cancel take effect within a band or two.
    """
    def cancelled():
        if cancel is not None and cancel():
            raise RenderCancelled("the render was cancelled")

    totals = np.zeros(2, dtype=np.int64)
    done_rows = 0

    def finish(band, result):
        nonlocal done_rows
        totals[:] += result
        done_rows += band[1] - band[0]
        if progress is not None:
            progress(done_rows / height)

    if threads <= 1:
        for band in bands:
            cancelled()
            finish(band, job(*band))
        return int(totals[0]), int(totals[1])
    with ThreadPoolExecutor(max_workers=threads) as pool:
        pending: list = []
        try:
            for i, band in enumerate(bands):
                cancelled()
                pending.append((band, pool.submit(job, *band)))
                while len(pending) > threads or (i == len(bands) - 1 and pending):
                    done, fut = pending.pop(0)
                    finish(done, fut.result())
        finally:
            for _, fut in pending:
                fut.cancel()
    return int(totals[0]), int(totals[1])


def render_with_info(
    moving_image: np.ndarray,
    warp: TransformLike,
    out_shape,
    quality: str = "exact",
    interpolation: str = "bilinear",
    scale: float = 1.0,
    progress: Callable[[float], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    tile: int | None = None,
) -> Rendering:
    """:func:`render`, also returning a :class:`RenderInfo`."""
    t0 = time.perf_counter()
    height, width = _check_args(out_shape, quality, scale, tile)
    transform, grid = warp, _grid_warp(warp, quality)  # the grid fast path when there is a grid
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {tuple(INTERPOLATIONS)}, got {interpolation!r}")
    shape_in = np.shape(moving_image)
    image = _check_image(moving_image)
    flags = INTERPOLATIONS[interpolation]
    box = _photo_box(grid, image.shape)
    if cancel is not None and cancel():
        raise RenderCancelled("the render was cancelled")
    bands, band_map = _map_source(transform, grid, height, width, quality, scale, tile, box)
    out_image = np.zeros((height, width) + image.shape[2:], dtype=image.dtype)
    out_mask = np.empty((height, width), dtype=bool)

    def job(r0: int, r1: int):
        map_xy, overlap, inside = band_map(r0, r1)
        covered = _sample(image, map_xy, flags, box, out_image[r0:r1], out_mask[r0:r1], inside)
        return overlap, covered

    # the preview's work is in OpenCV, which runs on all cores by itself
    threads = THREADS if quality == "exact" else 1
    overlap, covered = _run_bands(bands, job, threads, height, progress, cancel)
    if len(shape_in) == 3 and shape_in[2] == 1:
        out_image = out_image[:, :, None]
    info = RenderInfo(
        folded_cells=int(len(getattr(transform, "folded_cells", ()))),
        overlap_pixels=int(overlap),
        covered_pixels=int(covered),
        bands=len(bands),
        elapsed_ms=(time.perf_counter() - t0) * 1e3,
    )
    return Rendering(out_image, out_mask, info)


def render(
    moving_image: np.ndarray,
    warp: TransformLike,
    out_shape,
    quality: str = "exact",
    interpolation: str = "bilinear",
    scale: float = 1.0,
    progress: Callable[[float], None] | None = None,
    cancel: Callable[[], bool] | None = None,
    tile: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Warp ``moving_image`` into the reference frame.

    Parameters
    ----------
    moving_image : ndarray of shape (h, w) or (h, w, c), c in 1..4; uint8, uint16, int16 or
        float32.  Its pixels are the unit squares around integer centres, as OpenCV.
    warp : Warp whose grid lies over the moving image, or any transform of
        :mod:`asapcore.methods` (rendered from its ``grid_warp`` when it has one, else from
        its ``sample_map``).
    out_shape : (height, width) of the output.
    quality : "exact" (every pixel inverts its cell) or "preview" (lattice, for live edits).
    interpolation : "bilinear" or "bicubic".
    scale : output pixels per reference-frame pixel.
    progress : called with the finished fraction (0, 1], increasing, last call 1.0.
    cancel : polled between bands; when it returns True, :class:`RenderCancelled` is raised.
    tile : rows per band of an exact render (None: about 256k pixels per band).  The result
        does not depend on it.  The preview always uses its own bands.

    Returns
    -------
    image : ndarray of shape (height, width[, c]), the moving image's dtype; 0 where ``mask``
        is False.
    mask : bool ndarray of shape (height, width).
    """
    result = render_with_info(moving_image, warp, out_shape, quality, interpolation, scale, progress, cancel, tile)
    return result.image, result.mask

