"""The side panel listing the pairs: number and colour, kind, residual and edge agreement, on/off.
It draws the model and turns what the person changes into undoable edits through
``commit(before, after, text, merge_key)``."""
from __future__ import annotations

from collections.abc import Sequence

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QColor, QIcon, QKeyEvent, QPixmap
from PySide6.QtWidgets import (
    QAbstractItemView,
    QComboBox,
    QHeaderView,
    QTableWidget,
    QTableWidgetItem,
    QWidget,
)

from asapcore import LinePair, PointPair
from asapcore.io.session import Session
from asapcore.rendering.agreement import Agreement
from asapcore.solve.fold_rule import held_against_folding

from ..model import edits
from ..model.model import Selection, SessionModel
from ..model.solving import SolveResult
from .canvas import pair_colour
from .commands import Commit
from .subscriptions import Subscriptions

__all__ = ["PairTable", "agreement_text"]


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
                    if held_against_folding(warp):
                        tip = ("Held only this close: holding this pair exactly would fold the photo"
                               + ("." if miss is None else f"; it misses by {miss:.2g} px."))
                    else:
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
