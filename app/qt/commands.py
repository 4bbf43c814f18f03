"""Undo commands: every edit of the session is a :class:`SessionEdit` on the QUndoStack.

Sessions are immutable values, so a command simply holds the value before and after the edit.
Commands with the same ``merge_key`` (consecutive moves of one handle, one slider's steps)
merge into one entry, as Plom's move tool does with ``id()`` / ``mergeWith``.
"""
from __future__ import annotations

from collections.abc import Callable, Hashable

from PySide6.QtGui import QUndoCommand, QUndoStack

from asapcore.io.session import Session

from ..model.model import SessionModel

__all__ = ["SessionEdit", "push_edit", "MERGE_ID", "MergeKey", "Commit"]

#: what makes consecutive edits one undo entry (None: never merged)
MergeKey = Hashable | None
#: ``commit(before, after, text, merge_key)``: push one edit (the window's, handed to the views)
Commit = Callable[[Session, Session, str, MergeKey], None]

#: QUndoCommand.id() of mergeable edits (the merge key then decides)
MERGE_ID = 4711


class SessionEdit(QUndoCommand):
    """Replace the session value ``before`` by ``after`` (and back on undo)."""

    def __init__(self, model: SessionModel, before: Session, after: Session, text: str, merge_key: MergeKey = None):
        super().__init__(text)
        self.model = model
        self.before = before
        self.after = after
        self.merge_key = merge_key

    def redo(self) -> None:
        self.model.set_session(self.after, "changed")

    def undo(self) -> None:
        self.model.set_session(self.before, "changed")

    def id(self) -> int:
        return MERGE_ID if self.merge_key is not None else -1

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not isinstance(other, SessionEdit) or other.merge_key != self.merge_key or other.before is not self.after:
            return False
        self.after = other.after
        return True


def push_edit(stack: QUndoStack, model: SessionModel, before: Session, after: Session, text: str,
              merge_key: MergeKey = None) -> None:
    """Push one edit (its redo runs at once and sets ``after`` with phase "changed")."""
    if after is before:
        return
    stack.push(SessionEdit(model, before, after, text, merge_key))
