"""The live preview's sample map: the exact map on a coarse lattice, upsampled bilinearly.

A preview output pixel samples the moving photo where a bilinear interpolation of a lattice
of exact source positions (one node every :data:`PREVIEW_STEP` output pixels) puts it.  The
lattice is what costs: this module finds each node's cell and its inverse bilinear
coordinates with a handful of whole-array numpy operations (:func:`lattice_map`) instead of
the exact renderer's scan converter, whose per-cell tables are built for millions of pixels
and cost milliseconds of Python (holding the GIL) for a lattice of a few thousand nodes.
Both give the same nodes (to float32 rounding); :data:`LATTICES` names them so that the GUI
bench can time one against the other in one run.

The grid is extended by extrapolated rings of cells so the lattice has values just outside
the grid too, which keeps the border sharp.
"""
from __future__ import annotations

import functools
import math

import cv2
import numpy as np

from ..transforms.grid_warp import Warp, inverse_bilinear
from ._raster import SENTINEL, BandMaps, CellSet, rasterise_band

__all__ = ["PREVIEW_STEP", "LATTICES", "lattice_map", "output_frame", "bands", "preview_source",
           "transform_preview_source", "set_lattice", "lattice"]

#: lattice spacing (output pixels) of the preview's sample map
PREVIEW_STEP = 8
#: how the lattice is found: "vectorised" (:func:`lattice_map`) or "scan" (the exact renderer's
#: scan converter, the path before issue 9, kept so the bench can measure one against the other)
LATTICES = ("vectorised", "scan")
#: a preview of up to this many pixels is upsampled and sampled in one band (one OpenCV call
#: each); "scan" keeps the exact renderer's 256k-pixel bands it always used
ONE_BAND_PIXELS = 1 << 21
_SCAN_BAND_PIXELS = 1 << 18
#: candidate (node, cell) pairs per lattice node above which :func:`lattice_map` hands over to
#: the scan converter (cells much larger than the lattice spacing: a wildly stretched warp)
_CANDIDATES_PER_NODE = 8
_CANDIDATES_SLACK = 4096
_MAX_SIDE = 32766

_lattice = "vectorised"


def set_lattice(name: str) -> None:
    """Choose how preview lattices are found from now on (one of :data:`LATTICES`)."""
    global _lattice
    if name not in LATTICES:
        raise ValueError(f"lattice must be one of {LATTICES}, got {name!r}")
    _lattice = name


def lattice() -> str:
    """The lattice builder in use (see :func:`set_lattice`)."""
    return _lattice


def output_frame(scale: float, step: float = 1.0, offset: float = 0.0):
    """Affine map reference -> raster coordinates as ``(ref - shift) * factor``.

    Raster node ``n`` sits at output pixel ``offset + step * n``; output pixel ``x_o`` shows
    reference point ``(x_o + 0.5) / scale - 0.5``.
    """
    shift = (offset + 0.5) / scale - 0.5
    factor = scale / step
    return shift, factor


def bands(height: int, rows: int) -> list[tuple[int, int]]:
    """``(first, stop)`` rows of consecutive bands of at most ``rows`` rows."""
    rows = min(rows, _MAX_SIDE)
    return [(r, min(r + rows, height)) for r in range(0, height, rows)]


# --- the lattice ----------------------------------------------------------------------------
def lattice_map(cells: CellSet, rows: int, cols: int) -> BandMaps:
    """Source position of every node of a ``rows`` x ``cols`` lattice (node ``(c, r)`` at the
    raster point ``(c, r)``), as :func:`~asapcore.rendering._raster.rasterise_band` gives it.

    Every cell proposes the nodes of its bounding box; the inverse bilinear map of all
    proposals at once keeps those inside their cell, and where several cells hold a node the
    lowest index wins (the renderer's rule).  A node on an edge shared by two cells gets
    either one's value, which is the same point.  When the proposals would outnumber the
    nodes many times over (cells far larger than the spacing), the scan converter does it.

    Returns
    -------
    BandMaps: ``map_xy`` float32 (rows, cols, 2), ``SENTINEL`` where no cell holds a node;
    ``overlap_pixels`` the nodes strictly inside more than one cell.
    """
    cx, cy = cells._corners  # (4, m) each, contiguous: reductions over the first axis are quick
    m = cx.shape[1]
    with np.errstate(invalid="ignore"):
        lo = np.ceil(np.stack([np.minimum.reduce(cx), np.minimum.reduce(cy)], axis=1))
        hi = np.floor(np.stack([np.maximum.reduce(cx), np.maximum.reduce(cy)], axis=1))
    # a corner that is not finite: no node (NaN), or the box clipped to the lattice (inf)
    lo = np.nan_to_num(lo, nan=float(max(rows, cols)), posinf=float(max(rows, cols)), neginf=0.0)
    hi = np.nan_to_num(hi, nan=-1.0, posinf=float(max(rows, cols)), neginf=-1.0)
    x0 = np.clip(lo[:, 0], 0, cols).astype(np.int64)
    y0 = np.clip(lo[:, 1], 0, rows).astype(np.int64)
    x1 = np.clip(hi[:, 0], -1, cols - 1).astype(np.int64)
    y1 = np.clip(hi[:, 1], -1, rows - 1).astype(np.int64)
    nw = np.maximum(x1 - x0 + 1, 0)
    count = nw * np.maximum(y1 - y0 + 1, 0)
    total = int(count.sum())
    if total > _CANDIDATES_PER_NODE * rows * cols + _CANDIDATES_SLACK:
        return rasterise_band(cells, 0, rows, cols)
    cell = np.repeat(np.arange(m), count)  # cell-major: each node meets its cells in index order
    local = np.arange(total) - np.repeat(np.cumsum(count) - count, count)
    dy, dx = np.divmod(local, np.repeat(np.maximum(nw, 1), count))
    x = x0[cell] + dx
    y = y0[cell] + dy
    u, v = _inverse(cells, cell, x.astype(float), y.astype(float))
    with np.errstate(invalid="ignore"):
        tol = 1e-9
        hit = (u >= -tol) & (u <= 1 + tol) & (v >= -tol) & (v <= 1 + tol)
        strict = (u > tol) & (u < 1 - tol) & (v > tol) & (v < 1 - tol)
    node = (y * cols + x)[hit]
    order = np.argsort(node, kind="stable")  # stable: cells keep their index order per node
    node, cell_hit = node[order], cell[hit][order]
    first = np.ones(len(node), dtype=bool)
    first[1:] = node[1:] != node[:-1]
    uv = np.stack([np.clip(u[hit][order], 0, 1), np.clip(v[hit][order], 0, 1)], axis=1)[first]
    src = cells.source_origin[cell_hit[first]] + cells.cell_size * uv
    map_xy = np.full((rows, cols, 2), SENTINEL, dtype=np.float32)
    map_xy.reshape(-1, 2)[node[first]] = src
    inside = np.bincount((y * cols + x)[strict], minlength=rows * cols)
    return BandMaps(map_xy, int(np.count_nonzero(inside > 1)))


def _inverse(cells: CellSet, cell: np.ndarray, x: np.ndarray, y: np.ndarray):
    """``(u, v)`` of the points ``(x, y)`` in the cells ``cell`` (NaN where there is none).

    Convex, well-conditioned cells (:attr:`CellSet.fast`) take the closed form of
    :mod:`asapcore.rendering._raster` in float64 on contiguous per-coordinate arrays (numpy is
    several times slower on the strided (n, 2) views a general routine works on); the others
    :func:`~asapcore.transforms.grid_warp.inverse_bilinear`.
    """
    p0, e, f, g, cef = cells._cell_terms
    fast = cells.fast[cell]

    def per(a):
        return np.ascontiguousarray(a).take(cell)

    hx, hy = x - per(p0[:, 0]), y - per(p0[:, 1])
    ex, ey, fx, fy, gx, gy = (per(a) for a in (e[:, 0], e[:, 1], f[:, 0], f[:, 1], g[:, 0], g[:, 1]))
    c = per(cef)
    hg = hx * gy - hy * gx
    k1 = c + hg
    k0 = hx * ey - hy * ex
    k2 = gx * fy - gy * fx
    m1 = c - hg
    m0 = fx * hy - fy * hx
    with np.errstate(invalid="ignore", divide="ignore"):
        jac = np.sqrt(np.maximum(k1 * k1 - 4.0 * k2 * k0, 0.0))
        v = -2.0 * k0 / (jac + k1)
        u = -2.0 * m0 / (jac + m1)
    slow = np.flatnonzero(~fast)
    if len(slow):
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            u[slow], v[slow] = inverse_bilinear(np.asarray(cells.quads, dtype=float)[cell[slow]],
                                                np.stack([x[slow], y[slow]], axis=1))
    return u, v


# --- the grid warp's preview ----------------------------------------------------------------
def _extrapolated_vertices(warp: Warp, rings: int) -> np.ndarray:
    """The deformed vertices with ``rings`` extra rings, (ny + 1 + 2r, nx + 1 + 2r, 2).

    Ring ``r`` continues each border cell's bilinear map linearly (``v0 + r (v0 - v1)``), so an
    extra cell is the border cell's own map extended beyond the grid.
    """
    g = warp.grid
    v = warp.vertices.reshape(g.ny + 1, g.nx + 1, 2)
    r = np.arange(1, rings + 1, dtype=float)[:, None, None]

    def extend(a, axis):
        a = np.moveaxis(a, axis, 0)
        lo = a[0] + r * (a[0] - a[1])
        hi = a[-1] + r * (a[-1] - a[-2])
        out = np.concatenate([lo[::-1], a, hi], axis=0)
        return np.moveaxis(out, 0, axis)

    return extend(extend(v, 0), 1)


def _extended_cells(warp: Warp, rings: int, shift: float, factor: float) -> CellSet:
    """The warp's cells first, then the cells of ``rings`` extrapolated rings around them."""
    g = warp.grid
    v = (_extrapolated_vertices(warp, rings) - shift) * factor
    quads = np.stack([v[:-1, :-1], v[:-1, 1:], v[1:, 1:], v[1:, :-1]], axis=2)  # (ny', nx', 4, 2)
    order, origin = _ring_layout(g.nx, g.ny, rings, tuple(g.origin), g.cell_size)
    return CellSet(quads.reshape(-1, 4, 2)[order], origin, g.cell_size)


@functools.lru_cache(maxsize=8)
def _ring_layout(nx: int, ny: int, rings: int, grid_origin: tuple, cell_size: float):
    """The order of the extended grid's cells (the grid's own first, so they win over the
    extension) and each one's source origin: the same for every frame of a drag."""
    jj, ii = np.mgrid[-rings : ny + rings, -rings : nx + rings]
    inner = (ii >= 0) & (ii < nx) & (jj >= 0) & (jj < ny)
    order = (~inner).ravel().argsort(kind="stable")
    origin = np.asarray(grid_origin) + cell_size * np.stack([ii.ravel()[order], jj.ravel()[order]], axis=1)
    order.setflags(write=False)
    origin.setflags(write=False)
    return order, origin


def _preview_rings(warp: Warp, scale: float, step: int) -> int:
    """Rings of extrapolated cells so every lattice node near the grid gets a value."""
    g = warp.grid
    v = warp.vertices.reshape(g.ny + 1, g.nx + 1, 2)
    gaps = [
        np.linalg.norm(v[0] - v[1], axis=-1), np.linalg.norm(v[-1] - v[-2], axis=-1),
        np.linalg.norm(v[:, 0] - v[:, 1], axis=-1), np.linalg.norm(v[:, -1] - v[:, -2], axis=-1),
    ]
    thinnest = max(float(min(x.min() for x in gaps)) * scale, 1e-9)
    # a pixel interpolates nodes up to step * sqrt(2) away; take twice that
    return int(min(16, max(1, math.ceil(3.0 * step / thinnest))))


def _block_inside(block: np.ndarray, box) -> bool:
    """True if every pixel a preview band interpolates from ``block`` lies inside ``box``.

    Bilinear interpolation stays in the convex hull of the nodes, so it is enough that all
    nodes do (with a margin for rounding).

    Parameters
    ----------
    block : float32 (rows, nx, 2), the lattice nodes the band interpolates.
    """
    lo = np.asarray(box[0], dtype=np.float32) + np.float32(1e-3)
    hi = np.asarray(box[1], dtype=np.float32) - np.float32(1e-3)
    return bool(np.all((block > lo) & (block < hi)))


def _band_rows(height: int, width: int, k: int) -> int:
    if _lattice == "vectorised" and height * width <= ONE_BAND_PIXELS:
        return height
    return max(k, (_SCAN_BAND_PIXELS // width) // k * k)


def preview_source(warp: Warp, height: int, width: int, scale: float, box):
    """Bands of rows and a function giving each band's preview map (float32 (rows, width, 2)),
    the lattice's overlap count (with the first band) and whether every position of the band
    is known to lie in ``box``.

    The result does not depend on the band layout.
    """
    k = PREVIEW_STEP
    offset = (k - 1) / 2 - k  # lattice node n sits at output pixel offset + k n
    shift, factor = output_frame(scale, k, offset)
    cells = _extended_cells(warp, _preview_rings(warp, scale, k), shift, factor)
    ny, nx = math.ceil(height / k) + 2, math.ceil(width / k) + 2
    coarse = lattice_map(cells, ny, nx) if _lattice == "vectorised" else rasterise_band(cells, 0, ny, nx)

    def band(r0: int, r1: int):
        # cv2.resize puts destination pixel X at source (X + 0.5) / k - 0.5: lattice node i0 + n
        # is output pixel offset + k (i0 + n), so destination row Y is output row Y + k (i0 - 1).
        # The block starts one node above the band and ends two below, so no row used here
        # is within half a step of the block's edge (where resize would clamp).
        i0 = r0 // k
        i1 = min(ny, -(-r1 // k) + 2)
        block = coarse.map_xy[i0:i1]
        fine = cv2.resize(block, (nx * k, (i1 - i0) * k), interpolation=cv2.INTER_LINEAR)
        top = r0 - k * (i0 - 1)
        overlap = coarse.overlap_pixels if r0 == 0 else 0
        return fine[top : top + r1 - r0, k : k + width], overlap, _block_inside(block, box)

    return bands(height, _band_rows(height, width, k)), band


def transform_preview_source(transform, height: int, width: int, scale: float, rows: int):
    """As :func:`preview_source` for any transform: its ``inverse`` on a lattice every
    ``PREVIEW_STEP`` output pixels, upsampled."""
    k = PREVIEW_STEP
    # node n sits at output pixel (k - 1) / 2 - k + k n, so cv2.resize by k puts output pixel
    # X at node row/column X + k after the resize; one node of margin on each side
    ny, nx = math.ceil(height / k) + 2, math.ceil(width / k) + 2
    xs = (k - 1) / 2 - k + k * np.arange(nx)
    ys = (k - 1) / 2 - k + k * np.arange(ny)
    q = np.stack(np.meshgrid((xs + 0.5) / scale - 0.5, (ys + 0.5) / scale - 0.5), axis=-1).reshape(-1, 2)
    coarse = np.asarray(transform.inverse(q), dtype=np.float32).reshape(ny, nx, 2)
    coarse = np.nan_to_num(coarse, nan=SENTINEL, posinf=SENTINEL, neginf=SENTINEL)
    fine = cv2.resize(coarse, (nx * k, ny * k), interpolation=cv2.INTER_LINEAR)[k : k + height, k : k + width]

    def preview_band(r0: int, r1: int):
        return fine[r0:r1], 0, False

    return bands(height, rows), preview_band
