"""The app's export: the output guard asked in the user's terms, and the export job itself.

The job renders and writes through :mod:`asapcore.io.export`, the path ``rephoto warp`` and
``rephoto composite`` take, with the same solve (:func:`asapcore.methods.for_session.solve_session`),
so the same session exported from the menu and from the command line gives the same file.
"""
from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from asapcore.io.export import Exported, write_composite, write_warped
from asapcore.io.outputs import OutputError, check_output
from asapcore.io.photos import Photo
from asapcore.methods.for_session import solve_session
from asapcore.rendering.render import render
from asapcore.transforms.degenerate import DegenerateWarp, check_warp, collapse_reason

__all__ = ["OutputRefused", "guard_export", "check_warp", "collapse_reason", "DegenerateWarp", "export_protected",
           "run_export"]


class OutputRefused(Exception):
    """The export does not go ahead; ``message`` says why ('' when the user declined)."""

    def __init__(self, message: str = ""):
        super().__init__(message)
        self.message = message


def export_protected(session, session_path: str | None) -> tuple:
    """The files an export must never write: the session's photos and its file."""
    return tuple(p for p in (session.reference_path, session.moving_path, session_path) if p)


def guard_export(path: str, session, session_path: str | None, ask_overwrite) -> str:
    """Check ``path`` with :func:`asapcore.io.outputs.check_output`; an existing file is replaced only
    when ``ask_overwrite(path)`` says yes.  Returns the path; raises :class:`OutputRefused`."""
    protected = export_protected(session, session_path)
    try:
        check_output(path, overwrite=False, protected=protected, kinds="image")
        return path
    except OutputError as exc:
        if not (os.path.isfile(path) and "exists" in str(exc)):
            raise OutputRefused(str(exc)) from None
    if not ask_overwrite(path):
        raise OutputRefused("")
    try:
        check_output(path, overwrite=True, protected=protected, kinds="image")
    except OutputError as exc:
        raise OutputRefused(str(exc)) from None
    return path


def run_export(choice: Any, session, session_path: str | None, reference: Photo, moving: Photo,
               progress: Callable[[float], None], cancelled: Callable[[], bool]) -> Exported | None:
    """Solve, render at full resolution and write what ``choice`` asks (the export dialog's
    ``ExportChoice``: path, what, quality, transparent, opacity, interpolation).

    The user has already agreed to replace an existing file (:func:`guard_export`); the session's
    photos and file stay protected.  Returns None when cancelled.
    """
    warp = solve_session(session, (moving.width, moving.height))
    progress(0.02)
    image, mask = render(moving.pixels, warp, (reference.height, reference.width), quality="exact",
                         interpolation=choice.interpolation, progress=lambda f: progress(0.02 + 0.9 * f),
                         cancel=cancelled)
    if image is None or cancelled():
        return None
    progress(0.95)
    protected = export_protected(session, session_path)
    if choice.what == "warped":
        done = write_warped(choice.path, image, mask, moving, transform=warp, transparent=choice.transparent,
                            quality=choice.quality, overwrite=True, protected=protected)
    else:
        done = write_composite(choice.path, choice.what, reference, image, mask, transform=warp,
                               opacity=choice.opacity, quality=choice.quality, overwrite=True, protected=protected)
    progress(1.0)
    return done
