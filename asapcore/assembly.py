"""Sparse assembly of the mesh energy matrix L (section 3.2) and its real form."""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .energy import square_matrix

__all__ = ["assemble", "assemble_grid", "real_form"]


def assemble(elements: np.ndarray, matrices: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Sum per-element matrices into the Hermitian ``n x n`` matrix ``L``.

    Parameters
    ----------
    elements : ndarray of shape (m, k), vertex indices of each element.
    matrices : ndarray of shape (m, k, k) or (k, k), complex: each element's ``S`` (one shared
        matrix for a uniform grid).
    n_vertices : int

    Returns
    -------
    scipy.sparse.csr_matrix of shape (n_vertices, n_vertices), complex.
    """
    el = np.asarray(elements, dtype=np.int64)
    m, k = el.shape
    s = np.asarray(matrices, dtype=complex)
    if s.shape == (k, k):
        s = np.broadcast_to(s, (m, k, k))
    if s.shape != (m, k, k):
        raise ValueError(f"matrices must have shape ({m}, {k}, {k}) or ({k}, {k})")
    rows = np.repeat(el, k, axis=1).ravel()
    cols = np.tile(el, (1, k)).ravel()
    # coo -> csr sums duplicate entries, which is exactly the accumulation of section 3.2.
    mat = sp.coo_matrix((s.reshape(-1), (rows, cols)), shape=(n_vertices, n_vertices)).tocsr()
    mat.eliminate_zeros()
    return mat


def assemble_grid(grid, alpha: float, beta: float) -> sp.csr_matrix:
    """``L(alpha, beta)`` of a square-cell :class:`~asapcore.grid.Grid`."""
    return assemble(grid.cells, square_matrix(alpha, beta), grid.n_vertices)


def real_form(hermitian: sp.spmatrix) -> sp.csr_matrix:
    """The real symmetric ``2n x 2n`` matrix ``M`` with ``h^* L h = x^T M x``.

    ``x = (Re h, Im h)`` stacked (all x coordinates, then all y coordinates).  With
    ``L = P + iQ`` (P symmetric, Q antisymmetric), ``M = [[P, -Q], [Q, P]]``.  ``M`` commutes
    with the quarter turn ``J = [[0, -I], [I, 0]]``, the real form of multiplication by ``i``.
    """
    p = hermitian.real.tocsr()
    q = hermitian.imag.tocsr()
    out = sp.bmat([[p, -q], [q, p]], format="csr")
    out.eliminate_zeros()
    return out


def grid_energy(grid, vertices: np.ndarray, alpha: float, beta: float) -> float:
    """``h^* L h`` of deformed ``vertices`` (n, 2), summed cell by cell (never negative)."""
    from .energy import FOURIER_A, FOURIER_B

    z = vertices[:, 0] + 1j * vertices[:, 1]
    q = z[grid.cells]
    return float(alpha * np.sum(np.abs(q @ FOURIER_A.conj()) ** 2) + beta * np.sum(np.abs(q @ FOURIER_B.conj()) ** 2))
