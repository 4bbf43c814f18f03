"""The comparison toolbar: mode, blend opacity, flicker rate and checker size, bound both ways to
the window's :class:`ViewOptions` (a change from a menu or a loaded session shows here too)."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QComboBox, QDoubleSpinBox, QLabel, QSlider, QSpinBox, QToolBar

from ..model.model import COMPARISON_MODES, ViewOptions

__all__ = ["CompareToolbar"]


class CompareToolbar(QToolBar):
    def __init__(self, options: ViewOptions, parent=None):
        super().__init__("Compare", parent)
        self.setObjectName("compare_toolbar")
        self.options = options
        self.addWidget(QLabel(" Compare: "))
        self.mode_combo = QComboBox()
        self.mode_combo.setObjectName("mode_combo")
        self.mode_combo.addItems(COMPARISON_MODES)
        self.mode_combo.setCurrentText(options.mode)
        self.mode_combo.currentTextChanged.connect(lambda m: setattr(options, "mode", m))
        self.addWidget(self.mode_combo)
        self.addWidget(QLabel("  Opacity "))
        self.opacity_slider = QSlider(Qt.Orientation.Horizontal)
        self.opacity_slider.setObjectName("opacity_slider")
        self.opacity_slider.setRange(0, 100)
        self.opacity_slider.setFixedWidth(140)
        self.opacity_slider.setValue(round(options.opacity * 100))
        self.opacity_slider.valueChanged.connect(lambda v: setattr(options, "opacity", v / 100))
        self.addWidget(self.opacity_slider)
        self.addWidget(QLabel("  Flicker "))
        self.flicker_spin = QDoubleSpinBox()
        self.flicker_spin.setObjectName("flicker_spin")
        self.flicker_spin.setRange(0.2, 20)
        self.flicker_spin.setSuffix(" Hz")
        self.flicker_spin.setValue(options.flicker_hz)
        self.flicker_spin.valueChanged.connect(lambda v: setattr(options, "flicker_hz", v))
        self.addWidget(self.flicker_spin)
        self.addWidget(QLabel("  Squares "))
        self.checker_spin = QSpinBox()
        self.checker_spin.setObjectName("checker_spin")
        self.checker_spin.setRange(4, 2000)
        self.checker_spin.setSuffix(" px")
        self.checker_spin.setToolTip("Checker square size, in reference photo pixels")
        self.checker_spin.setValue(options.checker_px)
        self.checker_spin.valueChanged.connect(lambda v: setattr(options, "checker_px", v))
        self.addWidget(self.checker_spin)
        options.events.changed.connect(self._on_option)

    def _on_option(self, name: str, value) -> None:
        if name == "mode":
            self.mode_combo.setCurrentText(value)
        elif name == "opacity":
            self.opacity_slider.setValue(round(value * 100))
        elif name == "flicker_hz":
            self.flicker_spin.setValue(value)
        elif name == "checker_px":
            self.checker_spin.setValue(value)

    def disconnect_options(self) -> None:
        self.options.events.changed.disconnect(self._on_option)
