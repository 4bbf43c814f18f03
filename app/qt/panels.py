"""Side panel widgets: the list of pairs and the method parameters.  They draw the model and
turn user input into undoable edits through ``commit(before, after, text, merge_key)``."""
from __future__ import annotations

import math
from collections.abc import Sequence
from typing import cast

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor, QIcon, QKeyEvent, QPixmap
from PySide6.QtWidgets import (
    QAbstractItemView,
    QCheckBox,
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QHeaderView,
    QLabel,
    QSlider,
    QSpinBox,
    QTableWidget,
    QTableWidgetItem,
    QWidget,
)

from asapcore import LinePair, PointPair
from asapcore import methods as registry
from asapcore.io.session import Method, Session
from asapcore.limits import MAX_CELLS
from asapcore.mesh.energy import preset
from asapcore.methods import Param
from asapcore.methods.for_session import method_with
from asapcore.rendering.agreement import Agreement
from asapcore.solve.constraints import BORDER_CONDITIONS

from ..model import edits
from ..model.model import Selection, SessionModel
from ..model.solving import SolveResult
from .canvas import pair_colour
from .commands import Commit
from .subscriptions import Subscriptions

__all__ = ["PairTable", "MethodPanel", "METHOD_NAMES", "BetaSlider"]

METHOD_NAMES = registry.names()
#: Method fields shown by their own widgets; the other parameters of a method get a generated row
_FIELD_ROWS = ("alpha", "beta", "cells", "samples_per_cell", "border")
BETA_LOG_RANGE = (-5.0, 1.0)
#: the widget a generated parameter row edits, by the parameter's kind
ParamWidget = QComboBox | QCheckBox | QDoubleSpinBox


def _swatch(colour: QColor) -> QIcon:
    pm = QPixmap(14, 14)
    pm.fill(colour)
    return QIcon(pm)


class PairTable(QTableWidget):
    """Line and point pairs: number, colour, kind, edge offset, enabled.

    The third column is the image agreement of a line pair (:mod:`asapcore.rendering.agreement`): how far the
    warped modern edge lies from the vintage edge along the segment, and how sure that is.  With
    exact constraints the residual is 0 px by construction and says nothing; a stated precision or a
    conflict still shows its miss there.
    """

    COLUMNS = ("#", "kind", "edge offset", "on")
    deleteRequested = Signal()

    def __init__(self, model: SessionModel, commit: Commit, parent: QWidget | None = None):
        super().__init__(0, len(self.COLUMNS), parent)
        self.setObjectName("pair_table")
        # not ``self.model``: that would hide QAbstractItemView.model()
        self.session_model = model
        self.commit = commit
        self.setHorizontalHeaderLabels(self.COLUMNS)
        self.verticalHeader().hide()
        self.setSelectionBehavior(QAbstractItemView.SelectionBehavior.SelectRows)
        self.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.setEditTriggers(QAbstractItemView.EditTrigger.NoEditTriggers)
        hh = self.horizontalHeader()
        hh.setSectionResizeMode(0, QHeaderView.ResizeMode.ResizeToContents)
        hh.setSectionResizeMode(1, QHeaderView.ResizeMode.Stretch)
        hh.setSectionResizeMode(2, QHeaderView.ResizeMode.ResizeToContents)
        hh.setSectionResizeMode(3, QHeaderView.ResizeMode.ResizeToContents)
        self._structure: tuple | None = None
        self._ids: list[object] = []
        self._syncing = False
        self.itemSelectionChanged.connect(self._on_row_selected)
        self.itemChanged.connect(self._on_item_changed)
        self._subscriptions = Subscriptions(
            (model.events.session, self._on_session),
            (model.events.result, self._on_result),
            (model.events.selection, self._on_selection),
            (model.events.agreement, self._on_result),
        )

    def disconnect_model(self) -> None:
        self._subscriptions.disconnect()

    def row_of(self, pair_id: object) -> int:
        return self._ids.index(pair_id) if pair_id in self._ids else -1

    def _on_session(self, session: Session | None, phase: str) -> None:
        pairs = edits.all_pairs(session) if session is not None else ()
        structure = tuple((p.id, getattr(p, "kind", "point"), p.enabled) for p in pairs)
        if structure != self._structure:
            self._rebuild(pairs)
            self._structure = structure
            self._update_residuals()

    def _rebuild(self, pairs: Sequence[LinePair | PointPair]) -> None:
        self._syncing = True
        try:
            self.setRowCount(len(pairs))
            self._ids = [p.id for p in pairs]
            for row, pair in enumerate(pairs):
                num = QTableWidgetItem(_swatch(pair_colour(pair.id)), str(pair.id))
                num.setData(Qt.ItemDataRole.UserRole, pair.id)
                self.setItem(row, 0, num)
                if isinstance(pair, LinePair):
                    combo = QComboBox()
                    combo.addItems(edits.EDITABLE_KINDS)
                    combo.setCurrentText(pair.kind)
                    combo.setObjectName(f"kind_{pair.id}")
                    combo.currentTextChanged.connect(lambda kind, pid=pair.id: self._set_kind(pid, kind))
                    self.setCellWidget(row, 1, combo)
                else:
                    self.removeCellWidget(row, 1)
                    self.setItem(row, 1, QTableWidgetItem("point"))
                self.setItem(row, 2, QTableWidgetItem(""))
                on = QTableWidgetItem()
                on.setFlags(Qt.ItemFlag.ItemIsUserCheckable | Qt.ItemFlag.ItemIsEnabled | Qt.ItemFlag.ItemIsSelectable)
                on.setCheckState(Qt.CheckState.Checked if pair.enabled else Qt.CheckState.Unchecked)
                self.setItem(row, 3, on)
            self._on_selection(self.session_model.selection)
        finally:
            self._syncing = False

    def _on_result(self, result: SolveResult | dict | None) -> None:  # also the agreement event's dict
        self._update_residuals()

    def _update_residuals(self) -> None:
        warp = self.session_model.warp
        result = self.session_model.result
        bad = result.conflict_ids if result is not None else set()
        self._syncing = True
        try:
            for row, pid in enumerate(self._ids):
                item = self.item(row, 2)
                if item is None:
                    continue
                value = warp.residuals.get(pid) if warp is not None else None
                text, tip, colour = agreement_text(self.session_model.agreement.get(pid), value)
                if pid in bad:
                    miss = dict(getattr(warp, "conflicts", {}) or {}).get(pid) if warp is not None else None
                    text = "conflict" if miss is None else f"conflict {miss:.2g} px"
                    tip = ("This pair contradicts others: the warp cannot hold it"
                           + ("." if miss is None else f"; it misses by {miss:.2g} px."))
                    colour = QColor("red")
                item.setText(text)
                item.setToolTip(tip)
                item.setForeground(colour or self.palette().text().color())
        finally:
            self._syncing = False

    def _on_selection(self, selection: Selection | None) -> None:
        self._syncing = True
        try:
            row = self.row_of(selection.pair_id) if selection is not None else -1
            if row < 0:
                self.clearSelection()
            elif self.currentRow() != row or not self.selectionModel().isRowSelected(row):
                self.selectRow(row)
        finally:
            self._syncing = False

    def _on_row_selected(self) -> None:
        if self._syncing:
            return
        rows = {i.row() for i in self.selectedIndexes()}
        if not rows:
            return
        pid = self._ids[min(rows)]
        sel = self.session_model.selection
        if sel is None or sel.pair_id != pid:
            self.session_model.select(Selection(pid, sel.side if sel is not None else "moving", None))

    def _on_item_changed(self, item: QTableWidgetItem) -> None:
        if self._syncing or item.column() != 3:
            return
        pid = self._ids[item.row()]
        before = self.session_model.session
        on = item.checkState() == Qt.CheckState.Checked
        after = edits.set_enabled(before, pid, on)
        self.commit(before, after, f"{'Enable' if on else 'Disable'} pair {pid}", None)

    def _set_kind(self, pid: object, kind: str) -> None:
        if self._syncing:
            return
        before = self.session_model.session
        after = edits.set_kind(before, pid, kind, self.session_model.warp)
        self.commit(before, after, f"Make pair {pid} {kind}", None)

    def keyPressEvent(self, event: QKeyEvent) -> None:
        if event.key() in (Qt.Key.Key_Delete, Qt.Key.Key_Backspace):
            self.deleteRequested.emit()
            event.accept()
            return
        super().keyPressEvent(event)


def agreement_text(agreement: Agreement | None, residual: float | None) -> tuple[str, str, QColor | None]:
    """(cell text, tooltip, colour or None) of a pair's edge-offset cell."""
    miss = f"; the constraint misses by {residual:.2f} px" if residual is not None and residual >= 0.05 else ""
    if agreement is None:
        return (f"{residual:.2f} px" if miss else ""), "Measured after the warp settles." + miss, None
    if not agreement.measured or agreement.confidence < 0.15:
        return "no clear edge", "The photos show no clear common edge along this segment" + miss + ".", QColor(140, 140, 140)
    pct = round(100 * agreement.confidence)
    # the sign: + is towards the right of the segment as drawn from its first endpoint, on screen
    tip = (f"The warped modern edge lies {abs(agreement.offset):.2f} px off the vintage edge, across the "
           f"segment ({'right' if agreement.offset > 0 else 'left'} of it, seen from its first endpoint; "
           f"confidence {pct}%){miss}.")
    colour = QColor(140, 140, 140) if agreement.confidence < 0.4 else (
        QColor(240, 170, 60) if abs(agreement.offset) >= 1.0 else None)
    return f"{agreement.offset:+.1f} px \u00b7 {pct}%", tip, colour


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

