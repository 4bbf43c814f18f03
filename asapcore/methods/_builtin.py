"""The methods shipped with Rephoto, registered in the order the GUI lists them."""
from __future__ import annotations

from ..limits import MAX_CELLS
from ..solve.constraints import BORDER_CONDITIONS
from . import MethodSpec, Param, register

CELLS = Param("cells", "int", 60, "cells along the long side of the moving photo", 1, MAX_CELLS)
BORDER = Param("border", "choice", "free", "border condition", choices=BORDER_CONDITIONS)
SAMPLES = Param("samples_per_cell", "float", 1.0, "line samples per cell crossed", 0.05, 20)
PRECISION = Param("precision", "precision", None, "line precision in px (None/exact: the lines hold exactly)")
TOLERANCE = Param("tolerance", "float", 0.25, "bound on the lattice interpolation error, px", 1e-3, 10, log=True)


def _grid_preset(name: str, label: str, summary: str, alpha: float | None, beta: float) -> None:
    # alpha None: the preset's own, computed when the method is prepared (the mean-value quadrature)
    def build(image_size, **p):
        from .grid_methods import GridMethod

        return GridMethod(image_size, name, **p)

    register(MethodSpec(name, label, summary, (
        Param("alpha", "float", alpha, "weight of the non-affine part a"
              + ("" if alpha is not None else " (None: the preset's, by quadrature)"), 1e-9, 1e9, log=True),
        Param("beta", "float", beta, "weight of the non-similar part b", 1e-9, 1e9, log=True),
        CELLS, BORDER, SAMPLES, PRECISION,
    ), build))


_grid_preset("aaap", "AAAP", "As-Affine-As-Possible quad grid (the paper, beta -> 0)", 1.0, 1e-3)
_grid_preset("asap", "ASAP", "As-Similar-As-Possible quad grid (the paper's Fig. 6 ASAP)", 1.0, 3.0)
_grid_preset("two-triangle", "Two-triangle", "quad grid, conformal energy of the two-triangle map", 0.25, 0.25)
_grid_preset("bilinear", "Bilinear", "quad grid, conformal energy of the bilinear map", 1.0 / 12.0, 0.25)
_grid_preset("mean-value", "Mean-value", "quad grid, conformal energy of the mean-value map", None, 0.25)


def _build_homography(image_size, **p):
    from .homography import HomographyMethod

    return HomographyMethod(image_size, **p)


register(MethodSpec("homography", "Homography",
                    "one global homography fitted to points, line endpoints and lines",
                    (Param("refine", "bool", True, "refine the DLT by least squares in px"),), _build_homography))


def _build_tri(image_size, **p):
    from .mesh_methods import TriangleASAP

    return TriangleASAP(image_size, **p)


register(MethodSpec("tri-asap", "Triangle ASAP",
                    "ASAP on a triangle mesh (split grid or equilateral, Fig. 4), piecewise affine",
                    (Param("mesh", "choice", "grid", "the square grid split into triangles, or equilateral triangles",
                           choices=("grid", "equilateral")),
                     CELLS, SAMPLES, PRECISION), _build_tri))


def _build_aaap_h(image_size, **p):
    from .mesh_methods import HomographyAAAP

    return HomographyAAAP(image_size, **p)


register(MethodSpec("aaap-h", "AAAP-h",
                    "AAAP as the deviation from the best-fit global homography (x = h + delta)",
                    (Param("alpha", "float", 1.0, "weight of the non-affine part a", 1e-9, 1e9, log=True),
                     Param("beta", "float", 1e-3, "weight of the non-similar part b", 1e-9, 1e9, log=True),
                     CELLS, BORDER, SAMPLES, PRECISION), _build_aaap_h))


def _mls(kind: str, summary: str) -> None:
    def build(image_size, **p):
        from .mls import MLSMethod

        return MLSMethod(image_size, kind, **p)

    register(MethodSpec(f"mls-{kind}", f"MLS {kind}", summary, (TOLERANCE,), build))


_mls("affine", "Moving Least Squares, affine (Schaefer et al. 2006), points and segments, 1/d^2")
_mls("similarity", "Moving Least Squares, similarity (Schaefer et al. 2006), points and segments, 1/d^2")
_mls("rigid", "Moving Least Squares, rigid (Schaefer et al. 2006), points and segments, 1/d^2")


def _build_tps(image_size, **p):
    from .interpolants import TPSMethod

    return TPSMethod(image_size, **p)


register(MethodSpec("tps", "Thin-plate spline", "thin-plate spline through the points and line samples",
                    (Param("smoothing", "float", 0.0, "0 interpolates; more trades data for smoothness", 0, 1e9),
                     Param("spacing", "float", 20.0, "px between line samples", 1, 1e4), TOLERANCE), _build_tps))


def _build_apap(image_size, **p):
    from .interpolants import APAPMethod

    return APAPMethod(image_size, **p)


register(MethodSpec("apap", "APAP", "as-projective-as-possible moving DLT (Zaragoza et al. 2013)",
                    (Param("sigma", "float", 0.0, "Gaussian scale of the weights, px (0: a tenth of the diagonal)", 0, 1e5),
                     Param("gamma", "float", 0.01, "weight floor (1: the global homography)", 0, 1),
                     Param("spacing", "float", 40.0, "px between line-correspondence rows", 1, 1e4), TOLERANCE),
                    _build_apap))


def _build_auto(image_size, **p):
    from .auto import AutoMethod

    return AutoMethod(image_size, **p)


# the default of new sessions (issue 10): the evaluation found no single method within 1.1x of
# the better of the homography and AAAP on both planar and parallax scenes; choosing per session does
register(MethodSpec("auto", "Auto (chosen per session)",
                    "the homography, AAAP-H (soft 4 px, 1 px) or AAAP (soft 1 px), chosen by leave-one-line-out",
                    (Param("beta", "float", 1e-3, "weight of the non-similar part b of the grid candidates",
                           1e-9, 1e9, log=True), CELLS, SAMPLES), _build_auto))
