"""Errors the core raises for bad input, each with a message meant for the user."""
from __future__ import annotations

__all__ = ["RephotoError", "ConstraintError", "ConstraintConflict", "UnstableSolve"]


class RephotoError(Exception):
    """Base class: the message is a complete sentence a user can read."""


class ConstraintError(RephotoError, ValueError):
    """A single constraint is malformed (zero length, outside the grid, not finite, ...)."""

    def __init__(self, message: str, ids: tuple = ()):
        super().__init__(message)
        self.ids = tuple(ids)


class ConstraintConflict(RephotoError):
    """The hard constraints cannot all hold at once; ``ids`` names the constraints involved."""

    def __init__(self, message: str, ids: tuple = (), residual: float = float("nan")):
        super().__init__(message)
        self.ids = tuple(ids)
        self.residual = residual


class UnstableSolve(ConstraintError):
    """The solve's result is numerically meaningless (far away, not finite, or missing rows it
    claims to meet): never returned as a warp; ``ids`` names the constraints involved."""
