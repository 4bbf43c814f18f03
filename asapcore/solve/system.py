"""One solve's rows, assembled: the saddle's dense blocks built on demand, and the sparse side.

A :class:`RowSystem` holds the current constraints' rows ``C`` (per constraint, on the
vertices they touch), ``B = C N`` and ``r = d - C g``, and builds only what the solve asks for:
the sparse ``T`` on every sample coordinate, ``A = T A0 T^T`` (``A0 = C0 K^-1 C0^T`` from the
Green's-function cache), ``C`` as one sparse matrix.  It also applies ``K^-1 C^T`` (the
back-substitution) and measures the rows' misses.  With the no-collapse gauge
(:meth:`add_scale_gauge`) one more row ``n_s^T delta = 0`` follows the ``mc`` constraint rows.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.sparse as sp

from .rows import Rows, Samples

__all__ = ["RowSystem"]


class RowSystem:
    """The rows of one solve (see the module's docstring).

    Parameters
    ----------
    rows, smps : each constraint's :class:`Rows` and :class:`Samples`.
    sample_counts : each constraint's number of samples.
    a0_full : ``C0 K^-1 C0^T`` on every sample coordinate.
    free_pos : position of each of the ``2n`` coordinates among the free ones (-1: held).
    N : the null-space motions (2n, nnull).
    solve_full : ``rhs -> K^-1 rhs`` over all ``2n`` coordinates.
    """

    def __init__(self, rows: Sequence[Rows], smps: Sequence[Samples], sample_counts: Sequence[int],
                 a0_full: np.ndarray, free_pos: np.ndarray, N: np.ndarray,
                 solve_full: Callable[[np.ndarray], np.ndarray]):
        self.rows = list(rows)
        self.smps = list(smps)
        self.sizes = [len(rw.rhs) for rw in self.rows]
        self.offsets = np.concatenate([[0], np.cumsum(self.sizes)]).astype(int)
        self.sample_off = np.concatenate([[0], np.cumsum([2 * s for s in sample_counts])]).astype(int)
        self.a0_full = a0_full
        self.free_pos = free_pos
        self.N = N
        self.solve_full = solve_full
        self.n = len(free_pos) // 2
        #: constraint rows; the gauge row, if any, follows them
        self.mc = int(self.offsets[-1])
        self.m = self.mc
        nnull = N.shape[1]
        if self.m:
            self.B = np.concatenate([rw.B for rw in self.rows])
            self.r = np.concatenate([rw.rhs for rw in self.rows])
        else:
            self.B, self.r = np.zeros((0, nnull)), np.zeros(0)
        self.rows_of = [rw.R for rw in self.rows]
        self.all_dofs = np.concatenate([smp.dofs for smp in self.smps]) if self.smps else np.zeros(0, dtype=np.int64)
        #: ``(n_s, K^-1 n_s, C K^-1 n_s)`` once the scale is held
        self.gauge: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._T: sp.csr_matrix | None = None
        self._A: np.ndarray | None = None
        self._Ag: np.ndarray | None = None
        self._C: sp.csr_matrix | None = None

    def T(self) -> sp.csr_matrix:
        """The sparse rows ``T`` on all sample coordinates (built only when needed)."""
        if self._T is None:
            rows, offsets, sample_off = self.rows, self.offsets, self.sample_off
            # rows of each T_k come sorted from np.nonzero, so CSR can be built directly
            per_row = np.bincount(np.concatenate([rw.t_row + offsets[k] for k, rw in enumerate(rows)]),
                                  minlength=self.mc)
            self._T = sp.csr_matrix(
                (
                    np.concatenate([rw.t_val for rw in rows]),
                    np.concatenate([rw.t_col + sample_off[k] for k, rw in enumerate(rows)]).astype(np.int32),
                    np.concatenate([[0], np.cumsum(per_row)]).astype(np.int32),
                ),
                shape=(self.mc, int(sample_off[-1])),
            )
        return self._T

    def base_A(self) -> np.ndarray:
        """``T A0 T^T`` on the constraint rows: the Schur complement's dense matrix."""
        if self._A is None:
            T = self.T()
            self._A = np.asarray(T @ (T @ self.a0_full).T)
        return self._A

    def A(self) -> np.ndarray:
        """The dense matrix of every row, the gauge row included (built only when needed)."""
        if self.gauge is None:
            return self.base_A()
        if self._Ag is None:
            n_s, y_s, cg = self.gauge
            self._Ag = np.block([[self.base_A(), cg[:, None]], [cg[None, :], np.array([[n_s @ y_s]])]])
        return self._Ag

    def A_cols(self, rows_i: np.ndarray, cols_j: np.ndarray) -> np.ndarray:
        """``A[rows_i][:, cols_j]`` off the diagonal, without building all of ``A``."""
        if self.gauge is not None:
            return self.A()[np.ix_(rows_i, cols_j)]
        if self._A is not None:
            return self._A[np.ix_(rows_i, cols_j)]
        T = self.T()
        return np.asarray(T[rows_i] @ np.asarray(T[cols_j] @ self.a0_full).T)

    def C(self) -> sp.csr_matrix:
        """The constraint rows as a sparse (mc, 2n) matrix on the free coordinates."""
        if self._C is None:
            free = self.free_pos >= 0
            rr, cc_, vv = [], [], []
            for k, smp in enumerate(self.smps):
                R = self.rows_of[k] * free[smp.dofs][None, :]
                i, j = np.nonzero(R)
                rr.append(i + self.offsets[k])
                cc_.append(smp.dofs[j])
                vv.append(R[i, j])
            self._C = sp.csr_matrix((np.concatenate(vv), (np.concatenate(rr), np.concatenate(cc_))),
                                    shape=(self.mc, 2 * self.n))
        return self._C

    def add_scale_gauge(self, n_s: np.ndarray, y_s: np.ndarray) -> None:
        """Append the row ``n_s^T delta = 0`` (``y_s = K^-1 n_s``): the no-collapse gauge."""
        cg = np.concatenate([self.rows_of[k] @ y_s[smp.dofs] for k, smp in enumerate(self.smps)])
        self.gauge = (n_s, y_s, cg)
        self.B = np.vstack([self.B, self.N.T @ n_s])
        self.r = np.r_[self.r, 0.0]
        self.m += 1

    def back_substitute(self, lam: np.ndarray, a: np.ndarray) -> np.ndarray:
        """``delta = K^-1 C^T lam + N a``: one solve with the sparse factor."""
        # C^T lam; lam is zero on dropped rows, so every row may take part
        offsets = self.offsets
        parts = [self.rows_of[k].T @ lam[offsets[k] : offsets[k + 1]] for k in range(len(self.smps))]
        rhs = np.bincount(self.all_dofs, weights=np.concatenate(parts) if parts else None, minlength=2 * self.n)
        if self.gauge is not None:
            rhs = rhs + lam[self.mc] * self.gauge[0]
        return self.solve_full(rhs.astype(float)) + self.N @ a

    def row_residual(self, delta: np.ndarray) -> np.ndarray:
        """``r - C delta``: each row's miss (px) for the displacement ``delta``."""
        out = np.empty(self.m)
        offsets, r = self.offsets, self.r
        for k, smp in enumerate(self.smps):
            out[offsets[k] : offsets[k + 1]] = r[offsets[k] : offsets[k + 1]] - self.rows_of[k] @ delta[smp.dofs]
        if self.gauge is not None:
            out[self.mc] = -(self.gauge[0] @ delta)
        return out
