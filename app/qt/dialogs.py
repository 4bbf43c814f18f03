"""Dialogs and the welcome page."""
from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QDragEnterEvent, QDropEvent
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)

from ..model.composites import COMPOSITES
from . import filedialogs as _fd
from .drops import accept_file_drag, dropped_paths
from .filedialogs import get_path

__all__ = ["PHOTO_FILTER", "SESSION_FILTER", "NewSessionDialog", "ExportDialog", "ExportChoice", "WelcomePage"]

SESSION_FILTER = "Rephoto sessions (*.rephoto.json);;JSON files (*.json);;All files (*)"
# the endings the readers take (asapcore.io.formats, through filedialogs)
PHOTO_FILTER, PHOTO_SUFFIXES = _fd.PHOTO_FILTER, _fd.PHOTO_SUFFIXES


class _PathField(QWidget):
    """A line edit with a Browse button that also accepts a dropped file."""

    changed = Signal(str)

    def __init__(self, caption: str, start_dir: Callable[[], str], parent: QWidget | None = None):
        super().__init__(parent)
        self.caption = caption
        self.start_dir = start_dir
        lay = QHBoxLayout(self)
        lay.setContentsMargins(0, 0, 0, 0)
        self.edit = QLineEdit()
        self.edit.setPlaceholderText("choose a photo or drop one here")
        self.edit.textChanged.connect(self.changed)
        button = QPushButton("Browse\u2026")
        button.clicked.connect(self._browse)
        lay.addWidget(self.edit, 1)
        lay.addWidget(button)
        self.setAcceptDrops(True)

    def _browse(self) -> None:
        path = get_path(self, "open", self.caption, self.start_dir(), PHOTO_FILTER)
        if path:
            self.edit.setText(path)

    def dragEnterEvent(self, event: QDragEnterEvent) -> None:
        accept_file_drag(event)

    def dropEvent(self, event: QDropEvent) -> None:
        urls = dropped_paths(event)
        if urls:
            self.edit.setText(urls[0])
            event.acceptProposedAction()

    def path(self) -> str:
        return self.edit.text().strip()


class NewSessionDialog(QDialog):
    """Pick the reference (vintage, kept fixed) and the moving (modern, warped) photo."""

    def __init__(self, start_dir: Callable[[], str], reference: str = "", moving: str = "", parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle("New session")
        form = QFormLayout(self)
        form.addRow(QLabel("The <b>reference</b> photo stays as it is; the <b>moving</b> photo is warped onto it."))
        self.reference = _PathField("Reference photo (vintage)", start_dir)
        self.moving = _PathField("Moving photo (modern)", start_dir)
        self.reference.edit.setText(reference)
        self.moving.edit.setText(moving)
        form.addRow("Reference photo", self.reference)
        form.addRow("Moving photo", self.moving)
        self.buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        self.buttons.accepted.connect(self.accept)
        self.buttons.rejected.connect(self.reject)
        form.addRow(self.buttons)
        self.reference.changed.connect(self._check)
        self.moving.changed.connect(self._check)
        self._check()
        self.resize(620, self.sizeHint().height())

    def _check(self) -> None:
        ok = all(os.path.isfile(p) for p in (self.reference.path(), self.moving.path()))
        self.buttons.button(QDialogButtonBox.StandardButton.Ok).setEnabled(ok)

    def paths(self) -> tuple[str, str]:
        return self.reference.path(), self.moving.path()


@dataclass(frozen=True)
class ExportChoice:
    path: str
    what: str  # "warped" or one of COMPOSITES
    quality: int = 95
    transparent: bool = True  # as `rephoto warp` (asapcore.io.export): alpha 0 outside the warped photo
    opacity: float = 0.5
    interpolation: str = "bilinear"


#: export format name -> the suffix its file gets (asapcore.io.formats' writable formats)
FORMATS = _fd.EXPORT_FORMATS


class ExportDialog(QDialog):
    """Where and how to export: format, quality, composite kind."""

    def __init__(self, default_path: str, composite: bool, opacity: float = 0.5, parent: QWidget | None = None):
        super().__init__(parent)
        self.setWindowTitle("Export composite" if composite else "Export warped photo")
        self._composite = composite
        form = QFormLayout(self)
        self.what = QComboBox()
        if composite:
            self.what.addItems(COMPOSITES)
            form.addRow("Composite", self.what)
            self.opacity = QDoubleSpinBox()
            self.opacity.setRange(0.0, 1.0)
            self.opacity.setSingleStep(0.05)
            self.opacity.setValue(opacity)
            form.addRow("Blend opacity", self.opacity)
        self.format = QComboBox()
        self.format.addItems(list(FORMATS))
        form.addRow("Format", self.format)
        self.quality = QSpinBox()
        self.quality.setRange(1, 100)
        self.quality.setValue(95)
        self.quality.setSuffix(" %")
        form.addRow("JPEG quality", self.quality)
        self.interp = QComboBox()
        self.interp.addItems(["bilinear", "bicubic"])
        form.addRow("Interpolation", self.interp)
        self.transparent = QCheckBox("Transparent where the warped photo does not reach (PNG, TIFF)")
        self.transparent.setChecked(True)  # the one rule of asapcore.io.export, as `rephoto warp`
        if not composite:
            form.addRow(self.transparent)
        path_row = QHBoxLayout()
        self.path = QLineEdit(default_path)
        browse = QPushButton("Browse\u2026")
        browse.clicked.connect(self._browse)
        path_row.addWidget(self.path, 1)
        path_row.addWidget(browse)
        form.addRow("File", path_row)
        whose = "reference" if composite else "moving"
        form.addRow(QLabel(f"Full resolution; the {whose} photo's colour profile and EXIF data are kept; "
                           "16 bits where the format holds them."))
        buttons = QDialogButtonBox(QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel)
        buttons.button(QDialogButtonBox.StandardButton.Ok).setText("Export")
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)
        self.format.currentTextChanged.connect(self._on_format)
        label = _fd.export_label(default_path)  # every ending of the core's list (.jpeg, .tiff too)
        if label in FORMATS:
            self.format.setCurrentText(label)
        self._on_format(self.format.currentText())
        self.resize(560, self.sizeHint().height())

    def _on_format(self, name: str) -> None:
        self.quality.setEnabled(name == "JPEG")
        self.transparent.setEnabled(_fd.export_holds_alpha(name))
        base, _ = os.path.splitext(self.path.text())
        if base:
            self.path.setText(base + FORMATS[name])

    def _browse(self) -> None:
        path = get_path(self, "save", self.windowTitle(), self.path.text(), _fd.export_filter(self.format.currentText()),
                        confirm_overwrite=False)
        if path:
            self.path.setText(path)

    def choice(self) -> ExportChoice:
        return ExportChoice(
            path=self.path.text().strip(),
            what=self.what.currentText() if self._composite else "warped",
            quality=self.quality.value(),
            transparent=self.transparent.isChecked() and self.transparent.isEnabled() and not self._composite,
            opacity=self.opacity.value() if self._composite else 0.5,
            interpolation=self.interp.currentText(),
        )


class WelcomePage(QWidget):
    """Shown without a session: new, open, recent sessions, the demo; photos may be dropped here."""

    newRequested = Signal()
    openRequested = Signal()
    demoRequested = Signal()
    recentRequested = Signal(str)
    photosDropped = Signal(list)

    def __init__(self, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("welcome")
        self.setAcceptDrops(True)
        outer = QVBoxLayout(self)
        outer.addStretch(1)
        box = QWidget()
        box.setMaximumWidth(560)
        lay = QVBoxLayout(box)
        title = QLabel("<h1>Rephoto</h1><p>Line up a modern photo with a vintage one of the same place: "
                       "mark matching lines in both, and the modern photo is warped (AAAP) onto the old one.</p>")
        title.setWordWrap(True)
        lay.addWidget(title)
        self.new_button = QPushButton("New session from two photos\u2026")
        self.open_button = QPushButton("Open session\u2026")
        self.demo_button = QPushButton("Open the demo session")
        for b in (self.new_button, self.open_button, self.demo_button):
            b.setMinimumHeight(34)
            lay.addWidget(b)
        self.new_button.clicked.connect(self.newRequested)
        self.open_button.clicked.connect(self.openRequested)
        self.demo_button.clicked.connect(self.demoRequested)
        lay.addWidget(QLabel("<b>Recent sessions</b>"))
        self.recent = QListWidget()
        self.recent.setObjectName("recent_list")
        self.recent.itemActivated.connect(lambda item: self.recentRequested.emit(item.data(Qt.ItemDataRole.UserRole)))
        lay.addWidget(self.recent)
        hint = QLabel("<i>Tip: drop both photos here, the vintage one first (or just one, and pick the other).</i>")
        hint.setWordWrap(True)
        lay.addWidget(hint)
        row = QHBoxLayout()
        row.addStretch(1)
        row.addWidget(box, 3)
        row.addStretch(1)
        outer.addLayout(row)
        outer.addStretch(2)

    def set_recent(self, paths: list[str]) -> None:
        self.recent.clear()
        for p in paths:
            item = QListWidgetItem(os.path.basename(p) + "   \u2014   " + os.path.dirname(p))
            item.setData(Qt.ItemDataRole.UserRole, p)
            item.setToolTip(p)
            self.recent.addItem(item)

    def set_demo_available(self, available: bool) -> None:
        self.demo_button.setEnabled(available)
        self.demo_button.setToolTip("" if available else "the demo session is not installed (see rephoto --selftest)")

    def dragEnterEvent(self, event: QDragEnterEvent) -> None:
        accept_file_drag(event)

    def dropEvent(self, event: QDropEvent) -> None:
        paths = dropped_paths(event)
        if paths:
            self.photosDropped.emit(paths)
            event.acceptProposedAction()
