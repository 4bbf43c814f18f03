"""The perspective-correction window: one photo, its segments, the corrected photo beside it.

State is one frozen value (:class:`PerspectiveState`: the session and the pending suggestions);
every edit replaces it through an undo command, so accepting a suggestion, a quick action, a
drawn line, a dragged handle or a framing change is each one undo step.  The live solve is the
main window's: the same worker (:class:`app.qt.worker.SolverWorker`, one slot, newest wins) with
the perspective solver, and the same request numbering and stale-result rule
(:class:`app.model.live.LiveSolve`).  Edits, files and the side panel are in
:mod:`perspective_edits`, :mod:`perspective_files` and :mod:`perspective_panel`.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from PySide6.QtCore import QSettings, Qt, Signal
from PySide6.QtGui import QAction, QKeySequence, QUndoCommand, QUndoStack
from PySide6.QtWidgets import QListWidgetItem, QMainWindow, QMenu, QToolBar

from asapcore.io.photos import Photo

from ..model import core, edits
from ..model.live import LiveSolve
from ..model.perspective_live import PerspectiveRequest, PerspectiveSolver
from ..model.perspective_state import PerspectiveState
from . import filedialogs, gcguard
from .actions import ActionSpec, build_actions, fill
from .jobs import JobPool
from .perspective_canvas import KIND_COLOURS, PerspectiveCanvas
from .perspective_edits import PerspectiveEdits
from .perspective_files import PerspectiveFiles, default_export_path
from .perspective_panel import build_dock
from .worker import SolverWorker

__all__ = ["PerspectiveState", "PerspectiveWindow", "PREVIEW_PIXELS", "default_export_path"]

#: long side of the photo copy the live preview is rendered from
PREVIEW_PIXELS = 1000

TOOLS = (("select", "Select / Move", "S"), ("vertical", "Vertical Line", "V"), ("horizontal", "Horizontal Line", "H"),
         ("angle", "Line at an Angle", "A"), ("move", "Move a Line", "M"), ("pin", "Pin a Point", "P"))
ACTIONS = (
    ActionSpec("act_new", "New &Perspective Correction\u2026", "new_correction", object_name="act_new_perspective"),
    ActionSpec("act_open", "&Open Session\u2026", "open_dialog", "Ctrl+O"),
    ActionSpec("act_save", "&Save", "save", QKeySequence.StandardKey.Save),
    ActionSpec("act_save_as", "Save &As\u2026", "save_as", "Ctrl+Shift+S"),
    ActionSpec("act_export", "&Export Corrected Photo\u2026", "export", "Ctrl+E"),
    ActionSpec("act_close", "&Close", "close", QKeySequence.StandardKey.Close),
    ActionSpec("act_delete", "&Delete", "delete_selected", QKeySequence.StandardKey.Delete),
    ActionSpec("act_verticals", "Make &Verticals Vertical", "quick", "Ctrl+Shift+V", arg="verticals",
               object_name="act_quick_verticals", tip="Straighten the detected vertical edges"),
    ActionSpec("act_horizontals", "&Level Horizontals", "quick", "Ctrl+Shift+H", arg="horizontals",
               object_name="act_quick_horizontals", tip="Level the detected horizontal edges"),
    ActionSpec("act_both", "&Both", "quick", "Ctrl+Shift+B", arg="both", object_name="act_quick_both",
               tip="Straighten verticals and level horizontals"),
    ActionSpec("act_suggest", "&Suggest Segments", "suggest", "Ctrl+Shift+G"),
    ActionSpec("act_accept_all", "&Accept All Suggestions", "accept_all"),
    ActionSpec("act_reject_all", "&Reject All Suggestions", "reject_all"),
    ActionSpec("act_accept", "Accept Suggestion", "accept_selected", "Return"),
    ActionSpec("act_reject", "Reject Suggestion", "reject_selected", "Backspace"),
    *(ActionSpec(f"tool_{tool}", label, "set_tool", key, checkable=True, arg=tool, group="tool")
      for tool, label, key in TOOLS),
    ActionSpec("act_beside", "Corrected Photo &Beside", "_toggle_beside", "B", checkable=True),
    ActionSpec("act_compare", "&Compare with the Global Homography", "_toggle_compare", "G", checkable=True,
               tip="A third view: the homography a perspective tool computes"),
    ActionSpec("act_over", "Corrected Photo &Over the Original", "_toggle_over", "O", checkable=True),
)
MENUS = (
    ("&File", ("act_new", "act_open", "-", "act_save", "act_save_as", "-", "act_export", "-", "act_close")),
    ("&Edit", ("act_undo", "act_redo", "-", "act_delete", "-", "act_accept", "act_reject", "act_accept_all",
               "act_reject_all")),
    ("&Correct", ("act_verticals", "act_horizontals", "act_both", "-", "act_suggest")),
    ("&Tools", tuple(f"tool_{t[0]}" for t in TOOLS)),
    ("&View", ("act_beside", "act_over", "act_compare")),
)
TOOLBAR = ("tb_undo", "tb_redo", "-", *(f"tool_{t[0]}" for t in TOOLS), "-", "act_verticals", "act_horizontals",
           "act_both", "-", "act_export")


class _StateCommand(QUndoCommand):
    def __init__(self, window, before: PerspectiveState, after: PerspectiveState, text: str):
        super().__init__(text)
        self._w, self._before, self._after = window, before, after

    def redo(self) -> None:
        self._w._set_state(self._after)

    def undo(self) -> None:
        self._w._set_state(self._before)


class PerspectiveWindow(PerspectiveEdits, PerspectiveFiles, QMainWindow):
    """Correct the perspective of one photo.

    Parameters
    ----------
    session : a Session whose ``mode`` is "perspective".
    path : the session file it came from, or None (untitled).
    detect : find suggestions when the photo is loaded.
    """

    closed = Signal(object)
    saved = Signal(str)  #: the session was written to this path (autosave drops its recovery file)
    parent_main = None  # the MainWindow that opened this one, if any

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
        self.photo: Photo | None = None
        self.photo_size: tuple[int, int] | None = None
        self.display: np.ndarray | None = None
        self.errors_shown: list[tuple[str, str]] = []
        self.exported: list[str] = []
        self.method = "homography" if session.view.get("perspective_method") == "homography" else "grid"
        self.jobs = JobPool(self)
        self.undo_stack = QUndoStack(self)
        self.undo_stack.indexChanged.connect(self._on_undo_index)
        self.canvas = PerspectiveCanvas(self)
        self.setCentralWidget(self.canvas)
        gcguard.install()  # Qt objects are never collected on a worker thread
        self.worker = SolverWorker(solver=PerspectiveSolver(), name="rephoto-perspective-solver")
        self.live = LiveSolve(self.worker.submit)
        self.worker.result_ready.connect(self._on_result, Qt.ConnectionType.QueuedConnection)
        self.worker.start()
        self._build_actions()
        build_dock(self)
        self._build_menus()
        self.statusBar().showMessage("Draw verticals (V) or press \u201cMake verticals vertical\u201d.")
        self.resize(1280, 760)
        self._load_photo(detect)
        self._refresh()

    # =================================================================== set-up
    def _build_actions(self) -> None:
        self.actions_by_name = build_actions(self, ACTIONS)
        self.act_undo = self.undo_stack.createUndoAction(self, "&Undo")
        self.act_undo.setShortcut(QKeySequence.StandardKey.Undo)
        self.act_undo.setObjectName("act_undo")
        self.act_redo = self.undo_stack.createRedoAction(self, "&Redo")
        self.act_redo.setShortcuts([QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")])
        self.act_redo.setObjectName("act_redo")
        self.actions_by_name.update(act_undo=self.act_undo, act_redo=self.act_redo)
        # the toolbar's Undo / Redo keep their short label, the step in the tooltip: the menu's
        # "Undo Make verticals vertical" on the toolbar moved every button and pushed Export off its end
        for name, text, action, can, said in (
                ("tb_undo", "Undo", self.undo_stack.undo, self.undo_stack.canUndoChanged, self.undo_stack.undoTextChanged),
                ("tb_redo", "Redo", self.undo_stack.redo, self.undo_stack.canRedoChanged, self.undo_stack.redoTextChanged)):
            short = QAction(text, self)
            short.setObjectName(name)
            short.setEnabled(False)
            short.triggered.connect(action)
            can.connect(short.setEnabled)
            said.connect(lambda step, a=short, t=text: a.setToolTip(f"{t} {step}".strip()))
            self.actions_by_name[name] = short
        self.tool_actions = {t[0]: self.actions_by_name[f"tool_{t[0]}"] for t in TOOLS}
        self.tool_actions["select"].setChecked(True)
        self.canvas.toolChanged.connect(lambda t: self.tool_actions[t].setChecked(True))
        self.act_beside.setChecked(True)

    def _build_menus(self) -> None:
        bar = self.menuBar()
        for title, entries in MENUS:
            menu = QMenu(title, bar)
            bar.addMenu(menu)
            fill(menu, entries, self.actions_by_name, {})
        tb = QToolBar("Perspective")
        tb.setObjectName("perspective_toolbar")
        for entry in TOOLBAR:
            tb.addSeparator() if entry == "-" else tb.addAction(self.actions_by_name[entry])
        self.addToolBar(tb)

    def set_tool(self, tool: str) -> None:
        self.canvas.set_tool(tool)

    # =================================================================== photo
    def _load_photo(self, detect: bool) -> None:
        import cv2

        path = self.state.session.moving_path
        if not Path(path).is_file():
            # the photo moved: ask for it, keep the constraints (saving records the new place)
            found = self.ask_path("open", f"Locate the photo {Path(path).name}", str(Path(path).parent),
                                  filedialogs.PHOTO_FILTER)
            if found:
                self.state = PerspectiveState(edits.relink(self.state.session, "moving", found), self.state.suggestions)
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
        size = self.photo_size
        if size is None:
            return None
        s = self.state.session
        m = s.method
        return self.live.submit(lambda rid, gen: PerspectiveRequest(
            rid, size, tuple(s.enabled_pairs()), m.alpha, m.beta, m.cells, m.border,
            m.samples_per_cell, s.framing, self.method, self.preview, self.preview_factor,
            compare=self.canvas.compare))

    @property
    def last_request_id(self) -> int:
        return self.live.last_request_id

    @property
    def shown_id(self) -> int:
        return self.live.shown_id

    def _on_result(self, result) -> None:
        if not self.live.accept(result):
            return  # stale
        if result.error:
            self.statusBar().showMessage(f"Cannot solve: {result.error}", 10000)
            return
        self.result = result
        self._shown_id = result.request_id
        self.canvas.set_result(result.image, None if result.compare is None else result.compare.image)
        c = result.crop
        assert self.photo_size is not None  # a result answers a request, made only once the photo is read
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
    def _start_job(self, job) -> None:
        job.succeeded.connect(self._on_job_done, Qt.ConnectionType.QueuedConnection)
        job.failed.connect(self._on_job_failed, Qt.ConnectionType.QueuedConnection)
        self.jobs.start(job)

    def _on_job_done(self, job, value) -> None:
        if job.objectName() == "rephoto-detect":
            self.detection_landed(job, value)
        elif job.objectName() == "rephoto-export" and value:
            self.exported.append(value)
            self.statusBar().showMessage(f"Exported {value}", 8000)

    def _on_job_failed(self, job, message: str) -> None:
        if job is self.detection:
            self.detection = None
        what = "Export failed" if job.objectName() == "rephoto-export" else "Segment detection failed"
        self.show_error(what, f"{message}\n\nThe session is unchanged.")

    def _on_export_progress(self, fraction: float) -> None:
        self.statusBar().showMessage(f"Exporting at full resolution\u2026 {100 * fraction:.0f} %")

    def jobs_running(self) -> bool:
        return bool(self.jobs.running())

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
        self.jobs.stop_all()
        self.live.close()
        if self.worker.isRunning():
            self.worker.stop()

    _answered = False  # the main window asked about this window's work before closing it

    def close_without_asking(self) -> None:
        """Close after the question was answered elsewhere (the main window quitting)."""
        self._answered = True
        if not self.close():
            self._answered = False

    def closeEvent(self, event) -> None:
        if not self._answered and not self.maybe_save():
            event.ignore()
            return
        self.shutdown()
        self._closed = True
        self.closed.emit(self)
        super().closeEvent(event)
