"""The soft and homography-based grid solves, now in :mod:`asapcore.methods.softsolve`.

Kept as a name so that the evaluation's imports (and anyone's scripts) still resolve; the
registry's ``auto`` method and the evaluation share the one implementation.
"""
from ..methods.softsolve import (  # noqa: F401
    GridModel,
    Prepared,
    fit_homography,
    homography_points,
    loo_misses,
)

__all__ = ["GridModel", "Prepared", "fit_homography", "homography_points", "loo_misses"]
