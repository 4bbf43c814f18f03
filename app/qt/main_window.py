"""The main window: layout and wiring of two photo views, side panels, menus and the live solve.

What the window does is elsewhere: the document's file life and photo loading
(:mod:`app.model.document`), the live solve's numbering and stale-result rule
(:mod:`app.model.live`), the declared actions and menus (:mod:`app.qt.actions`), the status bar
(:mod:`app.qt.statusbar`), what is remembered between runs (:mod:`app.qt.preferences`,
:mod:`app.model.view_state`).  The ``ask_*`` and ``show_error`` methods are the window's questions
to the person; tests and scripted runs replace them.
"""
from __future__ import annotations

import logging
import os

from PySide6.QtCore import QPointF, QSettings, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QCursor, QUndoStack
from PySide6.QtWidgets import (
    QComboBox,
    QDockWidget,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMenu,
    QMessageBox,
    QPushButton,
    QSplitter,
    QStackedWidget,
    QToolBar,
    QUndoView,
    QVBoxLayout,
    QWidget,
)

from ..assets import root as resource_root
from ..model import edits
from ..model.document import Document
from ..model.live import LiveSolve, snapshot
from ..model.model import COMPARISON_MODES, SessionModel, ViewOptions
from ..model.solving import PREVIEW_PIXELS
from . import gcguard, perspective_entry
from .actions import TOOLBAR, build_actions, build_menus, icon
from .autosave import Autosaver
from .canvas import PhotoView
from .compare_toolbar import CompareToolbar
from .dialogs import WelcomePage
from .jobs import JobPool
from .method_panel import MethodPanel
from .pair_table import PairTable
from .preferences import Preferences
from .statusbar import SolveStatus
from .window_edits import EditMenu
from .window_export import ExportMenu
from .window_files import FileMenu, demo_session_path
from .worker import Job, SolverWorker

__all__ = ["MainWindow", "icon", "demo_session_path", "RESOURCES"]

_log = logging.getLogger(__name__)

# where the installed resources are (app/assets.py); kept as a name for the modules that import it
RESOURCES = resource_root()


class MainWindow(FileMenu, EditMenu, ExportMenu, QMainWindow):
    """The application window.

    Parameters
    ----------
    settings : where layout, folders and preferences persist (a default QSettings when None).
    preview_pixels : size budget of the live overlay.

    Signals
    -------
    resultShown(object) : a solve result was handed to the model (GUI thread).
    """

    resultShown = Signal(object)
    interrupted = False  #: closed by Ctrl+C in the terminal (``rephoto gui`` then exits with 130)

    def __init__(self, settings: QSettings | None = None, preview_pixels: int = PREVIEW_PIXELS, parent=None):
        super().__init__(parent)
        self.setObjectName("main_window")
        self.settings = settings if settings is not None else QSettings()
        self.prefs = Preferences(self.settings)
        self.preview_pixels = preview_pixels
        self.model = SessionModel()
        self.options = ViewOptions(**self.prefs.view_options())
        self.undo_stack = QUndoStack(self)
        self.undo_stack.setUndoLimit(500)
        self.jobs = JobPool(self)
        self.document = Document(self.model, self.jobs.run)
        self.document.events.photo_failed.connect(self._photo_failed)
        self.document.events.photo_resized.connect(self._photo_resized)
        self._linking = False
        self.errors_shown: list[tuple[str, str]] = []

        gcguard.install()  # before any worker starts: Qt objects are never collected on a worker thread
        self.worker = SolverWorker()
        self.live = LiveSolve(self.worker.submit)
        self.worker.result_ready.connect(self._on_worker_result, Qt.ConnectionType.QueuedConnection)
        self.worker.agreement_ready.connect(self._on_worker_agreement, Qt.ConnectionType.QueuedConnection)

        self.setWindowIcon(icon("app"))
        self._build_views()
        self._build_docks()
        self._build_actions()
        self._build_menus_and_toolbars()
        self.status = SolveStatus(self.statusBar(), self.model)
        self.status_labels, self.fold_label, self.error_label = self.status.labels, self.status.folds, self.status.error
        self.autosave = Autosaver(self)  # recovery file a moment after edits; offered back after a crash

        m = self.model
        m.events.session.connect(self._on_session)
        m.events.dirty.connect(self._update_title)
        m.events.path.connect(self._update_title)
        m.events.photos.connect(self._on_photos)
        m.events.result.connect(self._on_result)
        m.events.selection.connect(self._on_selection)
        self.options.events.changed.connect(self._on_option)
        self._restore_layout()
        self._show_welcome()
        self._update_title()
        self._update_actions()
        # last: a Ctrl+C while the window is being built (a slow start under load) raises before
        # any thread runs, so nothing is left running when the launcher exits (Qt aborts then)
        self.worker.start()

    # =================================================================== building the window
    def _build_views(self) -> None:
        self.stack = QStackedWidget()
        self.welcome = WelcomePage()
        self.welcome.newRequested.connect(self.new_session)
        self.welcome.openRequested.connect(self.open_session_dialog)
        self.welcome.demoRequested.connect(self.open_demo)
        self.welcome.recentRequested.connect(self.open_session)
        self.welcome.photosDropped.connect(self._photos_dropped)
        self.stack.addWidget(self.welcome)
        self.reference_view = PhotoView(self.model, self.options, "reference", self.commit, self.document.detected)
        self.moving_view = PhotoView(self.model, self.options, "moving", self.commit, self.document.detected)
        self.views = {"reference": self.reference_view, "moving": self.moving_view}
        self.splitter = QSplitter(Qt.Orientation.Horizontal)
        self.splitter.setObjectName("views_splitter")
        for side, title in (("reference", "Reference (vintage) \u2014 with the warped overlay"),
                            ("moving", "Moving (modern) photo")):
            box = QWidget()
            lay = QVBoxLayout(box)
            lay.setContentsMargins(2, 2, 2, 2)
            lay.setSpacing(2)
            label = QLabel(title)
            label.setObjectName(f"{side}_title")
            lay.addWidget(label)
            lay.addWidget(self.views[side], 1)
            self.splitter.addWidget(box)
            view = self.views[side]
            view.viewChanged.connect(lambda s=side: self._on_view_changed(s))
            view.filesDropped.connect(lambda paths, s=side: self._photos_dropped(paths, s))
            view.refused.connect(lambda text: self.statusBar().showMessage(text, 5000))
            view.setContextMenuPolicy(Qt.ContextMenuPolicy.CustomContextMenu)
            view.customContextMenuRequested.connect(lambda pos, s=side: self._canvas_menu(s, pos))
        self.stack.addWidget(self.splitter)
        self.setCentralWidget(self.stack)

    def _build_docks(self) -> None:
        self.pair_table = PairTable(self.model, self.commit)
        self.pair_table.deleteRequested.connect(self.delete_selected)
        pairs = QWidget()
        lay = QVBoxLayout(pairs)
        lay.setContentsMargins(4, 4, 4, 4)
        lay.addWidget(self.pair_table)
        row = QHBoxLayout()
        self.delete_button = QPushButton(icon("delete"), "Delete")
        self.delete_button.clicked.connect(self.delete_selected)
        row.addWidget(self.delete_button)
        row.addStretch(1)
        lay.addLayout(row)
        self.pairs_dock = self._dock("Pairs", "pairs_dock", pairs)
        self.method_panel = MethodPanel(self.model, self.commit)
        self.method_dock = self._dock("Method", "method_dock", self.method_panel)
        self.undo_view = QUndoView(self.undo_stack)
        self.undo_view.setEmptyLabel("<opened>")
        self.history_dock = self._dock("History", "history_dock", self.undo_view)
        self.tabifyDockWidget(self.method_dock, self.history_dock)
        self.method_dock.raise_()

    def _dock(self, title: str, name: str, widget: QWidget) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(name)
        dock.setWidget(widget)
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
        return dock

    def _build_actions(self) -> None:
        self.actions_by_name = build_actions(self)
        self.kind_actions = {k: self.actions_by_name[f"kind_{k}"] for k in edits.EDITABLE_KINDS}
        self.mode_actions = {m: self.actions_by_name[f"mode_{m}"] for m in COMPARISON_MODES}
        self.mode_actions[self.options.mode].setChecked(True)
        self.act_tool_line.setChecked(True)
        us = self.undo_stack
        us.canUndoChanged.connect(self.act_undo.setEnabled)
        us.canRedoChanged.connect(self.act_redo.setEnabled)
        us.undoTextChanged.connect(lambda t: self.act_undo.setText(f"&Undo {t}".strip()))
        us.redoTextChanged.connect(lambda t: self.act_redo.setText(f"&Redo {t}".strip()))

    def _build_menus_and_toolbars(self) -> None:
        def recent(menu: QMenu) -> None:
            self.recent_menu = menu.addMenu("Open &Recent")

        def docks(menu: QMenu) -> None:
            for d in (self.pairs_dock, self.method_dock, self.history_dock):
                menu.addAction(d.toggleViewAction())

        # the single-photo mode's menu entries and welcome buttons
        places = {"recent": recent, "docks": docks, "perspective": lambda menu: perspective_entry.install(self, menu)}
        build_menus(self, self.actions_by_name, places)
        tb = QToolBar("Main")
        tb.setObjectName("main_toolbar")
        tb.setIconSize(QSize(20, 20))
        self.new_kind = QComboBox()
        self.new_kind.setObjectName("new_kind_combo")
        self.new_kind.addItems(edits.EDITABLE_KINDS)
        self.new_kind.setCurrentText(self.options.new_kind)
        self.new_kind.setToolTip("Kind of newly drawn line pairs")
        self.new_kind.currentTextChanged.connect(lambda k: setattr(self.options, "new_kind", k))
        for entry in TOOLBAR:
            if entry == "-":
                tb.addSeparator()
            elif entry == "@new_kind":
                tb.addWidget(self.new_kind)
            else:
                tb.addAction(self.actions_by_name[entry])
        self.addToolBar(tb)
        self.compare_bar = ct = CompareToolbar(self.options, self)
        self.mode_combo, self.opacity_slider = ct.mode_combo, ct.opacity_slider
        self.flicker_spin, self.checker_spin = ct.flicker_spin, ct.checker_spin
        self.addToolBar(ct)
        # a screen narrower than both toolbars gets the second on its own row, instead of its tail
        # hidden behind a nearly invisible overflow button; the window never gets narrower than one
        screen = self.screen().availableGeometry().width() if self.screen() is not None else 0
        if 0 < screen * 0.9 < tb.sizeHint().width() + ct.sizeHint().width() + 40:
            self.insertToolBarBreak(ct)
        self.setMinimumWidth(min(max(tb.sizeHint().width(), ct.sizeHint().width()) + 24, 1000))
        self._refresh_recent()

    # =================================================================== remembered between runs
    def _restore_layout(self) -> None:
        geo, state, split = self.prefs.layout()
        if geo is not None:
            self.restoreGeometry(geo)
        else:
            # 1400 x 860, but never larger than nine tenths of the screen (a 1366 x 768 laptop)
            screen = self.screen().availableGeometry() if self.screen() is not None else None
            w, h = 1400, 860
            if screen is not None and screen.width() > 0:
                w, h = min(w, int(screen.width() * 0.9)), min(h, int(screen.height() * 0.9))
            self.resize(w, h)
            self.splitter.setStretchFactor(0, 1)
            self.splitter.setStretchFactor(1, 1)
        if state is not None:
            self.restoreState(state)
        self._split_set: bool = split is not None and self.splitter.restoreState(split)

    # =================================================================== model events
    def _on_session(self, session, phase) -> None:
        self._update_actions()
        if session is not None:
            self.request_solve()

    def _on_selection(self, selection) -> None:
        pair = self._selected_pair()
        self.act_enabled.setChecked(bool(pair is not None and pair.enabled))
        kind = getattr(pair, "kind", None)
        for k, a in self.kind_actions.items():
            a.setChecked(k == kind)
        self._update_actions()

    def _on_photos(self, side) -> None:
        if self.model.ready:
            self._update_actions()
            self.request_solve()

    def _on_option(self, name, value) -> None:
        if name == "mode":
            self.mode_actions[value].setChecked(True)
        elif name == "tool":
            (self.act_tool_point if value == "point" else self.act_tool_line).setChecked(True)
        elif name == "new_kind":
            self.new_kind.setCurrentText(value)
        elif name == "linked" and value:
            self._on_view_changed("moving")
        act = next((a for a in self.actions_by_name.values() if a.objectName() == f"act_{name}"), None)
        if act is not None and act.isCheckable() and act.isChecked() != bool(value):
            act.setChecked(bool(value))

    def _update_actions(self) -> None:
        has, ready = self.model.session is not None, self.model.solvable
        for a in (self.act_save, self.act_save_as, self.act_close, self.act_relink_ref, self.act_relink_mov):
            a.setEnabled(has)
        for a in (self.act_export, self.act_export_comp):
            a.setEnabled(ready and self.model.warp is not None)
        self.act_compare.setEnabled(ready)
        pair = self._selected_pair()
        for w in (self.act_delete, self.delete_button, self.act_enabled):
            w.setEnabled(pair is not None)
        for a in self.kind_actions.values():
            a.setEnabled(pair is not None and hasattr(pair, "kind"))

    def _update_title(self, *args) -> None:
        if self.model.session is None:
            self.setWindowTitle("Rephoto")
            return
        name = os.path.basename(self.model.path) if self.model.path else "New session"
        self.setWindowTitle(f"{'*' if self.model.dirty else ''}{name} \u2014 Rephoto")

    def _show_welcome(self) -> None:
        self._refresh_recent()
        self.stack.setCurrentWidget(self.welcome)

    # =================================================================== live solving
    def request_solve(self) -> int | None:
        """Hand a frozen snapshot of the session to the worker; returns the request id."""
        if not self.model.solvable:  # not while a replaced photo is read: its arrival asks again
            return None
        return self.live.submit(lambda rid, gen: snapshot(self.model, rid, gen, self.preview_pixels))

    @property
    def last_request_id(self) -> int:
        return self.live.last_request_id

    def _on_worker_result(self, result) -> None:
        """GUI thread (queued): show the result unless it is stale."""
        if self.live.accept(result):
            self.model.set_result(result)
            self.resultShown.emit(result)

    def _on_worker_agreement(self, message) -> None:
        """GUI thread (queued): edge offsets of the result on screen (older ones are dropped)."""
        request_id, generation, values = message
        if self.live.is_shown(request_id, generation):
            self.model.set_agreement(values)

    def _on_result(self, result) -> None:
        self.status.show(result)
        self.reference_view._update_bounds()
        self._update_actions()

    # =================================================================== views
    def fit_views(self) -> None:
        for v in self.views.values():
            v.fit()

    def one_to_one(self) -> None:
        for v in self.views.values():
            v.one_to_one()

    def zoom_focused(self, factor: float) -> None:
        """Zoom the view under the mouse (else the focused one) about its centre."""
        under = [v for v in self.views.values()
                 if v.isVisible() and v.viewport().rect().contains(v.viewport().mapFromGlobal(QCursor.pos()))]
        view = under[0] if under else (self.moving_view if self.moving_view.hasFocus() else self.reference_view)
        vp = view.viewport()
        view.zoom_by(factor, QPointF(vp.width() / 2, vp.height() / 2))

    def _on_view_changed(self, side: str) -> None:
        if not self.options.linked or self._linking or not self.model.ready:
            return
        src, dst = self.views[side], self.views["moving" if side == "reference" else "reference"]
        c = src.centre_scene()
        mapped = src.controller.propose([(c.x(), c.y())], clamp=False)[0]
        self._linking = True
        try:
            dst.set_zoom_and_centre(src.zoom(), QPointF(*mapped))
        finally:
            self._linking = False

    # =================================================================== misc
    def about(self) -> None:
        QMessageBox.about(self, "About Rephoto",
                          "<h3>Rephoto</h3><p>Re-photography with generalized As-Similar-As-Possible (AAAP) "
                          "warping of a square grid.</p><p>The vintage photo is the reference and stays fixed; "
                          "the modern photo is warped onto it.</p>")

    def screenshot_when_ready(self, path: str, timeout_s: float = 60.0, on_done=None, save: bool = True) -> None:
        """Save a picture of the window once the first solve and render are on screen
        (``save=False``: only call ``on_done(ok)``, the caller saves)."""
        if getattr(self, "perspective_windows", None):  # a perspective session: picture its window
            self.perspective_windows[-1].screenshot_when_ready(path, timeout_s, on_done, save)
            return
        state = {"done": False}

        def finish(ok: bool) -> None:
            if state["done"]:
                return
            state["done"] = True
            self.reference_view.painted.disconnect(check)
            if ok and save:
                ok = self.grab().save(path)
            if on_done is not None:
                on_done(ok)

        def check(request_id: int) -> None:
            if request_id >= 1 or (self.model.result is not None and not self.model.result.ok):
                QTimer.singleShot(150, lambda: finish(True))

        self.reference_view.painted.connect(check)
        QTimer.singleShot(int(timeout_s * 1000), lambda: finish(False))

    def _start_job(self, job: Job) -> None:
        self.jobs.start(job)

    def _prune_jobs(self) -> None:
        self.jobs.prune()

    def shutdown(self) -> None:
        """Stop every thread (idempotent)."""
        self.live.close()
        self.document.closing = True
        for win in list(getattr(self, "perspective_windows", ())):
            win.shutdown()
        self.worker.stop()
        self.jobs.stop_all()

    def compare_methods(self) -> None:
        """Open (or raise) the compare view and render the session with the ticked methods."""
        from .compare import CompareDialog

        if getattr(self, "compare_dialog", None) is None:
            self.compare_dialog = CompareDialog(self.model, self)
            self.compare_dialog.methodChosen.connect(self._use_method)
        self.compare_dialog.show()
        self.compare_dialog.raise_()
        self.compare_dialog.start()

    def _use_method(self, name: str) -> None:
        """Make registry method ``name`` the session's (one undoable edit)."""
        from .compare import session_with_method

        before = self.model.session
        if before is not None and before.method.name != name:
            self.commit(before, session_with_method(before, name), f"Method {name}")

    def closeEvent(self, event) -> None:
        # the perspective windows' work is asked about first (a Cancel anywhere keeps every window open)
        if not self.live.closed and not (perspective_entry.may_close_all(self) and self.maybe_save()):
            event.ignore()
            return
        perspective_entry.close_all(self)
        if getattr(self, "compare_dialog", None) is not None:
            self.compare_dialog.close()
        self.prefs.save_layout(self.saveGeometry(), self.saveState(), self.splitter.saveState())
        self.prefs.save_view_options(self.options)
        for v in self.views.values():
            v.disconnect_model()
        self.pair_table.disconnect_model()
        self.method_panel.disconnect_model()
        self.compare_bar.disconnect_options()
        self.shutdown()
        self.autosave.close()
        event.accept()
