"""The perspective-correction window: one photo, its segments, the corrected photo beside it.

State is one frozen value (:class:`PerspectiveState`: the session and the pending suggestions);
every edit replaces it through an undo command, so accepting a suggestion, a quick action, a
drawn line, a dragged handle or a framing change is each one undo step.  A worker thread solves
the latest snapshot and renders the preview; stale results are dropped by their request id.
"""
from __future__ import annotations

import os
import threading
import traceback
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, QSettings, Qt, QThread, Signal, Slot
from PySide6.QtGui import QAction, QActionGroup, QKeySequence, QUndoCommand, QUndoStack
from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDockWidget,
    QDoubleSpinBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QMainWindow,
    QMessageBox,
    QPushButton,
    QToolBar,
    QVBoxLayout,
    QWidget,
)

from asapcore import LinePair
from asapcore.io.export import write_warped
from asapcore.io.session import Method
from asapcore.perspective import correct as P
from asapcore.perspective.linefind import Suggestion, propose
from asapcore.rendering.framing import Framing

from .. import gcguard
from ..model import core
from ..model.perspective_live import PerspectiveRequest, PerspectiveSolver
from . import filedialogs
from .perspective_canvas import KIND_COLOURS, PerspectiveCanvas
from .worker import Job

__all__ = ["PerspectiveState", "PerspectiveWindow", "PREVIEW_PIXELS", "default_export_path"]

#: long side of the photo copy the live preview is rendered from
PREVIEW_PIXELS = 1000
METHODS = {"AAAP (grid)": "aaap", "ASAP (grid)": "asap", "Global homography": "homography"}
FRAMING_LABELS = {"crop": "Crop to the largest full rectangle", "fit": "Fit the whole photo", "keep": "Keep the photo's frame"}


@dataclass(frozen=True)
class PerspectiveState:
    """What an undo step restores: the session and the suggestions still to decide on."""

    session: object
    suggestions: tuple = ()


class _StateCommand(QUndoCommand):
    def __init__(self, window, before: PerspectiveState, after: PerspectiveState, text: str):
        super().__init__(text)
        self._w, self._before, self._after = window, before, after

    def redo(self) -> None:
        self._w._set_state(self._after)

    def undo(self) -> None:
        self._w._set_state(self._before)


class _Worker(QThread):
    """Solves the latest request; a newer one replaces a pending one (superseded, never run)."""

    result_ready = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setObjectName("rephoto-perspective-solver")
        self._cond = threading.Condition()
        self._pending = None
        self._solver = PerspectiveSolver()

    def start(self, *args) -> None:
        from . import worker

        worker._keep(self)  # seen by the "no thread left running" checks, never collected while running
        super().start(*args)

    def submit(self, request) -> None:
        with self._cond:
            self._pending = request
            self._cond.notify()

    def run(self) -> None:
        while not self.isInterruptionRequested():
            with self._cond:
                while self._pending is None:
                    if self.isInterruptionRequested():
                        return
                    self._cond.wait(0.2)
                request, self._pending = self._pending, None
            try:
                result = self._solver.run(request)
            except Exception:  # never let the worker die silently
                traceback.print_exc()
                continue
            if self.isInterruptionRequested():
                return
            self.result_ready.emit(result)

    def stop(self) -> None:
        self.requestInterruption()
        with self._cond:
            self._cond.notify_all()
        self.quit()
        self.wait()


class _Relay(QObject):
    """Receives worker signals on the GUI thread (queued) and hands them to the window."""

    def __init__(self, window):
        super().__init__()
        self._w = window

    @Slot(object)
    def on_result(self, result) -> None:
        self._w._on_result(result)

    @Slot(float)
    def on_progress(self, fraction: float) -> None:
        self._w.statusBar().showMessage(f"Exporting at full resolution\u2026 {100 * fraction:.0f} %")

    @Slot(object, object)
    def on_job_done(self, job, value) -> None:
        self._w._on_job_done(job, value)

    @Slot(object, str)
    def on_job_failed(self, job, message: str) -> None:
        self._w._on_job_failed(job, message)


def default_export_path(session) -> str:
    p = Path(session.moving_path)
    return str(p.with_name(p.stem + "-corrected.png"))


class PerspectiveWindow(QMainWindow):
    """Correct the perspective of one photo.

    Parameters
    ----------
    session : a Session whose ``mode`` is "perspective".
    path : the session file it came from, or None (untitled).
    detect : find suggestions when the photo is loaded.
    """

    closed = Signal(object)

    def __init__(self, session, path: str | None = None, detect: bool = True, settings: QSettings | None = None,
                 parent=None):
        super().__init__(parent)
        if getattr(session, "mode", "rephoto") != "perspective":
            raise ValueError("a PerspectiveWindow needs a perspective session")
        self.setObjectName("perspective_window")
        self.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose, False)
        self.path = path
        self.state = PerspectiveState(session, ())
        self.saved_state = self.state if path else None
        self.selected = None
        self.result = None
        self.photo = None
        self.photo_size = None
        self.display = None
        self.errors_shown: list[tuple[str, str]] = []
        self.exported: list[str] = []
        self.method = "homography" if session.view.get("perspective_method") == "homography" else "grid"
        self._request_id = 0
        self._shown_id = -1
        self._jobs: list[Job] = []
        self.undo_stack = QUndoStack(self)
        self.undo_stack.indexChanged.connect(self._on_undo_index)
        self.canvas = PerspectiveCanvas(self)
        self.setCentralWidget(self.canvas)
        self._relay = _Relay(self)
        gcguard.install()  # Qt objects are never collected on a worker thread
        self._worker = _Worker()
        self._worker.result_ready.connect(self._relay.on_result, Qt.ConnectionType.QueuedConnection)
        self._worker.start()
        self._build_actions()
        self._build_dock()
        self._build_menus()
        self.statusBar().showMessage("Draw verticals (V) or press \u201cMake verticals vertical\u201d.")
        self.resize(1280, 760)
        self._load_photo(detect)
        self._refresh()

    # =================================================================== set-up
    def _act(self, text, slot, shortcut=None, checkable=False, name=None, tip=None) -> QAction:
        a = QAction(text, self)
        if shortcut:
            a.setShortcut(QKeySequence(shortcut))
        a.setCheckable(checkable)
        if name:
            a.setObjectName(name)
        if tip:
            a.setToolTip(tip)
            a.setStatusTip(tip)
        a.triggered.connect(slot)
        self.addAction(a)
        return a

    def _build_actions(self) -> None:
        A = self._act
        self.act_new = A("New &Perspective Correction\u2026", self.new_correction, name="act_new_perspective")
        self.act_open = A("&Open Session\u2026", self.open_dialog, "Ctrl+O", name="act_open")
        self.act_save = A("&Save", self.save, QKeySequence.StandardKey.Save, name="act_save")
        self.act_save_as = A("Save &As\u2026", self.save_as, "Ctrl+Shift+S", name="act_save_as")
        self.act_export = A("&Export Corrected Photo\u2026", lambda: self.export(), "Ctrl+E", name="act_export")
        self.act_close = A("&Close", self.close, QKeySequence.StandardKey.Close, name="act_close")
        self.act_undo = self.undo_stack.createUndoAction(self, "&Undo")
        self.act_undo.setShortcut(QKeySequence.StandardKey.Undo)
        self.act_undo.setObjectName("act_undo")
        self.act_redo = self.undo_stack.createRedoAction(self, "&Redo")
        self.act_redo.setShortcuts([QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")])
        self.act_redo.setObjectName("act_redo")
        self.act_delete = A("&Delete", self.delete_selected, QKeySequence.StandardKey.Delete, name="act_delete")
        self.act_verticals = A("Make &Verticals Vertical", lambda: self.quick("verticals"), "Ctrl+Shift+V",
                               name="act_quick_verticals", tip="Straighten the detected vertical edges")
        self.act_horizontals = A("&Level Horizontals", lambda: self.quick("horizontals"), "Ctrl+Shift+H",
                                 name="act_quick_horizontals", tip="Level the detected horizontal edges")
        self.act_both = A("&Both", lambda: self.quick("both"), "Ctrl+Shift+B", name="act_quick_both",
                          tip="Straighten verticals and level horizontals")
        self.act_suggest = A("&Suggest Segments", lambda: self.suggest(), "Ctrl+Shift+G", name="act_suggest")
        self.act_accept_all = A("&Accept All Suggestions", self.accept_all, name="act_accept_all")
        self.act_reject_all = A("&Reject All Suggestions", self.reject_all, name="act_reject_all")
        self.act_accept = A("Accept Suggestion", self.accept_selected, "Return", name="act_accept")
        self.act_reject = A("Reject Suggestion", self.reject_selected, "Backspace", name="act_reject")
        self.tool_actions = {}
        group = QActionGroup(self)
        for tool, label, key in (("select", "Select / Move", "S"), ("vertical", "Vertical Line", "V"),
                                 ("horizontal", "Horizontal Line", "H"), ("angle", "Line at an Angle", "A"),
                                 ("move", "Move a Line", "M"), ("pin", "Pin a Point", "P")):
            a = A(label, lambda checked=False, t=tool: self.canvas.set_tool(t), key, checkable=True, name=f"tool_{tool}")
            group.addAction(a)
            self.tool_actions[tool] = a
        self.tool_actions["select"].setChecked(True)
        self.canvas.toolChanged.connect(lambda t: self.tool_actions[t].setChecked(True))
        self.act_beside = A("Corrected Photo &Beside", self._toggle_beside, "B", checkable=True, name="act_beside")
        self.act_beside.setChecked(True)
        self.act_compare = A("&Compare with the Global Homography", self._toggle_compare, "G", checkable=True,
                             name="act_compare", tip="A third view: the homography a perspective tool computes")
        self.act_over = A("Corrected Photo &Over the Original", self._toggle_over, "O", checkable=True, name="act_over")

    def _build_dock(self) -> None:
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

    def _build_menus(self) -> None:
        mb = self.menuBar()
        f = mb.addMenu("&File")
        for a in (self.act_new, self.act_open, None, self.act_save, self.act_save_as, None, self.act_export, None,
                  self.act_close):
            f.addSeparator() if a is None else f.addAction(a)
        e = mb.addMenu("&Edit")
        for a in (self.act_undo, self.act_redo, None, self.act_delete, None, self.act_accept, self.act_reject,
                  self.act_accept_all, self.act_reject_all):
            e.addSeparator() if a is None else e.addAction(a)
        c = mb.addMenu("&Correct")
        for a in (self.act_verticals, self.act_horizontals, self.act_both, None, self.act_suggest):
            c.addSeparator() if a is None else c.addAction(a)
        t = mb.addMenu("&Tools")
        for a in self.tool_actions.values():
            t.addAction(a)
        v = mb.addMenu("&View")
        v.addAction(self.act_beside)
        v.addAction(self.act_over)
        v.addAction(self.act_compare)
        tb = QToolBar("Perspective")
        tb.setObjectName("perspective_toolbar")
        for a in (self.act_undo, self.act_redo, None, *self.tool_actions.values(), None, self.act_verticals,
                  self.act_horizontals, self.act_both, None, self.act_export):
            tb.addSeparator() if a is None else tb.addAction(a)
        self.addToolBar(tb)

    # =================================================================== photo
    def _load_photo(self, detect: bool) -> None:
        import cv2

        path = self.state.session.moving_path
        if not Path(path).is_file():
            # the photo moved: ask for it, keep the constraints (saving records the new place)
            found = self.ask_path("open", f"Locate the photo {Path(path).name}", str(Path(path).parent),
                                  filedialogs.PHOTO_FILTER)
            if found:
                self.state = PerspectiveState(self.state.session.with_images(moving=found), self.state.suggestions)
                path = self.state.session.moving_path
        try:
            photo = core.read_image(path)
        except Exception as exc:  # PhotoError, or whatever a broken file raises
            self.show_error("Cannot open the photo", f"{path} could not be read:\n\n{exc}\n\n"
                            "The constraints are kept; File > Save As keeps them for later.")
            return
        self.photo = photo
        px = photo.pixels
        display = core.photo_io.to_uint8(px) if px.dtype != np.uint8 else px
        if display.ndim == 2:
            display = np.repeat(display[:, :, None], 3, axis=2)
        display = np.ascontiguousarray(display[:, :, :3])
        self.display = display
        h, w = display.shape[:2]
        self.photo_size = (w, h)
        f = min(1.0, PREVIEW_PIXELS / max(w, h))
        self.preview_factor = f
        if f < 1.0:
            self.preview = cv2.resize(display, (max(1, round(w * f)), max(1, round(h * f))), interpolation=cv2.INTER_AREA)
            self.preview_factor = self.preview.shape[1] / w
        else:
            self.preview = display
        self.canvas.set_photo(display)
        if detect:
            self.suggest(replace_pending=True, background=True)

    # =================================================================== state
    def _set_state(self, state: PerspectiveState) -> None:
        self.state = state
        if self.selected is not None:
            kind, key = self.selected
            if kind == "suggestion" and key >= len(state.suggestions):
                self.selected = None
            elif kind == "line" and not any(p.id == key for p in state.session.line_pairs):
                self.selected = None
            elif kind == "point" and not any(p.id == key for p in state.session.point_pairs):
                self.selected = None
        self._refresh()

    def preview_state(self, state: PerspectiveState) -> None:
        """Show ``state`` during a drag without an undo step (the release commits)."""
        self.state = state
        self._refresh(lists=False)

    def commit(self, before: PerspectiveState, after: PerspectiveState, text: str) -> None:
        """Every edit: one command on the undo stack."""
        if after == before:
            self._set_state(before)
            return
        self.undo_stack.push(_StateCommand(self, before, after, text))

    def _edit_session(self, session, text: str, suggestions=None) -> None:
        s = self.state
        after = PerspectiveState(session, s.suggestions if suggestions is None else tuple(suggestions))
        self.commit(s, after, text)

    def _next_id(self) -> int:
        ids = [p.id for p in self.state.session.pairs if isinstance(p.id, int)]
        return max(ids, default=0) + 1

    def _refresh(self, lists: bool = True) -> None:
        s = self.state.session
        self.framing_box.setCurrentIndex(max(0, self.framing_box.findData(s.framing.mode)))
        self.aspect_box.setChecked(s.framing.keep_aspect)
        self.aspect_box.setEnabled(s.framing.mode == "crop")
        label = "Global homography" if self.method == "homography" else (
            "ASAP (grid)" if s.method.name == "asap" else "AAAP (grid)")
        self.method_box.setCurrentText(label)
        if lists:
            self._fill_lists()
        self._update_title()
        self.request_solve()
        self.canvas.update()

    def _fill_lists(self) -> None:
        self.suggestion_list.blockSignals(True)
        self.suggestion_list.clear()
        for _k, sug in enumerate(self.state.suggestions):
            item = QListWidgetItem(f"{sug.kind}  {sug.length:.0f} px, leaning {sug.tilt:+.1f}\u00b0")
            item.setForeground(KIND_COLOURS[sug.kind])
            self.suggestion_list.addItem(item)
        if self.selected and self.selected[0] == "suggestion":
            self.suggestion_list.setCurrentRow(self.selected[1])
        self.suggestion_list.blockSignals(False)
        self.constraint_list.blockSignals(True)
        self.constraint_list.clear()
        rows = []
        for line in self.state.session.line_pairs:
            what = {"flexible": "moved line", "linear": "moved line (linear)"}.get(line.kind, line.kind)
            if line.kind == "angle":
                what += f" {line.angle:.1f}\u00b0"
            res = self.result.residuals.get(line.id) if self.result is not None else None
            rows.append((("line", line.id), f"{line.id}: {what}" + ("" if res is None else f"  ({res:.2g} px)")))
        for pt in self.state.session.point_pairs:
            rows.append((("point", pt.id), f"{pt.id}: pinned point"))
        for key, text in rows:
            item = QListWidgetItem(text)
            item.setData(Qt.ItemDataRole.UserRole, key)
            self.constraint_list.addItem(item)
            if key == self.selected:
                self.constraint_list.setCurrentItem(item)
        self.constraint_list.blockSignals(False)
        line = self._selected_line()
        self.angle_box.setEnabled(line is not None and line.kind == "angle")
        if line is not None and line.kind == "angle":
            self.angle_box.setValue(line.angle)

    def _update_title(self) -> None:
        name = os.path.basename(self.path) if self.path else "untitled perspective correction"
        self.setWindowTitle(f"{name}[*] \u2014 Rephoto")
        self.setWindowModified(self.dirty)

    def _on_undo_index(self, *_) -> None:
        if not self._closed:
            self._update_title()

    _closed = False

    @property
    def dirty(self) -> bool:
        return self.saved_state is None or self.state.session != self.saved_state.session

    # =================================================================== selection
    def select(self, key) -> None:
        self.selected = key
        self._fill_lists()
        self.canvas.update()

    def _selected_line(self):
        if self.selected and self.selected[0] == "line":
            return next((p for p in self.state.session.line_pairs if p.id == self.selected[1]), None)
        return None

    def _suggestion_row(self, row: int) -> None:
        if row >= 0:
            self.selected = ("suggestion", row)
            self.canvas.update()

    def _constraint_row(self, row: int) -> None:
        item = self.constraint_list.item(row)
        if item is not None:
            self.selected = item.data(Qt.ItemDataRole.UserRole)
            line = self._selected_line()
            self.angle_box.setEnabled(line is not None and line.kind == "angle")
            if line is not None and line.kind == "angle":
                self.angle_box.setValue(line.angle)
            self.canvas.update()

    # =================================================================== edits
    def add_line(self, tool: str, a, b) -> None:
        a, b = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
        lid = self._next_id()
        if tool == "move":
            line = P.dragged_line((a, b), lid)
            text = "Add a line to move"
        elif tool == "angle":
            import math

            angle = round(math.degrees(math.atan2(-(b[1] - a[1]), b[0] - a[0])))
            line = LinePair((a, b), kind="angle", angle=float(angle), id=lid)
            text = "Add a line at an angle"
        else:
            line = LinePair((a, b), kind=tool, id=lid)
            text = f"Add a {tool} line"
        self.selected = ("line", lid)
        self._edit_session(self.state.session.with_line(line), text)

    def add_pin(self, xy) -> None:
        pid = self._next_id()
        self.selected = ("point", pid)
        self._edit_session(self.state.session.with_point(P.pinned_point((float(xy[0]), float(xy[1])), pid)), "Pin a point")

    def delete_selected(self) -> None:
        if self.selected is None:
            return
        kind, key = self.selected
        s = self.state.session
        if kind == "line":
            self._edit_session(s.without_line(key), "Delete a line")
        elif kind == "point":
            self._edit_session(s.without_point(key), "Delete a pin")
        elif kind == "suggestion":
            self.reject_selected()
            return
        self.selected = None
        self._refresh()

    def _angle_edited(self) -> None:
        line = self._selected_line()
        if line is None or line.kind != "angle" or abs(line.angle - self.angle_box.value()) < 1e-9:
            return
        self._edit_session(self.state.session.with_line(replace(line, angle=float(self.angle_box.value()))), "Change an angle")

    def _accept(self, indices, text: str) -> None:
        s = self.state
        indices = sorted(set(indices))
        if not indices:
            return
        session = s.session
        lid = self._next_id()
        for k in indices:
            sug = s.suggestions[k]
            session = session.with_line(LinePair(sug.segment, kind=sug.kind, id=lid))
            lid += 1
        left = [x for k, x in enumerate(s.suggestions) if k not in indices]
        self.selected = None
        self.commit(s, PerspectiveState(session, tuple(left)), text)

    def accept_selected(self) -> None:
        if self.selected and self.selected[0] == "suggestion":
            self._accept([self.selected[1]], "Accept a suggestion")

    def reject_selected(self) -> None:
        if self.selected and self.selected[0] == "suggestion":
            k = self.selected[1]
            s = self.state
            self.selected = None
            self.commit(s, PerspectiveState(s.session, s.suggestions[:k] + s.suggestions[k + 1:]), "Reject a suggestion")

    def accept_all(self) -> None:
        self._accept(range(len(self.state.suggestions)), "Accept all suggestions")

    def reject_all(self) -> None:
        s = self.state
        if s.suggestions:
            self.selected = None
            self.commit(s, PerspectiveState(s.session, ()), "Reject all suggestions")

    def _propose(self) -> list[Suggestion]:
        return propose(self.display)

    def suggest(self, replace_pending: bool = True, background: bool = False) -> None:
        """Detect segments and offer them as suggestions (not yet constraints)."""
        if self.display is None:
            return
        if background:
            display = self.display
            job = Job(lambda progress, cancelled: propose(display), "detect")
            self._start_job(job)
            return
        self._set_suggestions(self._propose(), undoable=True)

    def _set_suggestions(self, found, undoable: bool) -> None:
        taken = {(tuple(map(tuple, p.moving)), p.kind) for p in self.state.session.line_pairs}
        fresh = tuple(s for s in found if (tuple(map(tuple, s.segment)), s.kind) not in taken)
        if undoable:
            self.commit(self.state, PerspectiveState(self.state.session, fresh), "Suggest segments")
        else:  # the first detection on opening is not an edit of the user's
            self.state = PerspectiveState(self.state.session, fresh)
            self._refresh()

    def quick(self, action: str) -> None:
        """A quick action: the suggestions of its kinds become constraints, in one undo step."""
        kinds = P.QUICK_ACTIONS[action]
        if not any(s.kind in kinds for s in self.state.suggestions):
            if self.display is None:
                return
            self._set_suggestions(self._propose(), undoable=False)  # not detected yet, or all decided
        chosen = [k for k, s in enumerate(self.state.suggestions) if s.kind in kinds]
        if not chosen:
            self.statusBar().showMessage("No long straight edges of that kind were found: draw them (V, H).", 8000)
            return
        label = {"verticals": "Make verticals vertical", "horizontals": "Level horizontals", "both": "Straighten both"}
        self._accept(chosen, label[action])

    def _method_chosen(self, index: int) -> None:
        key = METHODS[self.method_box.itemText(index)]
        if key == "homography":
            self.method = "homography"
            self._refresh()
            return
        self.method = "grid"
        s = self.state.session
        if s.method.name != key:
            m = Method.from_preset(key, cells=s.method.cells, samples_per_cell=s.method.samples_per_cell,
                                   border=s.method.border)
            self._edit_session(replace(s, method=m), f"Use {key.upper()}")
        else:
            self._refresh()

    def _framing_chosen(self, *args) -> None:
        mode = self.framing_box.currentData()
        framing = Framing(mode, bool(self.aspect_box.isChecked()) and mode == "crop")
        s = self.state.session
        if framing != s.framing:
            self._edit_session(replace(s, framing=framing), "Change the framing")

    def _toggle_beside(self) -> None:
        self.canvas.beside = self.act_beside.isChecked()
        self.canvas.update()

    def _toggle_compare(self) -> None:
        self.canvas.compare = self.act_compare.isChecked()
        self.request_solve()
        self.canvas.update()

    def _toggle_over(self) -> None:
        self.canvas.over = self.act_over.isChecked()
        self.canvas.update()

    # =================================================================== solving
    def request_solve(self) -> int | None:
        if self.photo_size is None:
            return None
        s = self.state.session
        m = s.method
        self._request_id += 1
        self._worker.submit(PerspectiveRequest(
            self._request_id, self.photo_size, tuple(s.enabled_pairs()), m.alpha, m.beta, m.cells, m.border,
            m.samples_per_cell, s.framing, self.method, self.preview, self.preview_factor,
            compare=self.canvas.compare))
        return self._request_id

    @property
    def last_request_id(self) -> int:
        return self._request_id

    @property
    def shown_id(self) -> int:
        return self._shown_id

    def _on_result(self, result) -> None:
        if result.request_id < self._shown_id:
            return  # stale
        if result.error:
            self.statusBar().showMessage(f"Cannot solve: {result.error}", 10000)
            self._shown_id = result.request_id
            return
        self.result = result
        self._shown_id = result.request_id
        self.canvas.set_result(result.image, None if result.compare is None else result.compare.image)
        c = result.crop
        w, h = self.photo_size
        kept = 100.0 * c.area / (w * h) if c is not None else 0.0
        how = "homography" if self.method == "homography" else self.state.session.method.name.upper()
        folded = f", {result.folded} folded cells" if result.folded else ""
        conflicts = dict(getattr(result.transform, "conflicts", {}) or {})
        if conflicts:  # the engine met them in the least-squares sense: say which, and by how much
            worst = max(conflicts.values())
            folded += f", {len(conflicts)} constraints disagree (up to {worst:.1f} px)"
        self.statusBar().showMessage(
            f"{how}: {len(self.state.session.enabled_pairs())} constraints, output {c.width} x {c.height} px "
            f"({kept:.0f} % of the frame){folded}, {result.elapsed_ms:.0f} ms")
        self._fill_lists()

    # =================================================================== jobs
    def _start_job(self, job: Job) -> None:
        job.succeeded.connect(self._relay.on_job_done, Qt.ConnectionType.QueuedConnection)
        job.failed.connect(self._relay.on_job_failed, Qt.ConnectionType.QueuedConnection)
        self._jobs = [j for j in self._jobs if j.isRunning()] + [job]
        job.start()

    def _on_job_done(self, job, value) -> None:
        if job.objectName() == "rephoto-detect":
            if not self.state.suggestions:
                self._set_suggestions(value, undoable=False)
        elif job.objectName() == "rephoto-export" and value:
            self.exported.append(value)
            self.statusBar().showMessage(f"Exported {value}", 8000)

    def _on_job_failed(self, job, message: str) -> None:
        what = "Export failed" if job.objectName() == "rephoto-export" else "Segment detection failed"
        self.show_error(what, f"{message}\n\nThe session is unchanged.")

    def jobs_running(self) -> bool:
        return any(j.isRunning() for j in self._jobs)

    # =================================================================== files
    def show_error(self, title: str, text: str) -> None:
        """A plain-words error dialog (tests replace it to collect the messages)."""
        self.errors_shown.append((title, text))
        QMessageBox.warning(self, title, text)

    def ask_path(self, kind: str, caption: str, start: str = "", flt: str = "") -> str:
        """A file dialog ('open' or 'save'); '' when cancelled (tests replace it)."""
        if kind == "save":
            path, _ = QFileDialog.getSaveFileName(self, caption, start, flt)
        else:
            path, _ = QFileDialog.getOpenFileName(self, caption, start, flt)
        return path

    def ask_unsaved(self) -> str:
        box = QMessageBox(QMessageBox.Icon.Question, "Unsaved changes",
                          "Save the changes to this perspective correction before closing it?", parent=self)
        box.setStandardButtons(QMessageBox.StandardButton.Save | QMessageBox.StandardButton.Discard
                               | QMessageBox.StandardButton.Cancel)
        answer = box.exec()
        return {QMessageBox.StandardButton.Save: "save", QMessageBox.StandardButton.Discard: "discard"}.get(
            QMessageBox.StandardButton(answer), "cancel")

    def _protected(self) -> tuple:
        return (str(self.state.session.moving_path),)

    def save(self) -> bool:
        if not self.path:
            return self.save_as()
        return self._save_to(self.path)

    def save_as(self) -> bool:
        start = str(Path(self.state.session.moving_path).with_suffix("")) + "-perspective.rephoto.json"
        path = self.ask_path("save", "Save perspective correction", start, "Rephoto sessions (*.rephoto.json *.rephoto *.json)")
        return bool(path) and self._save_to(path)

    def _save_to(self, path: str) -> bool:
        if os.path.realpath(path) in {os.path.realpath(p) for p in self._protected()}:
            self.show_error("Cannot save", "That is the photo itself: choose another name for the session.")
            return False
        session = self.state.session
        view = dict(session.view)
        view["perspective_method"] = self.method
        session = replace(session, view=view)
        try:
            core.save_session(session, path)
        except (core.SessionError, OSError) as exc:
            self.show_error("Cannot save", str(exc))
            return False
        self.state = PerspectiveState(session, self.state.suggestions)
        self.path = path
        self.saved_state = self.state
        self._update_title()
        self.statusBar().showMessage(f"Saved {path}", 6000)
        main = self.parent_main
        if main is not None and hasattr(main, "_add_recent"):
            main._add_recent(os.path.abspath(path))  # the welcome page lists it with the others
        return True

    def maybe_save(self) -> bool:
        if not self.dirty or not self.state.session.pairs:
            return True
        answer = self.ask_unsaved()
        if answer == "save":
            return self.save()
        return answer == "discard"

    def export(self, path: str | None = None) -> Job | None:
        """Render the correction at full resolution with its framing and write it (a background job)."""
        if self.photo is None:
            return None
        if path is None:
            path = self.ask_path("save", "Export corrected photo", default_export_path(self.state.session),
                                 filedialogs.IMAGE_FILTER)
        if not path:
            return None
        from asapcore.io.outputs import OutputError, check_output

        try:  # the shared output guard; the file dialog has already asked about replacing a file
            check_output(path, overwrite=True, protected=(*self._protected(), self.path), kinds="image")
        except OutputError as exc:
            self.show_error("Export refused", f"{exc}.")
            return None
        session = self.state.session
        photo = self.photo
        method = self.method
        session_path = self.path

        def work(progress, cancelled):
            transform, warper = P.solve_session(session, method=method)
            grid = warper.grid if warper is not None else None
            result = P.correct(photo.pixels, transform, session.framing, grid=grid, progress=lambda f: progress(0.9 * f))
            # the core's one export path (as `rephoto warp` of this session); the guard again just before
            write_warped(path, result.image, result.mask, photo, transparent=True, overwrite=True,
                         protected=(session.moving_path, session_path))
            progress(1.0)
            return path

        job = Job(work, "export")
        job.progressed.connect(self._relay.on_progress, Qt.ConnectionType.QueuedConnection)
        self._start_job(job)
        self.statusBar().showMessage(f"Exporting {os.path.basename(path)}\u2026")
        return job

    def new_correction(self) -> None:
        from .perspective_entry import new_perspective

        new_perspective(self.parent_main, self)

    def open_dialog(self) -> None:
        from .perspective_entry import open_any

        path = self.ask_path("open", "Open session", "", "Rephoto sessions (*.rephoto.json *.rephoto *.json)")
        if path:
            open_any(self.parent_main, path, self)

    parent_main = None  # the MainWindow that opened this one, if any

    def screenshot_when_ready(self, path: str, timeout_s: float = 60.0, on_done=None, save: bool = True) -> None:
        """Save a picture of this window once the latest solve is on screen (``rephoto gui --screenshot``);
        ``save=False``: only call ``on_done(ok)``, the caller saves."""
        from PySide6.QtCore import QElapsedTimer, QTimer

        clock = QElapsedTimer()
        clock.start()
        timer = QTimer(self)

        def check() -> None:
            ready = self.result is not None and self.shown_id == self.last_request_id and not self.jobs_running()
            if not ready and clock.elapsed() < timeout_s * 1000:
                return
            timer.stop()
            ok = ready and (self.grab().save(path) if save else True)
            self.saved_state = self.state  # a scripted look: nothing to ask about on closing
            if on_done is not None:
                on_done(bool(ok))

        timer.timeout.connect(check)
        timer.start(100)

    # =================================================================== closing
    def shutdown(self) -> None:
        for j in self._jobs:
            j.stop()
        self._jobs = []
        if self._worker.isRunning():
            self._worker.stop()

    def closeEvent(self, event) -> None:
        if not self.maybe_save():
            event.ignore()
            return
        self.shutdown()
        self._closed = True
        self.closed.emit(self)
        super().closeEvent(event)
