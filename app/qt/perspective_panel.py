"""The perspective window's side panel: quick actions, method, output framing, the suggestions
and the constraints, and the angle of the selected line.  The widgets become attributes of the
window (``win.method_box``, ``win.accept_button``, ...), which wires them."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDockWidget,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QPushButton,
    QVBoxLayout,
    QWidget,
)

__all__ = ["build_dock", "METHODS", "FRAMING_LABELS"]

METHODS = {"AAAP (grid)": "aaap", "ASAP (grid)": "asap", "Global homography": "homography"}
FRAMING_LABELS = {"crop": "Crop to the largest full rectangle", "fit": "Fit the whole photo", "keep": "Keep the photo's frame"}


def build_dock(self) -> None:
    """Build the panel into window ``self`` (its actions exist already)."""
    panel = QWidget()
    lay = QVBoxLayout(panel)
    quick = QHBoxLayout()
    self.verticals_button = QPushButton("Make verticals vertical")
    self.verticals_button.setObjectName("verticals_button")
    self.horizontals_button = QPushButton("Level horizontals")
    self.horizontals_button.setObjectName("horizontals_button")
    self.both_button = QPushButton("Both")
    self.both_button.setObjectName("both_button")
    for b, act in ((self.verticals_button, self.act_verticals), (self.horizontals_button, self.act_horizontals),
                   (self.both_button, self.act_both)):
        b.clicked.connect(act.trigger)
        quick.addWidget(b)
    lay.addLayout(quick)
    lay.addWidget(QLabel("<b>Method</b>"))
    self.method_box = QComboBox()
    self.method_box.setObjectName("method_box")
    self.method_box.addItems(list(METHODS))
    self.method_box.activated.connect(self._method_chosen)
    lay.addWidget(self.method_box)
    lay.addWidget(QLabel("<b>Output</b>"))
    self.framing_box = QComboBox()
    self.framing_box.setObjectName("framing_box")
    for mode, label in FRAMING_LABELS.items():
        self.framing_box.addItem(label, mode)
    self.framing_box.activated.connect(self._framing_chosen)
    lay.addWidget(self.framing_box)
    self.aspect_box = QCheckBox("Keep the aspect ratio")
    self.aspect_box.setObjectName("aspect_box")
    self.aspect_box.clicked.connect(self._framing_chosen)
    lay.addWidget(self.aspect_box)
    lay.addWidget(QLabel("<b>Suggestions</b> (dashed yellow)"))
    self.suggestion_list = QListWidget()
    self.suggestion_list.setObjectName("suggestion_list")
    self.suggestion_list.currentRowChanged.connect(self._suggestion_row)
    lay.addWidget(self.suggestion_list, 2)
    row = QHBoxLayout()
    self.accept_button = QPushButton("Accept")
    self.accept_button.setObjectName("accept_button")
    self.accept_button.clicked.connect(self.accept_selected)
    self.reject_button = QPushButton("Reject")
    self.reject_button.setObjectName("reject_button")
    self.reject_button.clicked.connect(self.reject_selected)
    self.accept_all_button = QPushButton("Accept all")
    self.accept_all_button.setObjectName("accept_all_button")
    self.accept_all_button.clicked.connect(self.accept_all)
    self.reject_all_button = QPushButton("Reject all")
    self.reject_all_button.setObjectName("reject_all_button")
    self.reject_all_button.clicked.connect(self.reject_all)
    for b in (self.accept_button, self.reject_button, self.accept_all_button, self.reject_all_button):
        row.addWidget(b)
    lay.addLayout(row)
    lay.addWidget(QLabel("<b>Constraints</b>"))
    self.constraint_list = QListWidget()
    self.constraint_list.setObjectName("constraint_list")
    self.constraint_list.currentRowChanged.connect(self._constraint_row)
    lay.addWidget(self.constraint_list, 3)
    angle_row = QHBoxLayout()
    angle_row.addWidget(QLabel("Angle of the selected line"))
    self.angle_box = QDoubleSpinBox()
    self.angle_box.setObjectName("angle_box")
    self.angle_box.setRange(-180, 180)
    self.angle_box.setDecimals(1)
    self.angle_box.setSuffix("\u00b0")
    self.angle_box.editingFinished.connect(self._angle_edited)
    angle_row.addWidget(self.angle_box)
    lay.addLayout(angle_row)
    self.dock = QDockWidget("Correction", self)
    self.dock.setObjectName("perspective_dock")
    self.dock.setWidget(panel)
    self.dock.setFeatures(QDockWidget.DockWidgetFeature.DockWidgetMovable)
    self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, self.dock)
