"""Per-cell conformal energy matrices (paper sections 3.1, 3.3, 3.4 and the Appendix).

Conventions
-----------
A planar point is the complex number ``z = x + i*y`` with image coordinates (x right, y down).
A cell's vertices are listed in counter-clockwise order *in the complex plane*; for the unit
square that is ``(0, 1, 1+i, i)``, which on screen (y down) reads top-left, top-right,
bottom-right, bottom-left.  Source and target use the same convention.

The energy of a target cell ``q`` (complex 4-vector) is ``E(q) = q^* S q``.  With the constant
``E_c(f) = 2 * integral |df/dzbar|^2 dx dy`` (plain area element), ``S(1/12, 1/4)`` is exactly the
conformal energy of the bilinear map of the unit square onto ``q`` and ``S(1/4, 1/4)`` that of
the two-triangle map (tests/test_energy.py checks both by quadrature).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

__all__ = [
    "FOURIER_A",
    "FOURIER_B",
    "EnergyPreset",
    "PRESETS",
    "PRESET_NAMES",
    "square_matrix",
    "quad_matrices",
    "triangle_matrices",
    "mean_value_alpha",
    "mean_value_matrix",
    "preset",
]

#: Fourier vectors of the 4th roots of unity (errata: the text lost two glyphs of ``b``).
FOURIER_A = np.array([1, -1, 1, -1], dtype=complex)
FOURIER_B = np.array([1, -1j, -1, 1j], dtype=complex)


def square_matrix(alpha: float, beta: float) -> np.ndarray:
    """``S(alpha, beta) = alpha a a^* + beta b b^*`` for the unit square.

    Returns
    -------
    ndarray of shape (4, 4), complex, Hermitian and circulant.
    """
    a, b = FOURIER_A[:, None], FOURIER_B[:, None]
    return alpha * (a @ a.conj().T) + beta * (b @ b.conj().T)


def _unit_null_vectors(basis: np.ndarray, count: int) -> np.ndarray:
    """Orthonormal basis of the orthogonal complement of the columns of ``basis``.

    ``basis`` has shape (..., 4, k); returns shape (..., 4, count), the last ``count`` left
    singular vectors (the complement is exactly ``count``-dimensional for a non-degenerate cell).
    """
    u, _, _ = np.linalg.svd(basis, full_matrices=True)
    return u[..., :, -count:]


def quad_matrices(quads: np.ndarray, alpha: float, beta: float) -> np.ndarray:
    """Energy matrices of general convex source quads (section 3.3).

    ``a`` spans the complement of ``(z, zbar, 1)``: affine copies of the cell have zero
    ``a``-energy.  ``b`` spans the complement of ``(z, 1)`` and of ``a``: similar copies have
    zero total energy.  Both are scaled to ``|a|^2 = |b|^2 = 4`` so that a square of any size,
    position and rotation gets exactly :func:`square_matrix` (the conformal energy of a map
    does not depend on the scale of its domain).

    Parameters
    ----------
    quads : ndarray of shape (m, 4), complex
        Source vertices of each cell, counter-clockwise in the complex plane.

    Returns
    -------
    ndarray of shape (m, 4, 4), complex.
    """
    q = np.asarray(quads, dtype=complex)
    if q.ndim != 2 or q.shape[1] != 4:
        raise ValueError("quads must have shape (m, 4)")
    # Translate and scale each cell first: the matrix is invariant to both and the SVD is
    # better conditioned on a cell of unit size around the origin.
    q = q - q.mean(axis=1, keepdims=True)
    scale = np.sqrt((np.abs(q) ** 2).mean(axis=1, keepdims=True))
    if np.any(scale == 0):
        raise ValueError("degenerate source quad (all vertices equal)")
    q = q / scale
    ones = np.ones_like(q)
    affine = np.stack([q, q.conj(), ones], axis=-1)  # (m, 4, 3)
    a = _unit_null_vectors(affine, 1)[..., 0] * 2.0  # |a|^2 = 4
    similar = np.stack([q, ones, a], axis=-1)
    b = _unit_null_vectors(similar, 1)[..., 0] * 2.0
    outer = lambda v: v[:, :, None] * v.conj()[:, None, :]  # noqa: E731
    return alpha * outer(a) + beta * outer(b)


def triangle_matrices(triangles: np.ndarray) -> np.ndarray:
    """Conformal energy matrices of source triangles (section 3.4): ``S = a a^* / (8 A)``.

    ``a`` holds the conjugated edge vectors, ``e_j`` being the edge opposite vertex ``j``, so
    that similar copies of the triangle have zero energy and a mirrored copy has ``2A``.

    Parameters
    ----------
    triangles : ndarray of shape (m, 3), complex, counter-clockwise.

    Returns
    -------
    ndarray of shape (m, 3, 3), complex.
    """
    t = np.asarray(triangles, dtype=complex)
    if t.ndim != 2 or t.shape[1] != 3:
        raise ValueError("triangles must have shape (m, 3)")
    e = np.stack([t[:, 2] - t[:, 1], t[:, 0] - t[:, 2], t[:, 1] - t[:, 0]], axis=1)
    area = 0.5 * np.imag(np.conj(t[:, 1] - t[:, 0]) * (t[:, 2] - t[:, 0]))
    if np.any(area <= 0):
        raise ValueError("source triangles must be non-degenerate and counter-clockwise")
    a = e.conj()
    return a[:, :, None] * a.conj()[:, None, :] / (8.0 * area[:, None, None])


# --- mean-value coordinates of the unit square --------------------------------------------

_SQUARE = np.array([0, 1, 1 + 1j, 1j])


def _mean_value_gradients(z: np.ndarray) -> np.ndarray:
    """``dB_j/dzbar`` of Floater's mean-value coordinates of the unit square at points ``z``.

    Analytic derivative of ``w_j = (tan(t_{j-1}/2) + tan(t_j/2)) / r_j``, ``B = w / sum(w)``,
    with ``tan(t/2) = (r_j r_{j+1} - d_j . d_{j+1}) / cross(d_j, d_{j+1})``.
    Returns complex array of shape (4, len(z)).
    """
    d = _SQUARE[:, None] - z[None, :]  # vectors from z to the vertices, (4, n)
    dx, dy = d.real, d.imag
    r = np.abs(d)
    # d d_j / d(x, y) = (-1, 0) / (0, -1);  d r_j = -(dx, dy) / r
    nxt = np.roll(np.arange(4), -1)
    dx1, dy1, r1 = dx[nxt], dy[nxt], r[nxt]
    dot = dx * dx1 + dy * dy1
    crs = dx * dy1 - dy * dx1
    num = r * r1 - dot
    tan_half = num / crs  # tan of half the angle at z between vertex j and j+1

    def partial(axis: int) -> np.ndarray:
        # derivatives of r, dot, cross with respect to x (axis 0) or y (axis 1) of z
        if axis == 0:
            dr, dr1 = -dx / r, -dx1 / r1
            ddot = -(dx + dx1)
            dcrs = -(dy1 - dy)
        else:
            dr, dr1 = -dy / r, -dy1 / r1
            ddot = -(dy + dy1)
            dcrs = -(dx - dx1)
        dnum = dr * r1 + r * dr1 - ddot
        dtan = (dnum * crs - num * dcrs) / crs**2
        prv = np.roll(np.arange(4), 1)
        w = (tan_half[prv] + tan_half) / r
        dw = (dtan[prv] + dtan) / r - (tan_half[prv] + tan_half) * dr / r**2
        total, dtotal = w.sum(axis=0), dw.sum(axis=0)
        return (dw * total - w * dtotal) / total**2

    return 0.5 * (partial(0) + 1j * partial(1))


@cache
def mean_value_matrix(order: int = 48, splits: int = 8) -> np.ndarray:
    """``S_jk = 2 * integral conj(dB_j/dzbar) dB_k/dzbar`` for mean-value coordinates.

    Composite Gauss-Legendre quadrature (``splits`` x ``splits`` panels of ``order`` points);
    the integrand is bounded but not smooth at the corners, hence the panels.
    """
    x, w = np.polynomial.legendre.leggauss(order)
    x, w = (x + 1) / 2 / splits, w / 2 / splits
    offsets = np.arange(splits) / splits
    u = (offsets[:, None] + x[None, :]).ravel()
    wu = np.tile(w, splits)
    uu, vv = np.meshgrid(u, u, indexing="ij")
    ww = np.outer(wu, wu).ravel()
    grad = _mean_value_gradients((uu + 1j * vv).ravel())
    return 2.0 * (grad.conj() * ww) @ grad.T


def mean_value_alpha() -> float:
    """alpha of the mean-value map (beta is 1/4); the paper rounds it to 62/725."""
    s = mean_value_matrix()
    return float(np.real(s[0, 0] + s[0, 2]) / 2)


@dataclass(frozen=True)
class EnergyPreset:
    """A named (alpha, beta) pair of the square-cell energy."""

    name: str
    alpha: float
    beta: float
    description: str


def _presets() -> dict[str, EnergyPreset]:
    items = [
        EnergyPreset("aaap", 1.0, 1e-3, "As-Affine-As-Possible (beta in [1e-4, 1e-2])"),
        EnergyPreset("asap", 1.0, 3.0, "As-Similar-As-Possible, the paper's Fig. 6 ASAP"),
        EnergyPreset("two-triangle", 0.25, 0.25, "conformal energy of the two-triangle map"),
        EnergyPreset("bilinear", 1.0 / 12.0, 0.25, "conformal energy of the bilinear map"),
    ]
    return {p.name: p for p in items}


PRESETS: dict[str, EnergyPreset] = _presets()

#: every energy preset :func:`preset` knows: the constant ones, then the mean-value map's, whose
#: alpha is computed by quadrature on first use (the registry's grid methods are these)
PRESET_NAMES: tuple[str, ...] = (*PRESETS, "mean-value")


def preset(name: str) -> EnergyPreset:
    """Look up a named preset; ``"mean-value"`` is computed by quadrature on first use."""
    if name == "mean-value":
        return EnergyPreset("mean-value", mean_value_alpha(), 0.25, "conformal energy of the mean-value map")
    try:
        return PRESETS[name]
    except KeyError:
        names = ", ".join(PRESET_NAMES)
        raise ValueError(f"unknown energy preset {name!r}; known: {names}") from None
