"""The side panel of the method's parameters: the method, beta (a log slider), grid cells, samples
per cell, border, and a generated row for each other parameter of the registry's method.  It draws
the model and turns what the person changes into undoable edits through
``commit(before, after, text, merge_key)``."""
from __future__ import annotations

import math
from typing import cast

from PySide6.QtCore import Qt
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QSlider,
    QSpinBox,
    QWidget,
)

from asapcore import methods as registry
from asapcore.io.session import Method, Session
from asapcore.limits import MAX_CELLS
from asapcore.mesh.energy import preset
from asapcore.methods import Param
from asapcore.methods.for_session import method_with
from asapcore.solve.constraints import BORDER_CONDITIONS

from ..model import edits
from ..model.model import SessionModel
from ..model.solving import SolveResult
from .commands import Commit
from .subscriptions import Subscriptions

__all__ = ["MethodPanel", "METHOD_NAMES", "BetaSlider", "BETA_LOG_RANGE"]

METHOD_NAMES = registry.names()
#: Method fields shown by their own widgets; the other parameters of a method get a generated row
_FIELD_ROWS = ("alpha", "beta", "cells", "samples_per_cell", "border")
BETA_LOG_RANGE = (-5.0, 1.0)
#: the widget a generated parameter row edits, by the parameter's kind
ParamWidget = QComboBox | QCheckBox | QDoubleSpinBox


class BetaSlider(QSlider):
    """A horizontal slider over log10(beta) in :data:`BETA_LOG_RANGE`, 100 steps per decade."""

    def __init__(self, parent: QWidget | None = None):
        super().__init__(Qt.Orientation.Horizontal, parent)
        lo, hi = BETA_LOG_RANGE
        self.setRange(int(lo * 100), int(hi * 100))
        self.setPageStep(25)
        self.setSingleStep(5)

    def beta(self) -> float:
        return 10.0 ** (self.value() / 100.0)

    def set_beta(self, beta: float) -> None:
        self.setValue(int(round(math.log10(max(beta, 1e-12)) * 100)))


class MethodPanel(QWidget):
    """Method (energy preset), beta (log slider), grid cells, samples per cell, border."""

    def __init__(self, model: SessionModel, commit: Commit, parent: QWidget | None = None):
        super().__init__(parent)
        self.setObjectName("method_panel")
        self.model = model
        self.commit = commit
        self._syncing = False
        self._drag_before: Session | None = None
        self._shown: Method | None = None
        form = QFormLayout(self)
        self.method = QComboBox()
        self.method.setObjectName("method_combo")
        for name in METHOD_NAMES:
            label = registry.spec(name).label if name in registry.names() else name
            self.method.addItem(label, name)
            if name in registry.names():
                self.method.setItemData(self.method.count() - 1, registry.spec(name).summary, Qt.ItemDataRole.ToolTipRole)
        self.method.setToolTip("The warping method: Auto (the default) chooses per session between the "
                               "homography, AAAP-H and AAAP by how well each predicts a left-out line; "
                               "View > Compare Methods shows them side by side.")
        form.addRow("Method", self.method)
        # what auto chose at the last solve, with the leave-one-line-out scores in its tooltip
        self.auto_choice = QLabel()
        self.auto_choice.setObjectName("auto_choice")
        form.addRow("Chosen", self.auto_choice)
        self._form = form
        self._param_widgets: dict[str, tuple[Param, ParamWidget]] = {}
        self._param_rows: list[ParamWidget] = []
        self._param_method: str | None = None
        row = QHBoxLayout()
        self.beta = BetaSlider()
        self.beta.setObjectName("beta_slider")
        self.beta_label = QLabel()
        self.beta_label.setMinimumWidth(58)
        row.addWidget(self.beta, 1)
        row.addWidget(self.beta_label)
        form.addRow("Beta", row)
        self.alpha_label = QLabel()
        form.addRow("Alpha", self.alpha_label)
        self.cells = QSpinBox()
        self.cells.setObjectName("cells_spin")
        self.cells.setRange(4, MAX_CELLS)
        self.cells.setKeyboardTracking(False)
        self.cells.setToolTip("Grid cells along the long side of the moving photo")
        form.addRow("Grid cells", self.cells)
        self.samples = QDoubleSpinBox()
        self.samples.setObjectName("samples_spin")
        self.samples.setRange(0.25, 16.0)
        self.samples.setSingleStep(0.25)
        self.samples.setKeyboardTracking(False)
        form.addRow("Samples per cell", self.samples)
        self.border = QComboBox()
        self.border.setObjectName("border_combo")
        self.border.addItems(BORDER_CONDITIONS)
        form.addRow("Border", self.border)
        self.method.currentIndexChanged.connect(self._on_method)
        self.beta.valueChanged.connect(self._on_beta_moved)
        self.beta.sliderPressed.connect(self._on_beta_pressed)
        self.beta.sliderReleased.connect(self._on_beta_released)
        self.cells.valueChanged.connect(lambda v: self._set("cells", int(v), f"Grid cells {v}"))
        self.samples.valueChanged.connect(lambda v: self._set("samples_per_cell", float(v), f"Samples per cell {v}"))
        self.border.currentTextChanged.connect(lambda v: self._set("border", v, f"Border {v}"))
        self._subscriptions = Subscriptions((model.events.result, self._on_result), (model.events.session, self._on_session))
        self.show_method(Method())
        self.setEnabled(False)

    def disconnect_model(self) -> None:
        self._subscriptions.disconnect()

    def _on_result(self, result: SolveResult | None) -> None:
        report = getattr(getattr(result, "warp", None), "info", {}).get("auto") if result is not None else None
        if report and self._choosing and report.get("reason") == "kept from the last settled edit":
            return  # a drag frame's result: the settled edit's choice is still being made
        self._choosing = False
        if not report:
            self.auto_choice.setText("" if self._shown is None or self._shown.name != "auto" else "-")
            self.auto_choice.setToolTip("")
            return
        self.auto_choice.setText(report["choice"])
        scores = "; ".join(f"{k} {v:.2f} px" for k, v in report["loo_rms_px"].items())
        self.auto_choice.setToolTip(f"{report['reason']} ({report['lines']} lines)" + (f": {scores}" if scores else ""))

    _choosing = False

    def _on_session(self, session: Session | None, phase: str) -> None:
        self.setEnabled(session is not None)
        if session is not None:
            self.show_method(session.method)
            if session.method.name == "auto" and phase == "changed":
                # a settled edit: auto chooses again on the worker (leave-one-line-out over its
                # candidates, up to a few seconds on a session's first solve): say so until it is done
                self._choosing = True
                self.auto_choice.setText("choosing\u2026")
                self.auto_choice.setToolTip("Leave-one-line-out over the candidates: each line is left out in "
                                            "turn and predicted by the others")

    def show_method(self, m: Method) -> None:
        """Put the values of a Method into the widgets (no edit results)."""
        if m == self._shown:
            return
        self._shown = m
        self._syncing = True
        try:
            i = self.method.findData(m.name)
            if i >= 0:
                self.method.setCurrentIndex(i)
            # "Chosen" says what auto picked: an empty row under any other method read as a fault
            self._form.setRowVisible(self.auto_choice, m.name == "auto")
            self._show_params(m)
            if not self.beta.isSliderDown():
                self.beta.set_beta(m.beta)
            self.beta_label.setText(f"{m.beta:.3g}")
            self.alpha_label.setText(f"{m.alpha:.4g}")
            self.cells.setValue(int(m.cells))
            self.samples.setValue(float(m.samples_per_cell))
            self.border.setCurrentText(m.border)
        finally:
            self._syncing = False

    def _set(self, field: str, value: object, text: str) -> None:
        if self._syncing or self.model.session is None:
            return
        before = self.model.session
        if getattr(before.method, field) == value:
            return
        self.commit(before, edits.set_method(before, **{field: value}), text, ("method", field))

    def _on_method(self, index: int) -> None:
        if self._syncing or self.model.session is None:
            return
        name = self.method.itemData(index)
        before = self.model.session
        if name in registry.names():
            m = method_with(before.method, name)
            after = edits.set_method(before, name=m.name, alpha=m.alpha, beta=m.beta, params=m.params)
        else:
            p = preset(name)
            after = edits.set_method(before, name=name, alpha=p.alpha, beta=p.beta, params={})
        self.commit(before, after, f"Method {name}", None)

    # --- the method's own parameters ---------------------------------------------------------
    def _show_params(self, m: Method) -> None:
        """Rows for the method's parameters other than the fixed ones, and the fixed rows only
        where the method has them."""
        name = m.name if m.name in registry.names() else None
        spec = registry.spec(name) if name else None
        has = {p.name for p in spec.params} if spec else set(_FIELD_ROWS)
        for widget, fname in ((self.beta, "beta"), (self.cells, "cells"), (self.samples, "samples_per_cell"),
                              (self.border, "border")):
            widget.setEnabled(fname in has)
        self.beta_label.setEnabled("beta" in has)
        if name != self._param_method:
            for row in self._param_rows:
                self._form.removeRow(row)
            self._param_rows, self._param_widgets = [], {}
            self._param_method = name
            for p in (spec.params if spec else ()):
                if p.name in _FIELD_ROWS:
                    continue
                w = self._param_widget(p)
                w.setObjectName(f"param_{p.name}")
                w.setToolTip(p.help)
                label = p.name.replace("_", " ").capitalize()
                self._form.addRow(label, w)
                self._param_rows.append(w)
                self._param_widgets[p.name] = (p, w)
        values = registry.check_params(name, {k: v for k, v in m.params.items() if k in has}) if spec and name else {}
        for pname, (p, w) in self._param_widgets.items():
            self._put(p, w, values.get(pname, p.default))

    def _param_widget(self, p: Param) -> ParamWidget:
        if p.kind == "choice":
            choice = QComboBox()
            for c in p.choices:
                choice.addItem(str(c), c)
            choice.currentIndexChanged.connect(lambda i, p=p, w=choice: self._set_param(p, w.itemData(i)))
            return choice
        if p.kind == "bool":
            check = QCheckBox()
            check.toggled.connect(lambda on, p=p: self._set_param(p, bool(on)))
            return check
        if p.kind == "precision":
            precision = QComboBox()
            precision.setEditable(True)
            precision.addItems(["exact", "0.5", "1", "2", "4"])
            precision.setToolTip("exact: the lines hold exactly (the paper); a number: how precisely (px) they were drawn")
            precision.activated.connect(lambda i, p=p, w=precision: self._set_param(p, w.itemText(i)))
            precision.lineEdit().editingFinished.connect(lambda p=p, w=precision: self._set_param(p, w.currentText()))
            return precision
        number = QDoubleSpinBox()
        number.setDecimals(0 if p.kind == "int" else 4)
        number.setRange(p.minimum if p.minimum is not None else -1e9, p.maximum if p.maximum is not None else 1e9)
        number.setKeyboardTracking(False)
        number.valueChanged.connect(lambda v, p=p: self._set_param(p, int(v) if p.kind == "int" else float(v)))
        return number

    def _put(self, p: Param, w: ParamWidget, value: object) -> None:
        """Show a checked parameter value in its widget (made by :meth:`_param_widget` for ``p``)."""
        was, self._syncing = self._syncing, True
        try:
            if isinstance(w, QCheckBox):
                w.setChecked(bool(value))
            elif isinstance(w, QDoubleSpinBox):
                w.setValue(float(cast(float, value)))
            elif p.kind == "precision":
                w.setCurrentText("exact" if value is None else f"{value:g}")
            else:
                w.setCurrentIndex(max(0, w.findData(value)))
        finally:
            self._syncing = was

    def _set_param(self, p: Param, value: object) -> None:
        if self._syncing or self.model.session is None:
            return
        before = self.model.session
        m = before.method
        try:
            value = p.check(value)
            new = method_with(m, m.name, **{p.name: value})
        except ValueError as exc:
            self.setToolTip(str(exc))
            self._show_params(m)  # back to the session's value
            return
        if new == m:
            return
        shown = "exact" if value is None else value
        self.commit(before, edits.set_method(before, params=new.params), f"{p.name.replace('_', ' ').capitalize()} {shown}",
                    ("method", p.name))

    def _on_beta_pressed(self) -> None:
        self._drag_before = self.model.session

    def _on_beta_moved(self, value: int) -> None:
        if self._syncing or self.model.session is None:
            return
        beta = self.beta.beta()
        self.beta_label.setText(f"{beta:.3g}")
        if self.beta.isSliderDown() and self._drag_before is not None:
            self.model.set_session(edits.set_method(self._drag_before, beta=beta), "changing")
        else:
            self._set("beta", beta, f"Beta {beta:.3g}")

    def _on_beta_released(self) -> None:
        before, self._drag_before = self._drag_before, None
        if before is None:
            return
        beta = self.beta.beta()
        after = edits.set_method(before, beta=beta)
        if after == before:
            self.model.set_session(before, "changed")
        else:
            self.commit(before, after, f"Beta {beta:.3g}", ("method", "beta"))
