"""The transform interface every method returns (re-exported from
:mod:`asapcore.transforms.transform`, where the perspective tool reaches it too), and the
names of the method-side modules built on it.

The lattice-rendered smooth maps are in :mod:`.lattice`, triangle meshes in :mod:`.triangles`,
the constraint checks every method shares in :mod:`.constraint_checks`; their names stay
importable from here.
"""
from __future__ import annotations

from ..transforms.transform import (
    GridTransform,
    HomographyTransform,
    ScaledTransform,
    Transform,
    TransformLike,
    apply_homography,
    pixel_centres,
)

__all__ = [
    "Transform",
    "TransformLike",
    "ScaledTransform",
    "GridTransform",
    "HomographyTransform",
    "LatticeTransform",
    "MeshTransform",
    "TriangleLocator",
    "apply_homography",
    "check_segments",
    "constraint_residuals",
    "pixel_centres",
    "split_constraints",
]


# The names that have modules of their own, importable from here as before the split; imported
# last because those modules build on Transform (the package imports this module first).
from .constraint_checks import check_segments, constraint_residuals, split_constraints  # noqa: E402
from .lattice import LatticeTransform  # noqa: E402
from .triangles import MeshTransform, TriangleLocator  # noqa: E402
