"""No collapse: when the rows fix no scale, one more row holds the warp's scale.

If the only similarities ``x(z) = t + s z`` that meet every row are the photo shrunk to a
point, the least energy (zero) is a collapse (two converging ``vertical`` lines with a free
border).  Then the row ``n_s^T delta = 0`` holds the warp's component along the scaling
motion ``n_s`` at the identity's, at the cost of one sparse solve ``K^-1 n_s`` per Warper.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .constraints import CompiledConstraint
from .guards import VISIBLE_PX

__all__ = ["collapses"]

#: where a compiled constraint keeps its rows (in its own ``__dict__``, as a cached_property
#: would: the Warper keeps its compiled constraints while they are in use, and a drag that
#: changes one of 24 built the other 23 again every frame)
_CACHE_KEY = "_similarity_rows"


def _similarity_rows(cc: CompiledConstraint) -> np.ndarray:
    """The rows ``T`` of one constraint acting on the similarity parameters ``(t, s)``.

    Sample ``p`` moves by ``t + s p`` (``s`` complex): per sample the (2, 4) block
    ``[[1, 0, p_x, -p_y], [0, 1, p_y, p_x]]``, filled in place (building it with ``np.c_``
    per constraint cost 1.5 ms of a 4 ms drag frame on the demo's 24 lines).
    """
    cached = cc.__dict__.get(_CACHE_KEY)
    if cached is not None:
        return cached
    p = cc.samples
    basis = np.zeros((len(p), 2, 4))
    basis[:, 0, 0] = 1.0
    basis[:, 1, 1] = 1.0
    basis[:, :, 2] = p
    basis[:, 0, 3] = -p[:, 1]
    basis[:, 1, 3] = p[:, 0]
    rows = cc.T @ basis.reshape(-1, 4)
    rows.setflags(write=False)
    cc.__dict__[_CACHE_KEY] = rows
    return rows


def collapses(compiled: Sequence[CompiledConstraint]) -> bool:
    """Whether the only similarities that meet every row shrink the photo to one point.

    A similarity ``x(z) = t + s z`` meets the rows when ``G theta = d`` for ``theta =
    (t, s)``.  If the photo shrunk to a point (``s = 0``) is among the solutions and no
    solution has ``s != 0``, the least energy (zero) is only reached by collapsing: the
    rows fix no scale (two converging ``vertical`` lines, an ``on-line`` line alone).  When
    a non-degenerate similarity meets them (one point, one vertical line), the least-motion
    tie-break already picks it.
    """
    G = np.concatenate([_similarity_rows(cc) for cc in compiled])
    d = np.concatenate([cc.d for cc in compiled])
    scale = max(1.0, float(np.abs(G).max()))
    theta, *_ = np.linalg.lstsq(G, d, rcond=None)
    if float(np.abs(G @ theta - d).max()) > VISIBLE_PX:
        return False  # no similarity meets the rows: they fix the shape, not only its scale
    # full matrices only with fewer than 4 rows (vt must be 4 x 4): the full U of a tall G is
    # (rows x rows), 703^2 at 201^2, and was computed on every solve to be thrown away
    _, sv, vt = np.linalg.svd(G, full_matrices=G.shape[0] < 4)
    rank = int(np.sum(sv > 1e-9 * scale))
    free = vt[rank:]  # (4 - rank, 4): similarity parameters the rows leave free
    if free.shape[0] and float(np.abs(free[:, 2:]).max()) > 1e-9:
        return False  # a free direction changes s: a non-degenerate solution exists
    # every solution has the same s; collapse if that s is 0 (theta is minimum-norm)
    return float(np.hypot(theta[2], theta[3])) <= 1e-9
