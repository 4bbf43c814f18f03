"""Files dropped from a file manager: the two steps every drop target shares."""
from __future__ import annotations

from PySide6.QtGui import QDragEnterEvent, QDragMoveEvent, QDropEvent

__all__ = ["accept_file_drag", "dropped_paths"]


def accept_file_drag(event: QDragEnterEvent | QDragMoveEvent) -> bool:
    """Accept a drag that carries URLs (which of them are local files is the drop's to say)."""
    if event.mimeData().hasUrls():
        event.acceptProposedAction()
        return True
    return False


def dropped_paths(event: QDropEvent) -> list[str]:
    """The local files of a drop, in the order they were dragged (URLs of other kinds left out)."""
    return [u.toLocalFile() for u in event.mimeData().urls() if u.isLocalFile()]
