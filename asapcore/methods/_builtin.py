"""The methods shipped with Rephoto, registered in the order the GUI lists them."""
from __future__ import annotations

from ..constraints import BORDER_CONDITIONS
from . import MethodSpec, Param, register

CELLS = Param("cells", "int", 60, "cells along the long side of the moving photo", 1, 1000)
BORDER = Param("border", "choice", "free", "border condition", choices=BORDER_CONDITIONS)
SAMPLES = Param("samples_per_cell", "float", 1.0, "line samples per cell crossed", 0.05, 20)
PRECISION = Param("precision", "precision", None, "line precision in px (None/exact: the lines hold exactly)")
TOLERANCE = Param("tolerance", "float", 0.1, "bound on the lattice interpolation error, px", 1e-3, 10, log=True)


def _grid_preset(name: str, label: str, summary: str, alpha: float, beta: float) -> None:
    def build(image_size, **p):
        from .grid_methods import GridMethod

        return GridMethod(image_size, name, **p)

    register(MethodSpec(name, label, summary, (
        Param("alpha", "float", alpha, "weight of the non-affine part a", 1e-9, 1e9, log=True),
        Param("beta", "float", beta, "weight of the non-similar part b", 1e-9, 1e9, log=True),
        CELLS, BORDER, SAMPLES, PRECISION,
    ), build))


_grid_preset("aaap", "AAAP", "As-Affine-As-Possible quad grid (the paper, beta -> 0)", 1.0, 1e-3)
_grid_preset("asap", "ASAP", "As-Similar-As-Possible quad grid (the paper's Fig. 6 ASAP)", 1.0, 3.0)
_grid_preset("two-triangle", "Two-triangle", "quad grid, conformal energy of the two-triangle map", 0.25, 0.25)
_grid_preset("bilinear", "Bilinear", "quad grid, conformal energy of the bilinear map", 1.0 / 12.0, 0.25)


def _build_homography(image_size, **p):
    from .homography import HomographyMethod

    return HomographyMethod(image_size, **p)


register(MethodSpec("homography", "Homography",
                    "one global homography fitted to points, line endpoints and lines",
                    (Param("refine", "bool", True, "refine the DLT by least squares in px"),), _build_homography))
