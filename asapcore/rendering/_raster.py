"""Scan conversion of deformed grid cells and the per-pixel inverse bilinear map.

Everything here works in *output pixel coordinates*: output pixel ``(col, row)`` has its centre
at the integer point ``(col, row)``.  The caller transforms the deformed quads into this frame
first; the inverse bilinear coordinates ``(u, v)`` of a point do not change under that affine
change of frame, so the source position found here is the one of the reference-frame point.

Coverage rule
-------------
A pixel belongs to a convex cell when its centre lies in the half-open set
``x_left(row) <= col < x_right(row)``, ``y_top <= row < y_bottom`` (a top-left rule).  The
crossing of an edge with a row is computed from the edge's endpoints in a canonical order, so two
cells sharing an edge get the same float and tile a row with neither gap nor double cover.
Folded cells (corner Jacobian <= 0) have no polygon as their image; their pixels are found by
inverting the bilinear map over their bounding box.  Where cells overlap, the cell that comes
first in the cell list (lowest index) is drawn.

Fast path
---------
For a strictly convex cell with corners ``p0..p3`` (TL, TR, BR, BL) write ``e = p1 - p0``,
``f = p3 - p0``, ``g = p0 - p1 + p2 - p3`` and ``h = p - p0``.  ``v`` solves
``k2 v^2 + k1 v + k0 = 0`` with ``k2 = g x f``, ``k1 = e x f + h x g``, ``k0 = h x e``; ``u`` solves
``m2 u^2 + m1 u + m0 = 0`` with ``m2 = e x g``, ``m1 = e x f - h x g``, ``m0 = f x h``.  For a
point inside a positively oriented convex cell each quadratic changes sign from - to + across
[0, 1] once, so its root is where its derivative is ``+sqrt(disc)``; both derivatives equal the
Jacobian ``J(u, v)`` of the cell's map there.  Hence ``J = sqrt(k1^2 - 4 k2 k0)``,
``v = -2 k0 / (J + k1)`` and ``u = -2 m0 / (J + m1)``: one square root and no cancellation
while ``k1, m1 > 0`` and ``J`` stays away from 0.  ``k1``, ``m1`` are affine in ``p`` and ``J`` is
affine in ``(u, v)``, so checking the four corners proves these on the whole cell (:attr:`CellSet.fast`);
other cells take the float64 path.

Along a run of pixels of one cell in one row every coefficient is affine in the column.  Runs
are cut into chunks of 16 pixels (and the rest into chunks of 4) laid out as the columns of an
(L, n_chunks) array: each of the ~17 float32 operations per pixel then broadcasts per-chunk
constants along a long axis, with no per-pixel gather, and the columns are measured from the
chunk's first pixel, which keeps float32 accurate (about 1e-4 px at 6000 px).  The chunks are
evaluated in blocks that fit in the core's cache and scattered into the band's map.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..transforms.grid_warp import inverse_bilinear

__all__ = ["CellSet", "BandMaps", "rasterise_band", "SENTINEL"]

#: source coordinate given to pixels no cell covers: far outside any photo, exact in float32
SENTINEL = -1.0e6
#: cells whose k1, m1 or Jacobian drops below this fraction of e x f (of the largest corner
#: Jacobian) somewhere take the float64 path
_CONDITION_MARGIN = 0.1
#: the per-chunk constants, in this order (see ``_cell_constants``)
_N_CONST = 10


def _cross(ax, ay, bx, by):
    return ax * by - ay * bx


@dataclass(frozen=True, eq=False)
class CellSet:
    """Deformed cells in output pixel coordinates, with where each one comes from.

    Parameters
    ----------
    quads : ndarray of shape (m, 4, 2)
        Corners TL, TR, BR, BL of each cell in output pixel coordinates.  Cells earlier in the
        list win where cells overlap.
    source_origin : ndarray of shape (m, 2)
        Moving-photo position of each cell's corner ``(u, v) = (0, 0)``.
    cell_size : float
        Side of a source cell in moving-photo pixels; source = origin + cell_size * (u, v).
    """

    quads: np.ndarray
    source_origin: np.ndarray
    cell_size: float

    def prepare(self) -> CellSet:
        """Compute the per-cell tables now (before bands are rasterised on several threads)."""
        for _ in (self.folded, self.fast, self._constants, self._rows, self._edges):
            pass
        return self

    @cached_property
    def _corners(self):
        """x and y of the corners TL, TR, BR, BL, float64 (4, m) each."""
        q = np.asarray(self.quads, dtype=float)
        return np.ascontiguousarray(q[:, :, 0].T), np.ascontiguousarray(q[:, :, 1].T)

    @cached_property
    def _jacobians(self):
        """Corner Jacobian determinants (4, m), as :func:`asapcore.transforms.grid_warp.corner_jacobians`."""
        x, y = self._corners
        nxt, prv = [1, 2, 3, 0], [3, 0, 1, 2]
        return _cross(x[nxt] - x, y[nxt] - y, x[prv] - x, y[prv] - y)

    @cached_property
    def folded(self) -> np.ndarray:
        """Bool (m,): cells whose bilinear map is not orientation preserving everywhere."""
        jac = self._jacobians
        scale = np.maximum(np.abs(jac).max(axis=0), 1e-300)
        return ~(jac.min(axis=0) > 1e-12 * scale)

    @cached_property
    def _cell_terms(self):
        """``p0, e, f, g`` of each cell, (m, 2) each, and ``e x f``, (m,)."""
        q = self.quads
        p0 = q[:, 0]
        e = q[:, 1] - p0
        f = q[:, 3] - p0
        g = p0 - q[:, 1] + q[:, 2] - q[:, 3]
        cef = _cross(e[:, 0], e[:, 1], f[:, 0], f[:, 1])
        return p0, e, f, g, cef

    @cached_property
    def fast(self) -> np.ndarray:
        """Bool (m,): convex cells the float32 closed form handles (see module notes)."""
        p0, e, f, g, cef = self._cell_terms
        a = _cross(e[:, 0], e[:, 1], g[:, 0], g[:, 1])  # h x g at the TR corner
        b = _cross(f[:, 0], f[:, 1], g[:, 0], g[:, 1])  # h x g at the BL corner
        worst = np.maximum(np.maximum(np.abs(a), np.abs(b)), np.abs(a + b))
        ok = worst <= (1.0 - _CONDITION_MARGIN) * cef
        # the discriminant is J(u, v)^2 >= (smallest corner Jacobian)^2: keep it far from 0
        jac = self._jacobians
        ok &= jac.min(axis=0) >= _CONDITION_MARGIN * jac.max(axis=0)
        return ok & ~self.folded

    @cached_property
    def _constants(self):
        return _cell_constants(self)

    @cached_property
    def _rows(self):
        """First and one-past-last output row each cell can cover, int64 (m,) each."""
        y = self._corners[1]
        lo = np.ceil(y.min(axis=0))
        hi = np.floor(y.max(axis=0)) + 1
        return lo.astype(np.int64), hi.astype(np.int64)

    @cached_property
    def _edges(self):
        """Per edge and cell: canonical start x and y, end y, dx / dy; each (4, m)."""
        xa, ya = self._corners
        nxt = [1, 2, 3, 0]
        xb, yb = xa[nxt], ya[nxt]
        # canonical order: the endpoint with smaller (y, x) first, so that both cells sharing
        # an edge compute its crossings from identical operands
        swap = (ya > yb) | ((ya == yb) & (xa > xb))
        x0, y0 = np.where(swap, xb, xa), np.where(swap, yb, ya)
        x1, y1 = np.where(swap, xa, xb), np.where(swap, ya, yb)
        dy = y1 - y0
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.where(dy > 0, (x1 - x0) / dy, 0.0)
        return x0, y0, y1, slope


@dataclass
class BandMaps:
    """Source positions of one band of output rows.

    Attributes
    ----------
    map_xy : ndarray of shape (rows, width, 2), float32
        Moving-photo position of each pixel; ``SENTINEL`` where no cell covers it.
    overlap_pixels : int
        Pixels of the band covered by more than one cell.
    """

    map_xy: np.ndarray
    overlap_pixels: int


def _spans(cells: CellSet, row0: int, row1: int, width: int):
    """Horizontal runs of pixel centres inside each non-folded cell, rows ``row0..row1-1``.

    Returns
    -------
    cell, row, start, stop : int64 ndarrays of shape (s,), non-empty runs only
        ``start <= col < stop`` of output row ``row`` lies in cell ``cell``.
    """
    lo, hi = cells._rows
    lo = np.clip(lo, row0, row1)
    hi = np.clip(hi, row0, row1)
    count = np.where(cells.folded, 0, np.maximum(hi - lo, 0))
    which = np.flatnonzero(count)
    count = count[which]
    total = int(count.sum())
    if total == 0:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, empty, empty
    cell = np.repeat(which, count)
    first = np.repeat(np.cumsum(count) - count, count)
    row = np.repeat(lo[which], count) + (np.arange(total) - first)
    r = row.astype(float)
    xa, ya, yb, slope = cells._edges
    x_left = np.full(total, np.inf)
    x_right = np.full(total, -np.inf)
    for k in range(4):
        ya_k = ya[k][cell]
        inside = (ya_k <= r) & (r < yb[k][cell])
        x = (r - ya_k) * slope[k][cell] + xa[k][cell]
        np.minimum(x_left, np.where(inside, x, np.inf), out=x_left)
        np.maximum(x_right, np.where(inside, x, -np.inf), out=x_right)
    start = np.clip(np.ceil(x_left), 0, width)
    stop = np.clip(np.ceil(x_right), 0, width)
    keep = stop > start  # rows without crossings have start = width, stop = 0
    return cell[keep], row[keep], start[keep].astype(np.int64), stop[keep].astype(np.int64)


def _sort_runs(row, start, row0):
    """Order of runs by (row, start): two stable radix passes on 16-bit keys when possible."""
    rel = row - row0
    if len(rel) and rel.max() < 65536 and start.max() < 65536:
        o1 = np.argsort(start.astype(np.uint16), kind="stable")
        o2 = np.argsort(rel[o1].astype(np.uint16), kind="stable")
        return o1[o2]
    return np.lexsort((start, rel))


def _cell_constants(cells: CellSet):
    """Per-cell tables of the fast path's constants.

    With ``col`` and ``row`` output pixel coordinates, the constants of a pixel are
    ``base[:, c] + row * per_row[:, c]`` then ``A += B col``, ``C += D col``, ``F += G col``:

    ``k1 = A + B col``, ``-2 k0 cs = C + D col``, ``Q = 2 k2 / cs``, ``E = 2 e x f`` (so that
    ``m1 = E - k1``), ``-2 m0 cs = F + G col``, ``(SX, SY)`` the source of ``(u, v) = 0``; then
    ``J = sqrt(k1^2 + Q (C + D col))``, ``v cs = (C + D col) / (J + k1)`` and
    ``u cs = (F + G col) / (J + m1)``.

    Returns
    -------
    base : float64 (10, m) rows A, B, C, D, Q, E, F, G, SX, SY.
    per_row : float64 (3, m), the row coefficients of A, C and F.
    """
    p0, e, f, g, cef = cells._cell_terms
    cs = cells.cell_size
    px, py = p0[:, 0], p0[:, 1]
    base = np.empty((_N_CONST, len(cef)))
    # k1 = e x f + (col - px) gy - (row - py) gx
    base[0] = cef - px * g[:, 1] + py * g[:, 0]
    base[1] = g[:, 1]
    # -2 k0 = -2 ((col - px) ey - (row - py) ex)
    base[2] = 2.0 * cs * (px * e[:, 1] - py * e[:, 0])
    base[3] = -2.0 * cs * e[:, 1]
    base[4] = 2.0 * _cross(g[:, 0], g[:, 1], f[:, 0], f[:, 1]) / cs
    base[5] = 2.0 * cef
    # -2 m0 = 2 ((col - px) fy - (row - py) fx)
    base[6] = -2.0 * cs * (px * f[:, 1] - py * f[:, 0])
    base[7] = 2.0 * cs * f[:, 1]
    base[8] = cells.source_origin[:, 0]
    base[9] = cells.source_origin[:, 1]
    per_row = np.stack([-g[:, 0], 2.0 * cs * e[:, 0], -2.0 * cs * f[:, 0]])
    return base, per_row


def _run_constants(cells: CellSet, cell, row, col0) -> np.ndarray:
    """Constants of runs starting at ``(col0, row)`` in ``cell``, float32 (10, n).

    Columns are then measured from the run's first pixel: the offsets stay small, which keeps
    the float32 evaluation accurate however far the cell is from the origin.
    """
    base, per_row = cells._constants
    out = np.take(base, cell, axis=1)
    r = row.astype(float)
    c = col0.astype(float)
    out[0] += per_row[0, cell] * r + out[1] * c
    out[2] += per_row[1, cell] * r + out[3] * c
    out[6] += per_row[2, cell] * r + out[7] * c
    return out.astype(np.float32)


def _chunk_constants(run_const: np.ndarray, owner: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """Constants of chunks starting ``shift`` pixels into run ``owner``, float32 (10, n)."""
    out = np.take(run_const, owner, axis=1)
    s = shift.astype(np.float32)
    out[0] += out[1] * s
    out[2] += out[3] * s
    out[6] += out[7] * s
    return out


def _closed_form(const: np.ndarray, offset: np.ndarray, out_xy: np.ndarray, work: np.ndarray) -> None:
    """Evaluate the fast path on chunks of pixels.

    Both quadratics have the same root derivative, the Jacobian ``J(u, v)`` of the cell's map
    at the solution, so one square root serves both.

    Parameters
    ----------
    const : float32 array of shape (10, n), the constants of each chunk.
    offset : float32 array of shape (L, 1), the pixel's column within its chunk.
    out_xy : float32 array of shape (L, n, 2), receives the source position of pixel ``j`` of
        chunk ``k`` at ``[j, k]``.
    work : float32 array of shape (4, L, n), scratch space.
    """
    A, B, C, D, Q, E, F, G, SX, SY = const
    k1, kv, jac, t = work
    np.multiply(B, offset, out=k1)
    k1 += A
    np.multiply(D, offset, out=kv)
    kv += C  # -2 k0 cs
    np.multiply(Q, kv, out=jac)
    np.multiply(k1, k1, out=t)
    jac += t
    np.sqrt(jac, out=jac)  # >= (smallest corner Jacobian)^2 inside a fast cell (CellSet.fast)
    np.add(jac, k1, out=t)
    np.divide(kv, t, out=kv)  # v cs
    np.add(SY, kv, out=out_xy[..., 1])
    np.subtract(jac, k1, out=jac)
    jac += E  # J + m1
    np.multiply(G, offset, out=kv)
    kv += F  # -2 m0 cs
    np.divide(kv, jac, out=kv)  # u cs
    np.add(SX, kv, out=out_xy[..., 0])


#: chunks evaluated at once: the working set stays in the core's cache
_BLOCK_PIXELS = 1 << 15


def _evaluate_chunks(const, flat0, length, size: int, map_flat) -> None:
    """Evaluate chunks of at most ``size`` pixels, sorted by decreasing ``length``, and write
    them into ``map_flat`` (complex64 view of the band's (x, y) map)."""
    n = len(flat0)
    if n == 0:
        return
    offset = np.arange(size, dtype=np.float32)[:, None]
    block = max(1, _BLOCK_PIXELS // size)
    work = np.empty((4, size, min(block, n)), dtype=np.float32)
    xy = np.empty((size, min(block, n), 2), dtype=np.float32)
    xy_c = xy.view(np.complex64)[..., 0]
    # chunks at least j + 1 long form a prefix (the order is by decreasing length)
    longer = np.bincount(length, minlength=size + 1)[::-1].cumsum()[::-1]
    for b0 in range(0, n, block):
        b1 = min(b0 + block, n)
        m = b1 - b0
        with np.errstate(invalid="ignore", divide="ignore"):
            # a chunk's tail beyond its run lies outside the cell and may give NaN; unused
            _closed_form(const[:, b0:b1], offset, xy[:, :m], work[:, :, :m])
        for j in range(size):
            stop = min(int(longer[j + 1]), b1)
            if stop <= b0:
                break
            map_flat[flat0[b0:stop] + j] = xy_c[j, : stop - b0]


def _fast_path(cells: CellSet, cell, row, start, stop, flat0, map_flat: np.ndarray, chunk: int) -> None:
    """Write the fast-path source positions of non-overlapping runs into ``map_flat``.

    A run is cut into whole chunks of ``chunk`` pixels and a remainder cut into chunks of
    ``chunk // 4``; each kind is laid out as the columns of an (L, n_chunks) array, so every
    per-pixel operation broadcasts per-chunk constants along a long axis and no per-pixel
    gather is needed, while padding wastes at most ``chunk // 4 - 1`` pixels per run.
    """
    length = stop - start
    run_const = _run_constants(cells, cell, row, start)
    small = max(1, chunk // 4)
    whole = length // chunk
    rest = length - whole * chunk
    # whole chunks
    total = int(whole.sum())
    owner = np.repeat(np.arange(len(cell)), whole)
    shift = (np.arange(total) - np.repeat(np.cumsum(whole) - whole, whole)) * chunk
    _evaluate_chunks(_chunk_constants(run_const, owner, shift), flat0[owner] + shift,
                     np.full(total, chunk), chunk, map_flat)
    # the remainders, in chunks of `small`
    parts = -(-rest // small)
    total = int(parts.sum())
    owner = np.repeat(np.arange(len(cell)), parts)
    shift = whole[owner] * chunk + (np.arange(total) - np.repeat(np.cumsum(parts) - parts, parts)) * small
    c_len = np.minimum(length[owner] - shift, small)
    order = np.argsort(small - c_len.astype(np.int16), kind="stable")
    owner, shift, c_len = owner[order], shift[order], c_len[order]
    _evaluate_chunks(_chunk_constants(run_const, owner, shift), flat0[owner] + shift,
                     c_len, small, map_flat)


def _general_candidates(cells: CellSet, runs_cell, runs_row, runs_start, runs_stop, row0, row1, width):
    """Pixels of the slow cells (folded, ill-conditioned or overlapping) with their (u, v).

    Returns
    -------
    pix : int64 (n,), flat index in the band
    cell : int64 (n,)
    u, v : float64 (n,)
    """
    pix_parts, cell_parts, pts_parts = [], [], []
    # runs of convex cells: every pixel is inside, the inverse only has to be computed
    if len(runs_cell):
        length = runs_stop - runs_start
        total = int(length.sum())
        first = np.repeat(np.cumsum(length) - length, length)
        col = np.repeat(runs_start, length) + (np.arange(total) - first)
        row = np.repeat(runs_row, length)
        pix_parts.append((row - row0) * width + col)
        cell_parts.append(np.repeat(runs_cell, length))
        pts_parts.append(np.stack([col, row], axis=1).astype(float))
    # folded cells: try every pixel of the bounding box
    for c in np.flatnonzero(cells.folded):
        q = cells.quads[c]
        x0 = max(int(np.ceil(q[:, 0].min())), 0)
        x1 = min(int(np.floor(q[:, 0].max())), width - 1)
        y0 = max(int(np.ceil(q[:, 1].min())), row0)
        y1 = min(int(np.floor(q[:, 1].max())), row1 - 1)
        if x1 < x0 or y1 < y0:
            continue
        rr, cc = np.mgrid[y0 : y1 + 1, x0 : x1 + 1]
        pix_parts.append(((rr - row0) * width + cc).ravel())
        cell_parts.append(np.full(rr.size, c, dtype=np.int64))
        pts_parts.append(np.stack([cc.ravel(), rr.ravel()], axis=1).astype(float))
    if not pix_parts:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty, np.zeros(0), np.zeros(0)
    pix = np.concatenate(pix_parts)
    cell = np.concatenate(cell_parts)
    pts = np.concatenate(pts_parts)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        u, v = inverse_bilinear(cells.quads[cell], pts)
    tol = 1e-9
    hit = (u >= -tol) & (u <= 1 + tol) & (v >= -tol) & (v <= 1 + tol)
    # pixels of convex runs are inside by construction; only the folded ones are filtered
    hit |= ~cells.folded[cell] & np.isfinite(u) & np.isfinite(v)
    return pix[hit], cell[hit], np.clip(u[hit], 0, 1), np.clip(v[hit], 0, 1)


def rasterise_band(cells: CellSet, row0: int, row1: int, width: int, chunk: int = 16) -> BandMaps:
    """Source position of every pixel of output rows ``row0 .. row1 - 1``.

    Parameters
    ----------
    cells : the deformed cells in output pixel coordinates.
    row0, row1 : the band's rows.
    width : output width in pixels.
    chunk : pixels per chunk of the fast path (any value gives the same result).

    Returns
    -------
    BandMaps with ``map_xy`` of shape (row1 - row0, width, 2).
    """
    rows = row1 - row0
    cell, row, start, stop = _spans(cells, row0, row1, width)
    order = _sort_runs(row, start, row0)
    cell, row, start, stop = cell[order], row[order], start[order], stop[order]
    flat0 = (row - row0) * width + start
    flat1 = flat0 + (stop - start)
    # sorted by start, a run overlapping an earlier one starts before the largest end so far,
    # and a run overlapping a later one overlaps the next one
    clash = np.zeros(len(cell), dtype=bool)
    if len(cell) > 1:
        reach = np.maximum.accumulate(flat1)
        clash[1:] = flat0[1:] < reach[:-1]
        clash[:-1] |= flat1[:-1] > flat0[1:]
    slow = clash | ~cells.fast[cell]
    fast = ~slow
    map_xy = np.full((rows, width, 2), SENTINEL, dtype=np.float32)
    map_flat = map_xy.reshape(-1).view(np.complex64)
    _fast_path(cells, cell[fast], row[fast], start[fast], stop[fast], flat0[fast], map_flat, chunk)

    overlap = 0
    if slow.any() or cells.folded.any():
        pix, cand, u, v = _general_candidates(cells, cell[slow], row[slow], start[slow], stop[slow], row0, row1, width)
        if len(pix):
            f_cell, f0, f1 = cell[fast], flat0[fast], flat1[fast]
            n = len(f_cell)
            # fast-path owner of each candidate pixel (len(quads) when none)
            k = np.searchsorted(f0, pix, side="right") - 1
            kk = np.clip(k, 0, max(n - 1, 0))
            if n:
                covered = (k >= 0) & (pix < f1[kk])
                owner = np.where(covered, f_cell[kk], len(cells.quads))
            else:
                covered = np.zeros(len(pix), dtype=bool)
                owner = np.full(len(pix), len(cells.quads))
            order = np.lexsort((cand, pix))
            pix, cand, u, v, owner, covered = (a[order] for a in (pix, cand, u, v, owner, covered))
            first = np.r_[True, pix[1:] != pix[:-1]]
            multiplicity = np.bincount(np.cumsum(first) - 1) + covered[first]
            overlap = int(np.count_nonzero(multiplicity > 1))
            # lowest index wins: the first candidate of a pixel, unless the fast cell is lower
            win = first & (cand < owner)
            pix, cand, u, v = pix[win], cand[win], u[win], v[win]
            src = cells.source_origin[cand] + cells.cell_size * np.stack([u, v], axis=1)
            map_xy.reshape(-1, 2)[pix] = src.astype(np.float32)
    return BandMaps(map_xy, overlap)
