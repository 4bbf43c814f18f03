"""asapcore: generalized As-Similar-As-Possible warping of square grids (Qt-free core).

>>> from asapcore import Grid, LinePair, Warper
>>> grid = Grid.for_image(800, 600, cells=60)
>>> warper = Warper(grid, alpha=1.0, beta=1e-3)
>>> warp = warper.solve([LinePair(moving=((100, 100), (700, 120)),
...                               reference=((90, 110), (690, 100)), id=1)])
"""
from .errors import ConstraintConflict, ConstraintError, RephotoError
from .mesh.energy import PRESETS, preset, quad_matrices, square_matrix, triangle_matrices
from .mesh.grid import Grid
from .solve.constraints import BORDER_CONDITIONS, LINE_KINDS, LinePair, PointPair
from .solve.solver import Warper
from .transforms.grid_warp import Warp

# heavier (Pillow, tifffile): imported on first use, the modules and the names
_LAZY = {"methods": ".methods", "photo_io": ".io.photos", "session": ".io.session"}
_LAZY_NAMES = {"render": ".rendering.render", "Session": ".io.session",
               "solve_session": ".methods.for_session"}  # a session solved by its own method


def __getattr__(name):
    # asapcore.render(...) and `from asapcore import Session` work without importing photo and
    # session code for every user
    import importlib

    if name in _LAZY:
        return importlib.import_module(_LAZY[name], __name__)
    if name in _LAZY_NAMES:
        return getattr(importlib.import_module(_LAZY_NAMES[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__version__ = "0.1.0"

__all__ = [
    "BORDER_CONDITIONS",
    "LINE_KINDS",
    "ConstraintConflict",
    "ConstraintError",
    "Grid",
    "LinePair",
    "PRESETS",
    "PointPair",
    "RephotoError",
    "Session",
    "Warp",
    "Warper",
    "methods",
    "photo_io",
    "preset",
    "quad_matrices",
    "render",
    "session",
    "solve_session",
    "square_matrix",
    "triangle_matrices",
]
