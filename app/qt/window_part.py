"""The base of the main window's parts (:mod:`window_files`, :mod:`window_edits`,
:mod:`window_export`): mixins of :class:`app.qt.main_window.MainWindow`, which has the attributes
they use.  For the type checker a part is a QMainWindow with the window's other attributes; at
run time it is a plain class, so the window's Qt base comes once, last in its bases."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

__all__ = ["WindowPart"]

if TYPE_CHECKING:
    from PySide6.QtWidgets import QMainWindow

    class WindowPart(QMainWindow):
        def __getattr__(self, name: str) -> Any: ...  # the window's other attributes

else:

    class WindowPart:
        pass
