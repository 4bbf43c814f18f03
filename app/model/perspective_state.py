"""What one undo step of the perspective window restores (Qt-free)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["PerspectiveState"]


@dataclass(frozen=True)
class PerspectiveState:
    """The session and the suggestions still to decide on."""

    session: Any  # asapcore.io.session.Session, mode "perspective"
    suggestions: tuple = ()
