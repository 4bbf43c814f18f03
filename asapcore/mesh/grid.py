"""Square-cell grids over an image, and vectorised point location in them."""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

__all__ = ["Grid", "bilinear_weights"]


def bilinear_weights(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Weights of the four cell corners (TL, TR, BR, BL) at local coordinates ``(u, v)``.

    Returns
    -------
    ndarray of shape (n, 4).
    """
    u = np.asarray(u, dtype=float)
    v = np.asarray(v, dtype=float)
    return np.stack([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v], axis=-1)


@dataclass(frozen=True)
class Grid:
    """A regular grid of ``nx`` x ``ny`` square cells of side ``cell_size`` pixels.

    Vertex ``(i, j)`` (column ``i``, row ``j``) sits at ``origin + cell_size * (i, j)`` and has
    index ``j * (nx + 1) + i``.  Cells list their corners top-left, top-right, bottom-right,
    bottom-left, which is counter-clockwise in the complex plane ``z = x + i y``.
    """

    nx: int
    ny: int
    cell_size: float
    origin: tuple[float, float] = (-0.5, -0.5)

    def __post_init__(self) -> None:
        if int(self.nx) < 1 or int(self.ny) < 1:
            raise ValueError("a grid needs at least one cell in each direction")
        if not (math.isfinite(self.cell_size) and self.cell_size > 0):
            raise ValueError("cell_size must be a positive number")
        object.__setattr__(self, "nx", int(self.nx))
        object.__setattr__(self, "ny", int(self.ny))
        object.__setattr__(self, "cell_size", float(self.cell_size))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    @classmethod
    def for_image(cls, width: int, height: int, cells: int = 60, cell_size: float | None = None) -> Grid:
        """A grid covering a ``width`` x ``height`` image.

        The image's pixels are the unit squares around integer centres, so its area is
        ``[-0.5, width - 0.5] x [-0.5, height - 0.5]``.  By default the long side gets exactly
        ``cells`` cells; the short side is rounded up, so the grid overhangs the image there by
        less than one cell.  ``cell_size`` (pixels) overrides ``cells``.
        """
        if width < 1 or height < 1:
            raise ValueError(f"image size must be positive, got {width} x {height}")
        if cell_size is None:
            if cells < 1:
                raise ValueError("cells must be at least 1")
            cell_size = max(width, height) / cells
        nx = max(1, math.ceil(width / cell_size - 1e-9))
        ny = max(1, math.ceil(height / cell_size - 1e-9))
        return cls(nx, ny, cell_size)

    # --- sizes and geometry ----------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int]:
        """Vertices per column and per row, ``(ny + 1, nx + 1)``."""
        return self.ny + 1, self.nx + 1

    @property
    def n_vertices(self) -> int:
        return (self.nx + 1) * (self.ny + 1)

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, y_min, x_max, y_max)`` of the grid in pixels."""
        x0, y0 = self.origin
        return x0, y0, x0 + self.nx * self.cell_size, y0 + self.ny * self.cell_size

    @cached_property
    def vertices(self) -> np.ndarray:
        """ndarray of shape (n_vertices, 2): the undeformed vertex positions."""
        jj, ii = np.mgrid[0 : self.ny + 1, 0 : self.nx + 1]
        pts = np.stack([ii.ravel(), jj.ravel()], axis=1) * self.cell_size
        pts = pts + np.asarray(self.origin)
        pts.setflags(write=False)
        return pts

    @cached_property
    def cells(self) -> np.ndarray:
        """ndarray of shape (n_cells, 4): vertex indices TL, TR, BR, BL of each cell."""
        jj, ii = np.mgrid[0 : self.ny, 0 : self.nx]
        tl = (jj * (self.nx + 1) + ii).ravel()
        out = np.stack([tl, tl + 1, tl + self.nx + 2, tl + self.nx + 1], axis=1)
        out.setflags(write=False)
        return out

    @cached_property
    def border_vertices(self) -> np.ndarray:
        """Indices of the vertices on the outer boundary."""
        jj, ii = np.mgrid[0 : self.ny + 1, 0 : self.nx + 1]
        mask = (ii == 0) | (jj == 0) | (ii == self.nx) | (jj == self.ny)
        return np.flatnonzero(mask.ravel())

    def vertex_index(self, i: np.ndarray | int, j: np.ndarray | int) -> np.ndarray:
        return np.asarray(j) * (self.nx + 1) + np.asarray(i)

    # --- point location --------------------------------------------------------------------
    def contains(self, points: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Boolean mask of the points inside the grid (its closed rectangle)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        x0, y0, x1, y1 = self.extent
        t = tol * self.cell_size
        return (p[:, 0] >= x0 - t) & (p[:, 0] <= x1 + t) & (p[:, 1] >= y0 - t) & (p[:, 1] <= y1 + t)

    def locate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cell and local coordinates of each point.

        Points outside the grid are clamped to the nearest cell and get local coordinates
        outside [0, 1] (the bilinear map extended); use :meth:`contains` to tell them apart.

        Returns
        -------
        cell : ndarray of shape (n,), int
        u, v : ndarrays of shape (n,), the position inside the cell.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        gx = (p[:, 0] - self.origin[0]) / self.cell_size
        gy = (p[:, 1] - self.origin[1]) / self.cell_size
        i = np.clip(np.floor(gx), 0, self.nx - 1).astype(np.int64)
        j = np.clip(np.floor(gy), 0, self.ny - 1).astype(np.int64)
        return j * self.nx + i, gx - i, gy - j

    def interpolation(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertex indices and bilinear weights expressing each point in its cell.

        Returns
        -------
        index : ndarray of shape (n, 4), int
        weight : ndarray of shape (n, 4), rows sum to 1.
        """
        cell, u, v = self.locate(points)
        return self.cells[cell], bilinear_weights(u, v)
