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
    """``L(alpha, beta)`` of a square-cell :class:`~asapcore.mesh.grid.Grid`."""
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


def grid_triangles(grid, diagonal: str = "TR-BL") -> np.ndarray:
    """The grid's cells split into two counter-clockwise triangles each, shape (2 n_cells, 3).

    ``"TR-BL"`` cuts along the diagonal from the top-right to the bottom-left corner (the
    Appendix's split: triangles (0, 1, i) and (1, 1+i, i)); ``"TL-BR"`` along the other one.
    """
    c = grid.cells  # TL, TR, BR, BL
    if diagonal == "TR-BL":
        tris = np.concatenate([c[:, [0, 1, 3]], c[:, [1, 2, 3]]])
    elif diagonal == "TL-BR":
        tris = np.concatenate([c[:, [0, 1, 2]], c[:, [0, 2, 3]]])
    else:
        raise ValueError("diagonal must be 'TR-BL' or 'TL-BR'")
    return tris


def assemble_triangles(vertices: np.ndarray, triangles: np.ndarray) -> sp.csr_matrix:
    """``L`` of a triangle mesh from the section 3.4 matrices (the classical ASAP/LSCM energy)."""
    from .energy import triangle_matrices

    z = vertices[:, 0] + 1j * vertices[:, 1]
    return assemble(triangles, triangle_matrices(z[triangles]), len(vertices))
