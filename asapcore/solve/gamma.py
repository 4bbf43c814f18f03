"""The Green's-function cache: entries of ``K^-1`` between the vertices constraints touch.

``Gamma`` holds ``K^-1`` between both coordinates of every vertex some sample touches (one
sparse solve per new vertex; ``K^-1`` commutes with the quarter turn when the border keeps
that symmetry, so one column gives two).  From it come the sample-space blocks
``C0_k K^-1 C0_l^T`` of each pair of constraints, kept by their moving-side geometry: a
reference-side edit needs none of them anew.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from .constraints import CompiledConstraint
from .rows import Samples

__all__ = ["GreensCache"]


class GreensCache:
    """``Gamma`` and the ``A0`` blocks of one Warper.

    Parameters
    ----------
    n : the grid's vertex count.
    j_symmetric : whether ``K^-1`` commutes with the quarter turn (the held coordinates are
        the same for x and y).
    solve_full : ``rhs -> K^-1 rhs`` over all ``2n`` coordinates (zero on held ones).
    """

    def __init__(self, n: int, j_symmetric: bool, solve_full: Callable[[np.ndarray], np.ndarray]):
        self.n = n
        self.j_symmetric = j_symmetric
        self.solve_full = solve_full
        self.slot: dict[int, int] = {}  # vertex -> its position in Gamma (two rows each)
        self.gamma = np.zeros((0, 0))
        #: bumped whenever Gamma is rebuilt (every slot changes)
        self.epoch = 0
        #: Gamma was rebuilt since the last ``A0``
        self.reset = False
        self.blocks: dict[tuple, np.ndarray] = {}  # (moving key k, moving key l) -> C0_k K^-1 C0_l^T
        self.full: dict[tuple, np.ndarray] = {}  # the last geometry's whole A0 (a drag keeps it)
        self.keys: tuple | None = None  # that geometry

    def ensure(self, vertices: np.ndarray, max_vertices: int, chunk: int) -> int:
        """Add Green's-function entries for vertices not yet in ``Gamma``; returns the count.

        Past ``max_vertices`` Gamma and every block built from it are dropped and rebuilt for
        ``vertices`` alone; the solves run ``chunk`` vertices at a time.
        """
        new = [int(v) for v in np.unique(vertices) if int(v) not in self.slot]
        if not new:
            return 0
        if len(self.slot) + len(new) > max_vertices:
            self.slot.clear()
            self.gamma = np.zeros((0, 0))
            self.blocks.clear()
            self.full.clear()
            self.reset = True
            self.epoch += 1
            new = [int(v) for v in np.unique(vertices)]
        n = self.n
        old = len(self.slot)
        total = old + len(new)
        cap = self.gamma.shape[0] // 2
        if total > cap:
            grown = np.zeros((2 * max(total, 2 * cap, 64),) * 2)
            grown[: 2 * old, : 2 * old] = self.gamma[: 2 * old, : 2 * old]
            self.gamma = grown
        for k, v in enumerate(new):
            self.slot[v] = old + k
        verts = np.fromiter(self.slot.keys(), dtype=np.int64, count=total)
        slots = np.fromiter(self.slot.values(), dtype=np.int64, count=total)
        gamma_rows = np.empty(2 * total, dtype=np.int64)
        gamma_rows[0::2], gamma_rows[1::2] = 2 * slots, 2 * slots + 1
        dof_rows = np.empty(2 * total, dtype=np.int64)
        dof_rows[0::2], dof_rows[1::2] = verts, verts + n
        # in chunks: a dense right-hand side per vertex is 2n doubles (1.3 MB at 201^2)
        for lo in range(0, len(new), chunk):
            part = np.asarray(new[lo : lo + chunk])
            k = len(part)
            cols = np.empty((2 * n, 2 * k))
            if self.j_symmetric:
                rhs = np.zeros((2 * n, k))
                rhs[part, np.arange(k)] = 1.0
                colx = self.solve_full(rhs)
                cols[:, 0::2] = colx
                cols[:, 1::2] = np.concatenate([-colx[n:], colx[:n]])  # J colx
            else:
                rhs = np.zeros((2 * n, 2 * k))
                rhs[part, 2 * np.arange(k)] = 1.0
                rhs[part + n, 2 * np.arange(k) + 1] = 1.0
                cols = self.solve_full(rhs)
            new_idx = np.arange(2 * (old + lo), 2 * (old + lo + k))
            block = cols[dof_rows]  # (2 total, 2 k): entries at every kept vertex
            self.gamma[np.ix_(gamma_rows, new_idx)] = block
            self.gamma[np.ix_(new_idx, gamma_rows)] = block.T
        return len(new)

    def index(self, smp: Samples) -> np.ndarray:
        """Rows of Gamma for the coordinates ``smp`` touches."""
        # slots only change when Gamma is rebuilt: keep the index with the samples until then
        if smp.gamma_epoch == self.epoch and smp.gamma_index is not None:
            return smp.gamma_index
        slots = np.array([self.slot[int(v)] for v in smp.vertices])
        out = np.empty(2 * len(slots), dtype=np.int64)
        out[0::2], out[1::2] = 2 * slots, 2 * slots + 1
        smp.gamma_index, smp.gamma_epoch = out, self.epoch
        return out

    def current(self, keys: tuple) -> bool:
        """Whether every vertex of the geometry ``keys`` is in Gamma already (the last one's)."""
        return keys == self.keys and not self.reset

    def sample_matrix(self, keys: tuple, compiled: Sequence[CompiledConstraint], smps: Sequence[Samples]
                      ) -> tuple[np.ndarray, int, bool]:
        """``C0 K^-1 C0^T`` on every sample coordinate, from blocks kept by moving geometry.

        Returns the matrix, how many blocks were computed afresh, and whether the geometry
        differs from the last one (then blocks of constraints no longer present are dropped).
        """
        a0_full = self.full.get(keys)
        if a0_full is not None:
            return a0_full, 0, False
        fresh = 0
        gidx = [self.index(s) for s in smps]
        sizes0 = [2 * len(cc.samples) for cc in compiled]
        off0 = np.concatenate([[0], np.cumsum(sizes0)]).astype(int)
        a0_full = np.empty((off0[-1], off0[-1]))
        start: dict[int, int] = {}
        row_k = np.zeros((0, 0))
        for k in range(len(compiled)):
            missing = [l for l in range(k, len(compiled)) if (keys[k], keys[l]) not in self.blocks]
            if missing:
                # one gather of Gamma for constraint k against every partner it lacks
                cols = np.concatenate([gidx[l] for l in missing])
                row_k = smps[k].Wd @ self.gamma[np.ix_(gidx[k], cols)]
                start = dict(zip(missing, np.cumsum([0] + [len(gidx[l]) for l in missing[:-1]])))
            for l in range(k, len(compiled)):
                key = (keys[k], keys[l])
                blk = self.blocks.get(key)
                if blk is None:
                    c0 = start[l]
                    blk = row_k[:, c0 : c0 + len(gidx[l])] @ smps[l].Wd.T
                    self.blocks[key] = blk
                    fresh += 1
                a0_full[off0[k] : off0[k + 1], off0[l] : off0[l + 1]] = blk
                a0_full[off0[l] : off0[l + 1], off0[k] : off0[k + 1]] = blk.T
        current = {(keys[k], keys[l]) for k in range(len(keys)) for l in range(k, len(keys))}
        for stale in [kk for kk in self.blocks if kk not in current]:
            del self.blocks[stale]
        self.full = {keys: a0_full}  # the last geometry only: a drag keeps it
        self.keys = keys
        self.reset = False
        return a0_full, fresh, True
