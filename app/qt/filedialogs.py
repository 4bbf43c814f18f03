"""File dialogs: Qt's own widgets, never the platform's native dialog.

A native dialog cannot be reached by tests or scripted runs (its widgets are not Qt's), and it
looks different on every desktop; Qt's dialog behaves the same everywhere.  Each dialog gets the
object name ``file_dialog`` so that a test can find it and fill its file name field.
"""
from __future__ import annotations

from PySide6.QtWidgets import QFileDialog, QWidget

from asapcore.io import formats as _formats

__all__ = ["get_path", "make_dialog", "PHOTO_FILTER", "PHOTO_SUFFIXES", "IMAGE_FILTER", "EXPORT_FORMATS", "export_filter",
           "export_label", "export_holds_alpha"]

# Every list of endings below is read from asapcore.io.formats (the readers' and writers' own list)
#: endings of the photos that can be opened
PHOTO_SUFFIXES: tuple[str, ...] = _formats.READ_SUFFIXES
#: the open dialogs' filter for photos
PHOTO_FILTER = _formats.name_filter("read") + ";;All files (*)"
#: the save dialogs' filter for exported images
IMAGE_FILTER = _formats.name_filter("write")
#: the export dialog's formats, in its order: label -> the ending it proposes
EXPORT_FORMATS: dict[str, str] = {f.label: f.suffixes[0] for f in _formats.WRITE_FORMATS}


def export_label(path: str) -> str | None:
    """The export format a file name's ending asks for, by its label ("JPEG" for ``x.jpeg``), or None."""
    name = _formats.write_format(path)
    return next((f.label for f in _formats.WRITE_FORMATS if f.name == name), None)


def export_holds_alpha(label: str) -> bool:
    """Whether the export format ``label`` can store a transparency channel."""
    return _formats.holds_alpha(next(f.name for f in _formats.WRITE_FORMATS if f.label == label))


def export_filter(label: str) -> str:
    """The save dialog's filter for the export format ``label`` ("TIFF (*.tif *.tiff)")."""
    fmt = next(f for f in _formats.WRITE_FORMATS if f.label == label)
    return f"{fmt.label} (" + " ".join(f"*{s}" for s in fmt.suffixes) + ")"


def make_dialog(parent: QWidget | None, kind: str, caption: str, start: str = "", flt: str = "",
                confirm_overwrite: bool = True) -> QFileDialog:
    dlg = QFileDialog(parent, caption, start, flt)
    dlg.setObjectName("file_dialog")
    dlg.setOption(QFileDialog.Option.DontUseNativeDialog, True)
    if kind == "save":
        dlg.setAcceptMode(QFileDialog.AcceptMode.AcceptSave)
        dlg.setFileMode(QFileDialog.FileMode.AnyFile)
        dlg.setOption(QFileDialog.Option.DontConfirmOverwrite, not confirm_overwrite)
    else:
        dlg.setAcceptMode(QFileDialog.AcceptMode.AcceptOpen)
        dlg.setFileMode(QFileDialog.FileMode.ExistingFile)
    return dlg


def get_path(parent: QWidget | None, kind: str, caption: str, start: str = "", flt: str = "",
             confirm_overwrite: bool = True) -> str:
    """The chosen file ('' when cancelled); kind is 'open' or 'save'.  ``confirm_overwrite=False``
    when the caller asks itself (the export asks once, after the output guard)."""
    dlg = make_dialog(parent, kind, caption, start, flt, confirm_overwrite)
    try:
        if dlg.exec() != QFileDialog.DialogCode.Accepted:
            return ""
        files = dlg.selectedFiles()
        return files[0] if files else ""
    finally:
        # its file-system model runs a watcher thread: end it with the dialog, not with the window
        dlg.deleteLater()
