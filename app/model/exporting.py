"""The app's side of the output guard: what an export may write, asked in the user's terms."""
from __future__ import annotations

import os

from asapcore.io.outputs import OutputError, check_output
from asapcore.transforms.degenerate import DegenerateWarp, check_warp, collapse_reason

__all__ = ["OutputRefused", "guard_export", "check_warp", "collapse_reason", "DegenerateWarp", "export_protected"]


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
