"""The main window: two photo views, side panels, menus, files, export and the live solver."""
from __future__ import annotations

import logging
import math
import os
from dataclasses import replace
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, QPointF, QSettings, QSize, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QActionGroup, QIcon, QKeySequence, QUndoStack
from PySide6.QtWidgets import (
    QComboBox,
    QDockWidget,
    QDoubleSpinBox,
    QHBoxLayout,
    QLabel,
    QMainWindow,
    QMenu,
    QMessageBox,
    QProgressDialog,
    QPushButton,
    QSlider,
    QSpinBox,
    QSplitter,
    QStackedWidget,
    QToolBar,
    QUndoView,
    QVBoxLayout,
    QWidget,
)

from .. import gcguard  # apart from the line others edit
from ..assets import demo_session, icon_path  # apart from the line others edit
from ..assets import root as resource_root
from ..model import core, edits
from ..model.exporting import OutputRefused, collapse_reason, guard_export, run_export
from ..model.model import COMPARISON_MODES, SessionModel, ViewOptions
from ..model.photos import detect_segments, load_photo
from ..model.solving import PREVIEW_PIXELS, SolveRequest
from . import perspective_entry
from .autosave import Autosaver
from .canvas import PhotoView
from .commands import push_edit
from .dialogs import PHOTO_FILTER, PHOTO_SUFFIXES, SESSION_FILTER, ExportDialog, NewSessionDialog, WelcomePage
from .filedialogs import get_path
from .panels import MethodPanel, PairTable
from .worker import Job, SolverWorker

__all__ = ["MainWindow", "icon", "demo_session_path", "RESOURCES"]

_log = logging.getLogger(__name__)

# where the installed resources are (app/assets.py); kept as a name for the modules that import it
RESOURCES = resource_root()
MAX_RECENT = 10
# not "new_kind": a kind chosen for one photo's lines must not silently carry into the next session
PERSISTED_OPTIONS = ("mode", "opacity", "flicker_hz", "show_mesh", "show_residuals", "linked", "snap", "loupe",
                     "checker_px")


def icon(name: str) -> QIcon:
    p = icon_path(name)
    return QIcon(str(p)) if p is not None else QIcon()


def demo_session_path() -> Path:
    return demo_session()


def _is_photo(path: str) -> bool:
    return path.lower().endswith(PHOTO_SUFFIXES)


class MainWindow(QMainWindow):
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

    def __init__(self, settings: QSettings | None = None, preview_pixels: int = PREVIEW_PIXELS, parent=None):
        super().__init__(parent)
        self.setObjectName("main_window")
        self.settings = settings if settings is not None else QSettings()
        self.preview_pixels = preview_pixels
        self.model = SessionModel()
        self.options = ViewOptions(**self._saved_options())
        self.undo_stack = QUndoStack(self)
        self.undo_stack.setUndoLimit(500)
        self._generation = 0
        self._request_id = 0
        self._shown_id = -1
        self._jobs: list[Job] = []
        self._loading: dict[str, str] = {}  # side -> path of a photo being read
        self._detected: dict[str, np.ndarray | None] = {"reference": None, "moving": None}
        self._linking = False
        self._closing = False
        self.errors_shown: list[tuple[str, str]] = []

        gcguard.install()  # before any worker starts: Qt objects are never collected on a worker thread
        self.worker = SolverWorker()
        self.worker.result_ready.connect(self._on_worker_result, Qt.ConnectionType.QueuedConnection)
        self.worker.agreement_ready.connect(self._on_worker_agreement, Qt.ConnectionType.QueuedConnection)
        self.worker.start()

        self.setWindowIcon(icon("app"))
        self._build_views()
        self._build_docks()
        self._build_actions()
        self._build_menus_and_toolbars()
        self._build_status_bar()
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

        commit = self.commit
        self.reference_view = PhotoView(self.model, self.options, "reference", commit, self._detected_lines)
        self.moving_view = PhotoView(self.model, self.options, "moving", commit, self._detected_lines)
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
            self.views[side].viewChanged.connect(lambda s=side: self._on_view_changed(s))
            self.views[side].filesDropped.connect(lambda paths, s=side: self._photos_dropped(paths, s))
            self.views[side].refused.connect(lambda text: self.statusBar().showMessage(text, 5000))
            self.views[side].setContextMenuPolicy(Qt.ContextMenuPolicy.CustomContextMenu)
            self.views[side].customContextMenuRequested.connect(lambda pos, s=side: self._canvas_menu(s, pos))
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

    def _action(self, text, slot=None, shortcut=None, icon_name=None, checkable=False, name=None, tip=None):
        a = QAction(text, self)
        if icon_name:
            a.setIcon(icon(icon_name))
        if shortcut is not None:
            if isinstance(shortcut, (list, tuple)):
                a.setShortcuts([QKeySequence(s) for s in shortcut])
            else:
                a.setShortcut(QKeySequence(shortcut))
        a.setCheckable(checkable)
        if slot is not None:
            # triggered(bool) would hand its `checked` flag to the slot's first parameter
            # (export_warped(choice=False) failed so): slots are called without arguments
            a.triggered.connect(lambda checked=False, f=slot: f())
        if name:
            a.setObjectName(name)
        if tip:
            a.setStatusTip(tip)
            a.setToolTip(tip)
        self.addAction(a)
        return a

    def _build_actions(self) -> None:
        A = self._action
        self.act_new = A("&New Session\u2026", self.new_session, QKeySequence.StandardKey.New, "new", name="act_new")
        self.act_open = A("&Open Session\u2026", self.open_session_dialog, QKeySequence.StandardKey.Open, "open")
        self.act_demo = A("Open the &Demo Session", self.open_demo)
        self.act_save = A("&Save", self.save, QKeySequence.StandardKey.Save, "save")
        self.act_save_as = A("Save &As\u2026", self.save_as, QKeySequence.StandardKey.SaveAs)
        self.act_close = A("&Close Session", self.close_session, QKeySequence.StandardKey.Close)
        self.act_relink_ref = A("Relink &Reference Photo\u2026", lambda: self.relink("reference"))
        self.act_relink_mov = A("Relink &Moving Photo\u2026", lambda: self.relink("moving"))
        self.act_export = A("&Export Warped Photo\u2026", self.export_warped, "Ctrl+E", "export")
        self.act_export_comp = A("Export &Composite\u2026", self.export_composite, "Ctrl+Shift+E")
        self.act_quit = A("&Quit", self.close, QKeySequence.StandardKey.Quit)

        self.act_undo = A("&Undo", self.undo, QKeySequence.StandardKey.Undo, "undo", name="act_undo")
        self.act_redo = A("&Redo", self.redo, ["Ctrl+Shift+Z", "Ctrl+Y"], "redo", name="act_redo")
        self.undo_stack.canUndoChanged.connect(self.act_undo.setEnabled)
        self.undo_stack.canRedoChanged.connect(self.act_redo.setEnabled)
        self.undo_stack.undoTextChanged.connect(lambda t: self.act_undo.setText(f"&Undo {t}".strip()))
        self.undo_stack.redoTextChanged.connect(lambda t: self.act_redo.setText(f"&Redo {t}".strip()))
        self.act_delete = A("&Delete Pair", self.delete_selected, [QKeySequence.StandardKey.Delete, "Backspace"],
                            "delete", name="act_delete")
        self.act_enabled = A("&Enabled", self.toggle_enabled, "E", checkable=True,
                             tip="Use the selected pair in the warp")
        self.kind_actions = {}
        self.kind_group = QActionGroup(self)
        for k, kind in enumerate(edits.EDITABLE_KINDS):
            a = A(kind.capitalize(), lambda checked=False, kd=kind: self.set_kind_selected(kd), f"Ctrl+{k + 1}",
                  checkable=True)
            self.kind_group.addAction(a)
            self.kind_actions[kind] = a

        self.act_fit = A("&Fit", self.fit_views, "F", "fit", tip="Show the whole photos (F)")
        self.act_one = A("&1:1", self.one_to_one, "1", "one_to_one", tip="One photo pixel per screen pixel (1)")
        self.act_zoom_in = A("Zoom &In", lambda: self._zoom_focused(1.25), QKeySequence.StandardKey.ZoomIn)
        self.act_zoom_out = A("Zoom &Out", lambda: self._zoom_focused(0.8), QKeySequence.StandardKey.ZoomOut)
        self.act_linked = self._option_action("&Linked Views", "linked", "link", "L")
        self.act_mesh = self._option_action("Deformed &Mesh", "show_mesh", "mesh", "M")
        self.act_residuals = self._option_action("&Residuals", "show_residuals", "residuals", "R")
        self.act_overlay = self._option_action("Warped &Overlay", "show_overlay", "overlay", "O")
        self.act_snap = self._option_action("&Snap to Endpoints", "snap", None, None)
        self.act_loupe = self._option_action("&Loupe While Dragging", "loupe", None, None)
        self.mode_actions = {}
        self.mode_group = QActionGroup(self)
        for k, mode in enumerate(COMPARISON_MODES):
            a = A(mode.capitalize(), lambda checked=False, md=mode: setattr(self.options, "mode", md), f"Alt+{k + 1}",
                  checkable=True)
            self.mode_group.addAction(a)
            self.mode_actions[mode] = a
        self.mode_actions[self.options.mode].setChecked(True)
        self.tool_group = QActionGroup(self)
        self.act_tool_line = A("Draw &Lines", lambda: setattr(self.options, "tool", "line"), "Shift+L", "line_tool",
                               checkable=True, tip="A drag on empty canvas draws a line pair")
        self.act_tool_point = A("Place &Points", lambda: setattr(self.options, "tool", "point"), "Shift+P",
                                "point_tool", checkable=True, tip="A click on empty canvas places a point pair")
        self.tool_group.addAction(self.act_tool_line)
        self.tool_group.addAction(self.act_tool_point)
        self.act_tool_line.setChecked(True)
        self.act_about = A("&About Rephoto", self.about)
        self.act_compare = A("Compare &Methods\u2026", self.compare_methods, "Ctrl+Shift+M", name="act_compare",
                             tip="The session warped by several methods side by side; click one to use it")

    def _option_action(self, text, option, icon_name, shortcut):
        a = self._action(text, None, shortcut, icon_name, checkable=True, name=f"act_{option}")
        a.setChecked(getattr(self.options, option))
        a.toggled.connect(lambda on, o=option: setattr(self.options, o, on))
        return a

    def _build_menus_and_toolbars(self) -> None:
        mb = self.menuBar()
        f = mb.addMenu("&File")
        for a in (self.act_new, self.act_open):
            f.addAction(a)
        self.recent_menu = f.addMenu("Open &Recent")
        f.addAction(self.act_demo)
        perspective_entry.install(self, f)  # the single-photo mode's menu entries and welcome buttons
        f.addSeparator()
        for a in (self.act_save, self.act_save_as):
            f.addAction(a)
        f.addSeparator()
        f.addAction(self.act_relink_ref)
        f.addAction(self.act_relink_mov)
        f.addSeparator()
        f.addAction(self.act_export)
        f.addAction(self.act_export_comp)
        f.addSeparator()
        f.addAction(self.act_close)
        f.addAction(self.act_quit)
        e = mb.addMenu("&Edit")
        e.addAction(self.act_undo)
        e.addAction(self.act_redo)
        e.addSeparator()
        e.addAction(self.act_delete)
        e.addAction(self.act_enabled)
        km = e.addMenu("&Kind")
        for a in self.kind_actions.values():
            km.addAction(a)
        e.addSeparator()
        e.addAction(self.act_tool_line)
        e.addAction(self.act_tool_point)
        e.addAction(self.act_snap)
        v = mb.addMenu("&View")
        for a in (self.act_fit, self.act_one, self.act_zoom_in, self.act_zoom_out, self.act_linked):
            v.addAction(a)
        v.addSeparator()
        cm = v.addMenu("&Comparison")
        for a in self.mode_actions.values():
            cm.addAction(a)
        v.addAction(self.act_compare)
        for a in (self.act_overlay, self.act_mesh, self.act_residuals, self.act_loupe):
            v.addAction(a)
        v.addSeparator()
        for d in (self.pairs_dock, self.method_dock, self.history_dock):
            v.addAction(d.toggleViewAction())
        h = mb.addMenu("&Help")
        h.addAction(self.act_about)

        tb = QToolBar("Main")
        tb.setObjectName("main_toolbar")
        tb.setIconSize(QSize(20, 20))
        for a in (self.act_new, self.act_open, self.act_save, None, self.act_undo, self.act_redo, None,
                  self.act_tool_line, self.act_tool_point):
            tb.addSeparator() if a is None else tb.addAction(a)
        self.new_kind = QComboBox()
        self.new_kind.setObjectName("new_kind_combo")
        self.new_kind.addItems(edits.EDITABLE_KINDS)
        self.new_kind.setCurrentText(self.options.new_kind)
        self.new_kind.setToolTip("Kind of newly drawn line pairs")
        self.new_kind.currentTextChanged.connect(lambda k: setattr(self.options, "new_kind", k))
        tb.addWidget(self.new_kind)
        tb.addSeparator()
        for a in (self.act_fit, self.act_one, self.act_linked, self.act_mesh, self.act_residuals):
            tb.addAction(a)
        self.addToolBar(tb)

        ct = QToolBar("Compare")
        ct.setObjectName("compare_toolbar")
        ct.addWidget(QLabel(" Compare: "))
        self.mode_combo = QComboBox()
        self.mode_combo.setObjectName("mode_combo")
        self.mode_combo.addItems(COMPARISON_MODES)
        self.mode_combo.setCurrentText(self.options.mode)
        self.mode_combo.currentTextChanged.connect(lambda m: setattr(self.options, "mode", m))
        ct.addWidget(self.mode_combo)
        ct.addWidget(QLabel("  Opacity "))
        self.opacity_slider = QSlider(Qt.Orientation.Horizontal)
        self.opacity_slider.setObjectName("opacity_slider")
        self.opacity_slider.setRange(0, 100)
        self.opacity_slider.setFixedWidth(140)
        self.opacity_slider.setValue(round(self.options.opacity * 100))
        self.opacity_slider.valueChanged.connect(lambda v: setattr(self.options, "opacity", v / 100))
        ct.addWidget(self.opacity_slider)
        ct.addWidget(QLabel("  Flicker "))
        self.flicker_spin = QDoubleSpinBox()
        self.flicker_spin.setRange(0.2, 20)
        self.flicker_spin.setSuffix(" Hz")
        self.flicker_spin.setValue(self.options.flicker_hz)
        self.flicker_spin.valueChanged.connect(lambda v: setattr(self.options, "flicker_hz", v))
        ct.addWidget(self.flicker_spin)
        ct.addWidget(QLabel("  Squares "))
        self.checker_spin = QSpinBox()
        self.checker_spin.setObjectName("checker_spin")
        self.checker_spin.setRange(4, 2000)
        self.checker_spin.setSuffix(" px")
        self.checker_spin.setToolTip("Checkerboard square size, in reference photo pixels")
        self.checker_spin.setValue(self.options.checker_px)
        self.checker_spin.valueChanged.connect(lambda v: setattr(self.options, "checker_px", v))
        ct.addWidget(self.checker_spin)
        self.addToolBar(ct)
        # a screen narrower than both toolbars gets the second on its own row, instead of its tail
        # hidden behind a nearly invisible overflow button; the window never gets narrower than one
        screen = self.screen().availableGeometry().width() if self.screen() is not None else 0
        if 0 < screen * 0.9 < tb.sizeHint().width() + ct.sizeHint().width() + 40:
            self.insertToolBarBreak(ct)
        self.setMinimumWidth(min(max(tb.sizeHint().width(), ct.sizeHint().width()) + 24, 1000))
        self._refresh_recent()

    def _build_status_bar(self) -> None:
        sb = self.statusBar()
        self.status_labels = {}
        for name in ("solve", "render", "residual", "energy"):
            lab = QLabel("")
            lab.setObjectName(f"status_{name}")
            lab.setMinimumWidth(96)
            sb.addPermanentWidget(lab)
            self.status_labels[name] = lab
        self.fold_label = QLabel("")
        self.fold_label.setObjectName("status_folds")
        self.fold_label.setStyleSheet("QLabel { color: white; background: #c0392b; padding: 1px 6px; "
                                      "border-radius: 3px; font-weight: bold; }")
        self.fold_label.hide()
        sb.addPermanentWidget(self.fold_label)
        self.error_label = QLabel("")
        self.error_label.setObjectName("status_error")
        self.error_label.setStyleSheet("QLabel { color: #ff6b6b; font-weight: bold; }")
        sb.addWidget(self.error_label, 1)

    # =================================================================== settings
    def _saved_options(self) -> dict:
        out = {}
        for name in PERSISTED_OPTIONS:
            v = self.settings.value(f"prefs/{name}")
            if v is None:
                continue
            default = ViewOptions.DEFAULTS[name]
            try:
                if isinstance(default, bool):
                    v = v if isinstance(v, bool) else str(v).lower() in ("1", "true", "yes")
                else:
                    v = type(default)(v)
                ViewOptions(**{name: v})
            except (TypeError, ValueError):
                continue
            out[name] = v
        return out

    def _restore_layout(self) -> None:
        geo = self.settings.value("window/geometry")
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
        state = self.settings.value("window/state")
        if state is not None:
            self.restoreState(state)
        split = self.settings.value("window/splitter")
        self._split_set = split is not None and self.splitter.restoreState(split)

    def _save_layout(self) -> None:
        s = self.settings
        s.setValue("window/geometry", self.saveGeometry())
        s.setValue("window/state", self.saveState())
        s.setValue("window/splitter", self.splitter.saveState())
        for name in PERSISTED_OPTIONS:
            s.setValue(f"prefs/{name}", getattr(self.options, name))
        s.sync()

    def last_folder(self) -> str:
        return str(self.settings.value("paths/last_folder", os.path.expanduser("~")))

    def _remember_folder(self, path: str) -> None:
        self.settings.setValue("paths/last_folder", os.path.dirname(os.path.abspath(path)))

    def recent_sessions(self) -> list[str]:
        v = self.settings.value("recent/sessions", [])
        if isinstance(v, str):
            v = [v]
        return [p for p in (v or []) if isinstance(p, str)]

    def _add_recent(self, path: str) -> None:
        path = os.path.abspath(path)
        items = [path] + [p for p in self.recent_sessions() if p != path]
        self.settings.setValue("recent/sessions", items[:MAX_RECENT])
        self._refresh_recent()

    def _refresh_recent(self) -> None:
        items = [p for p in self.recent_sessions() if os.path.exists(p)]
        self.recent_menu.clear()
        for p in items:
            a = self.recent_menu.addAction(os.path.basename(p))
            a.setToolTip(p)
            a.triggered.connect(lambda checked=False, path=p: self.open_session(path))
        self.recent_menu.setEnabled(bool(items))
        self.welcome.set_recent(items)
        self.welcome.set_demo_available(demo_session_path().exists())
        self.act_demo.setEnabled(demo_session_path().exists())

    # =================================================================== user-facing messages
    def show_error(self, title: str, text: str) -> None:
        """A plain-words error dialog (tests replace it to collect the messages)."""
        self.errors_shown.append((title, text))
        QMessageBox.warning(self, title, text)

    def ask_unsaved(self) -> str:
        """'save', 'discard' or 'cancel' (tests replace it)."""
        name = os.path.basename(self.model.path) if self.model.path else "this new session"
        box = QMessageBox(QMessageBox.Icon.Question, "Unsaved changes",
                          f"Save the changes to {name} before closing it?", parent=self)
        box.setStandardButtons(QMessageBox.StandardButton.Save | QMessageBox.StandardButton.Discard
                               | QMessageBox.StandardButton.Cancel)
        box.setDefaultButton(QMessageBox.StandardButton.Save)
        answer = box.exec()
        return {QMessageBox.StandardButton.Save: "save", QMessageBox.StandardButton.Discard: "discard"}.get(
            QMessageBox.StandardButton(answer), "cancel")

    def ask_path(self, kind: str, caption: str, start: str = "", flt: str = "") -> str:
        """A file dialog: kind 'open' or 'save'; '' when cancelled (tests replace it)."""
        return get_path(self, kind, caption, start or self.last_folder(), flt)

    def ask_overwrite(self, path: str) -> bool:
        """Yes/no: replace an existing file? (scripted runs and tests replace it)."""
        answer = QMessageBox.question(self, "Replace the file?", f"{path} exists. Replace it?",
                                      QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No,
                                      QMessageBox.StandardButton.No)
        return answer == QMessageBox.StandardButton.Yes

    def maybe_save(self) -> bool:
        """Before the session is closed: True to go on, False to stay (the user cancelled)."""
        if not self.model.dirty:
            return True
        answer = self.ask_unsaved()
        if answer == "save":
            return self.save()
        return answer == "discard"

    # =================================================================== edits
    def commit(self, before, after, text: str, merge_key=None) -> None:
        """Every edit of the session: one command on the undo stack."""
        if before is None or after is None:
            return
        if after == before:
            if self.model.session is not before:
                self.model.set_session(before, "changed")
            return
        push_edit(self.undo_stack, self.model, before, after, text, merge_key)

    def _dragging(self) -> bool:
        return any(v.controller.drag is not None for v in self.views.values()) or self.method_panel.beta.isSliderDown()

    def undo(self) -> None:
        if not self._dragging():
            self.undo_stack.undo()

    def redo(self) -> None:
        if not self._dragging():
            self.undo_stack.redo()

    def _selected_pair(self):
        sel = self.model.selection
        if sel is None or self.model.session is None:
            return None
        return edits.find_pair(self.model.session, sel.pair_id)

    def delete_selected(self) -> None:
        pair = self._selected_pair()
        if pair is None or self._dragging():
            return
        before = self.model.session
        self.commit(before, edits.remove_pair(before, pair.id), f"Delete pair {pair.id}")

    def toggle_enabled(self) -> None:
        pair = self._selected_pair()
        if pair is None:
            self.act_enabled.setChecked(False)
            return
        before = self.model.session
        on = not pair.enabled
        self.commit(before, edits.set_enabled(before, pair.id, on), f"{'Enable' if on else 'Disable'} pair {pair.id}")

    def set_kind_selected(self, kind: str) -> None:
        pair = self._selected_pair()
        if pair is None or not hasattr(pair, "kind"):
            self._on_selection(self.model.selection)
            return
        before = self.model.session
        self.commit(before, edits.set_kind(before, pair.id, kind, self.model.warp), f"Make pair {pair.id} {kind}")

    def _canvas_menu(self, side: str, pos) -> None:
        view = self.views[side]
        ev = view.pointer(_FakePos(QPointF(pos)), None)
        hit = view.controller.hit_test(ev.xy, ev.tolerance)
        if hit is None:
            return
        from ..model.model import Selection

        self.model.select(Selection(hit.pair_id, side, hit.part))
        menu = self.build_pair_menu()
        menu.exec(view.viewport().mapToGlobal(pos))

    def build_pair_menu(self) -> QMenu:
        menu = QMenu(self)
        pair = self._selected_pair()
        if hasattr(pair, "kind"):
            km = menu.addMenu("Kind")
            for a in self.kind_actions.values():
                km.addAction(a)
        menu.addAction(self.act_enabled)
        menu.addAction(self.act_delete)
        return menu

    # =================================================================== model events
    def _on_session(self, session, phase) -> None:
        self._update_actions()
        if session is None:
            return
        for side in ("reference", "moving"):
            photo = self.model.photos.get(side)
            path = session.reference_path if side == "reference" else session.moving_path
            if photo is not None and os.path.abspath(photo.path) != os.path.abspath(path):
                self._load_photo(side, path)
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
            self.mode_combo.setCurrentText(value)
            self.mode_actions[value].setChecked(True)
        elif name == "opacity":
            self.opacity_slider.setValue(round(value * 100))
        elif name == "tool":
            (self.act_tool_point if value == "point" else self.act_tool_line).setChecked(True)
        elif name == "new_kind":
            self.new_kind.setCurrentText(value)
        elif name == "checker_px":
            self.checker_spin.setValue(value)
        elif name == "linked" and value:
            self._on_view_changed("moving")
        act = getattr(self, f"act_{name}", None)
        if isinstance(act, QAction) and act.isCheckable() and act.isChecked() != bool(value):
            act.setChecked(bool(value))

    def _update_actions(self) -> None:
        has = self.model.session is not None
        ready = self.model.ready
        for a in (self.act_save, self.act_save_as, self.act_close, self.act_relink_ref, self.act_relink_mov):
            a.setEnabled(has)
        for a in (self.act_export, self.act_export_comp):
            a.setEnabled(ready and self.model.warp is not None)
        self.act_compare.setEnabled(ready)
        pair = self._selected_pair()
        self.act_delete.setEnabled(pair is not None)
        self.delete_button.setEnabled(pair is not None)
        self.act_enabled.setEnabled(pair is not None)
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
        m = self.model
        if not m.ready or self._closing:
            return None
        ref, mov = m.photos["reference"], m.photos["moving"]
        self._request_id += 1
        self.worker.submit(SolveRequest(
            request_id=self._request_id, generation=self._generation, session=m.session,
            moving_size=(mov.width, mov.height), reference_size=(ref.width, ref.height),
            moving_display=mov.bgra if mov.bgra is not None else mov.display, preview_pixels=self.preview_pixels,
            moving_factor=mov.bgra_factor if mov.bgra is not None else 1.0,
            reference_display=ref.display, moving_full=mov.display, settled=m.phase == "changed",
        ))
        return self._request_id

    @property
    def last_request_id(self) -> int:
        return self._request_id

    def _on_worker_result(self, result) -> None:
        """GUI thread (queued): show the result unless it is stale."""
        if self._closing or result.generation != self._generation or result.request_id <= self._shown_id:
            return
        self._shown_id = result.request_id
        self.model.set_result(result)
        self.resultShown.emit(result)

    def _on_worker_agreement(self, message) -> None:
        """GUI thread (queued): edge offsets of the result on screen (older ones are dropped)."""
        request_id, generation, values = message
        if not self._closing and generation == self._generation and request_id == self._shown_id:
            self.model.set_agreement(values)

    def _on_result(self, result) -> None:
        lab = self.status_labels
        good = self.model.good_result
        if good is not None:
            lab["solve"].setText(f"solve {good.solve_ms:.1f} ms")
            lab["render"].setText("render \u2014" if math.isnan(good.render_ms) else f"render {good.render_ms:.1f} ms")
            res = good.max_residual
            lab["residual"].setText(f"max residual {res:.2f} px")
            energy = getattr(good.warp, "energy", math.nan)
            lab["energy"].setText("energy \u2014" if math.isnan(energy) else f"energy {energy:.4g}")
            folds = good.folded
            self.fold_label.setText(f"\u26a0 {folds} cell{'s' if folds != 1 else ''} fold over")
            self.fold_label.setVisible(folds > 0)
        reason = collapse_reason(result.warp) if result is not None and result.warp is not None else None
        if result is not None and not result.ok:
            self.error_label.setText(f"Cannot solve: {result.error}. Showing the last warp that worked.")
        elif reason:
            self.error_label.setText(f"Nothing to export yet: {reason}.")
        elif result is not None and result.warp is not None and result.warp.conflicts:
            c = result.warp.conflicts
            names = ", ".join(str(i) for i in sorted(c, key=lambda i: -c[i]))
            self.error_label.setText(f"Pairs {names} contradict each other (up to {max(c.values()):.2g} px): "
                                     "met as closely as they allow.")
        else:
            self.error_label.setText("")
        self.reference_view._update_bounds()
        self._update_actions()

    # =================================================================== photos
    def _load_photo(self, side: str, path: str) -> None:
        path = str(path)
        if self._loading.get(side) == path:
            return  # already on its way
        self._loading[side] = path
        job = Job(lambda progress, cancelled: load_photo(path), f"load-{side}", tag=(side, path))
        job.succeeded.connect(self._photo_loaded, Qt.ConnectionType.QueuedConnection)
        job.failed.connect(self._photo_failed, Qt.ConnectionType.QueuedConnection)
        self._start_job(job)

    def _start_job(self, job: Job) -> None:
        self._jobs.append(job)
        job.finished.connect(self._prune_jobs, Qt.ConnectionType.QueuedConnection)
        job.start()

    def _prune_jobs(self) -> None:
        self._jobs = [j for j in self._jobs if not j.isFinished()]

    def _photo_loaded(self, job, photo) -> None:
        side, path = job.tag
        if self._loading.get(side) == path:
            del self._loading[side]
        session = self.model.session
        if session is None or self._closing:
            return
        want = session.reference_path if side == "reference" else session.moving_path
        if os.path.abspath(want) != os.path.abspath(photo.path):
            return  # a newer photo was asked for meanwhile
        self._detected[side] = None
        self.model.set_photo(side, photo)
        det = Job(lambda progress, cancelled, d=photo.display: detect_segments(d, cancelled=cancelled),
                  f"lines-{side}", tag=(side, photo.path))
        det.succeeded.connect(self._lines_detected, Qt.ConnectionType.QueuedConnection)
        self._start_job(det)

    def _lines_detected(self, job, segments) -> None:
        side, path = job.tag
        photo = self.model.photos.get(side)
        if photo is not None and photo.path == path:
            self._detected[side] = segments

    def _detected_lines(self, side: str):
        return self._detected.get(side)

    def _photo_failed(self, job, message: str) -> None:
        side, path = job.tag
        if self._loading.get(side) == path:
            del self._loading[side]
        if self._closing or self.model.session is None:
            return
        what = "reference (vintage)" if side == "reference" else "moving (modern)"
        self.show_error("Photo not available",
                        f"The {what} photo could not be opened:\n\n{message}\n\n"
                        f"Use File \u2192 Relink {side.capitalize()} Photo to point the session at it. "
                        "Your line pairs are kept.")

    def relink(self, side: str, path: str | None = None) -> None:
        session = self.model.session
        if session is None:
            return
        if path is None:
            path = self.ask_path("open", f"Locate the {side} photo", flt=PHOTO_FILTER)
            if not path:
                return
        self._remember_folder(path)
        field = "reference_path" if side == "reference" else "moving_path"
        after = replace(session, **{field: os.path.abspath(path)})
        self.commit(session, after, f"Relink {side} photo")
        if self.model.photos.get(side) is None:  # otherwise the session change reloads it
            self._load_photo(side, os.path.abspath(path))

    def _photos_dropped(self, paths: list, side: str | None = None) -> None:
        photos = [p for p in paths if _is_photo(p)]
        sessions = [p for p in paths if p.endswith(".json")]
        if sessions and not photos:
            self.open_session(sessions[0])
            return
        if not photos:
            return
        if self.model.session is None or side is None:
            ref = photos[0]
            mov = photos[1] if len(photos) > 1 else ""
            self.new_session(ref, mov)
        else:
            self.relink(side, photos[0])

    # =================================================================== files
    def new_session(self, reference: str = "", moving: str = "") -> bool:
        if not self.maybe_save():
            return False
        if not (reference and moving and os.path.isfile(reference) and os.path.isfile(moving)):
            dlg = NewSessionDialog(self.last_folder, reference or "", moving or "", self)
            if dlg.exec() != NewSessionDialog.DialogCode.Accepted:
                return False
            reference, moving = dlg.paths()
        self._remember_folder(moving)
        self.start_session(core.Session.new(os.path.abspath(reference), os.path.abspath(moving)), None)
        return True

    def open_session_dialog(self) -> None:
        path = self.ask_path("open", "Open session", flt=SESSION_FILTER)
        if path:
            self.open_session(path)

    def open_demo(self) -> None:
        p = demo_session_path()
        if not p.exists():
            self.show_error("Demo not installed", f"The demo session {p} is not there.")
            return
        self.open_session(str(p), as_template=True)

    def open_session(self, path: str, as_template: bool = False) -> bool:
        """Open a session file; ``as_template`` opens it untitled (Save asks where), as for the demo."""
        if not self.maybe_save():
            return False
        try:
            session = core.load_session(path)
        except (core.SessionError, OSError, ValueError) as exc:
            self.show_error("Cannot open the session", f"{path} could not be opened:\n\n{exc}")
            return False
        if perspective_entry.route(self, session, path, as_template):  # one photo: its own window
            if not as_template:
                self._add_recent(path)
            return True
        if as_template:
            self.start_session(session, None, saved=True)
            return True
        self._remember_folder(path)
        self._add_recent(path)
        self.start_session(session, os.path.abspath(path))
        self.autosave.warn_if_open_elsewhere(path)
        return True

    def start_session(self, session, path: str | None, saved: bool | None = None) -> None:
        self._generation += 1
        self.options.new_kind = ViewOptions.DEFAULTS["new_kind"]  # every session starts with flexible lines
        self._shown_id = -1
        self.undo_stack.clear()
        self._loading = {}
        self._detected = {"reference": None, "moving": None}
        self.model.photos = {"reference": None, "moving": None}
        for side in ("reference", "moving"):
            self.model.set_photo(side, None)
        self.model.open(session, path, saved)
        self._apply_view_state(session.view)
        self.stack.setCurrentWidget(self.splitter)
        if not self._split_set:  # both photos get the same width at first (the moving view had a third)
            self._split_set = True
            total = sum(self.splitter.sizes()) or self.splitter.width()
            self.splitter.setSizes([total // 2, total - total // 2])
        for warning in getattr(session, "warnings", ()):
            self.statusBar().showMessage(str(warning), 10000)
        missing = dict(getattr(session, "missing", {}))
        for side in ("reference", "moving"):
            if side in missing:
                self._offer_relink(side, missing[side])
            else:
                self._load_photo(side, str(session.reference_path if side == "reference" else session.moving_path))

    def _offer_relink(self, side: str, path) -> None:
        """A photo of the session is not where the session says: ask for it (the pairs are kept)."""
        what = "reference (vintage)" if side == "reference" else "moving (modern)"
        if self.ask_locate(side, f"The {what} photo of this session is not at\n{path}\n\n"
                                 "Would you like to locate it? Your line pairs are kept either way; you can also "
                                 f"do it later with File \u2192 Relink {side.capitalize()} Photo."):
            self.relink(side)

    def ask_locate(self, side: str, text: str) -> bool:
        """Yes/no: locate a missing photo now? (tests replace it)."""
        answer = QMessageBox.question(self, "Photo not found", text,
                                      QMessageBox.StandardButton.Yes | QMessageBox.StandardButton.No)
        return answer == QMessageBox.StandardButton.Yes

    def _apply_view_state(self, view: dict) -> None:
        for name in ("mode", "opacity", "swipe", "show_mesh", "show_residuals"):
            if name in view:
                try:
                    setattr(self.options, name, view[name])
                except (TypeError, ValueError):
                    pass

    def _view_state(self) -> dict:
        out = {k: getattr(self.options, k) for k in ("mode", "opacity", "swipe", "show_mesh", "show_residuals")}
        for side, v in self.views.items():
            c = v.centre_scene()
            out[f"{side}_view"] = {"zoom": v.zoom(), "centre": [c.x(), c.y()]}
        return out

    def save(self) -> bool:
        if self.model.session is None:
            return False
        if not self.model.path:
            return self.save_as()
        return self._save_to(self.model.path)

    def save_as(self) -> bool:
        if self.model.session is None:
            return False
        start = self.model.path or os.path.join(self.last_folder(), "untitled.rephoto.json")
        path = self.ask_path("save", "Save session as", start, SESSION_FILTER)
        if not path:
            return False
        if not path.endswith(".json"):
            path += ".rephoto.json"
        return self._save_to(path)

    def _save_to(self, path: str) -> bool:
        session = self.model.session
        try:
            core.save_session(replace(session, view=self._view_state()), path)
        except (core.SessionError, OSError, ValueError, TypeError) as exc:
            self.show_error("Cannot save", f"The session could not be written to {path}:\n\n{exc}\n\n"
                                           "Nothing was lost: the session is still open. Try another folder.")
            return False
        self.model.mark_saved(os.path.abspath(path))
        self.undo_stack.setClean()
        self._remember_folder(path)
        self._add_recent(path)
        self.statusBar().showMessage(f"Saved {path}", 4000)
        return True

    def close_session(self) -> bool:
        if not self.maybe_save():
            return False
        self._generation += 1
        self.undo_stack.clear()
        self.model.close()
        self._show_welcome()
        return True

    # =================================================================== export
    def _export_default(self, suffix: str) -> str:
        base = os.path.splitext(os.path.basename(self.model.session.moving_path))[0]
        folder = str(self.settings.value("paths/export_folder", os.path.dirname(self.model.session.moving_path)))
        return os.path.join(folder, f"{base}{suffix}.png")

    def export_warped(self, choice=None) -> Job | None:
        return self._export(False, choice)

    def export_composite(self, choice=None) -> Job | None:
        return self._export(True, choice)

    def _export(self, composite_kind: bool, choice=None) -> Job | None:
        if not self.model.ready:
            return None
        if choice is None:
            dlg = ExportDialog(self._export_default("_composite" if composite_kind else "_warped"), composite_kind,
                               self.options.opacity, self)
            if dlg.exec() != ExportDialog.DialogCode.Accepted:
                return None
            choice = dlg.choice()
        if not choice.path:
            return None
        session = self.model.session
        try:
            guard_export(choice.path, session, self.model.path, self.ask_overwrite)
        except OutputRefused as exc:
            if exc.message:
                self._export_failed(exc.message)
            return None
        self.settings.setValue("paths/export_folder", os.path.dirname(os.path.abspath(choice.path)))
        ref, mov = self.model.photos["reference"], self.model.photos["moving"]
        session_path = self.model.path

        def work(progress, cancelled):  # the core's export path, as `rephoto warp` / `composite`
            done = run_export(choice, session, session_path, ref.photo, mov.photo, progress, cancelled)
            return None if done is None else choice.path

        job = Job(work, "export")
        dlg = QProgressDialog("Exporting at full resolution\u2026", "Cancel", 0, 1000, self)
        dlg.setObjectName("export_progress")
        dlg.setWindowTitle("Export")
        dlg.setWindowModality(Qt.WindowModality.WindowModal)
        dlg.setMinimumDuration(300)
        dlg.setAutoClose(False)
        dlg.setAutoReset(False)
        dlg.setValue(0)
        relay = _JobRelay(self)
        relay.dialog = dlg
        job.progressed.connect(relay.on_progress, Qt.ConnectionType.QueuedConnection)
        job.succeeded.connect(relay.on_success, Qt.ConnectionType.QueuedConnection)
        job.failed.connect(relay.on_failure, Qt.ConnectionType.QueuedConnection)
        job.finished.connect(relay.on_finished, Qt.ConnectionType.QueuedConnection)
        dlg.canceled.connect(job.cancel)
        self.export_job, self.export_relay = job, relay
        self._start_job(job)
        return job

    def _export_done(self, path) -> None:
        if path:
            self.statusBar().showMessage(f"Exported {path}", 6000)

    def _export_failed(self, message: str) -> None:
        self.show_error("Export failed", f"The export did not complete:\n\n{message}\n\nThe session is unchanged.")

    # =================================================================== views
    def fit_views(self) -> None:
        for v in self.views.values():
            v.fit()

    def one_to_one(self) -> None:
        for v in self.views.values():
            v.one_to_one()

    def _zoom_focused(self, factor: float) -> None:
        view = self._view_under_cursor() or (self.moving_view if self.moving_view.hasFocus() else self.reference_view)
        vp = view.viewport()
        view.zoom_by(factor, QPointF(vp.width() / 2, vp.height() / 2))

    def _view_under_cursor(self):
        from PySide6.QtGui import QCursor

        for v in self.views.values():
            vp = v.viewport()
            if v.isVisible() and vp.rect().contains(vp.mapFromGlobal(QCursor.pos())):
                return v
        return None

    def _on_view_changed(self, side: str) -> None:
        if not self.options.linked or self._linking or not self.model.ready:
            return
        src = self.views[side]
        other = "moving" if side == "reference" else "reference"
        dst = self.views[other]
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

    def shutdown(self) -> None:
        """Stop every thread (idempotent)."""
        self._closing = True
        for win in list(getattr(self, "perspective_windows", ())):
            win.shutdown()
        self.worker.stop()
        for job in list(self._jobs):
            job.stop()
        self._jobs.clear()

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
        if before is None or before.method.name == name:
            return
        self.commit(before, session_with_method(before, name), f"Method {name}")

    def closeEvent(self, event) -> None:
        if not self._closing and not self.maybe_save():
            event.ignore()
            return
        if getattr(self, "compare_dialog", None) is not None:
            self.compare_dialog.close()
        self._save_layout()
        for v in self.views.values():
            v.disconnect_model()
        self.pair_table.disconnect_model()
        self.method_panel.disconnect_model()
        self.shutdown()
        self.autosave.close()
        event.accept()


class _FakePos:
    """Just enough of a mouse event for :meth:`PhotoView.pointer` (context menus)."""

    def __init__(self, pos: QPointF):
        self._pos = pos

    def position(self) -> QPointF:
        return self._pos

    def modifiers(self):
        return Qt.KeyboardModifier.NoModifier


class _JobRelay(QObject):
    """GUI-thread receiver of an export job's signals (queued), driving its progress dialog."""

    def __init__(self, window: MainWindow):
        super().__init__(window)
        self.window = window
        self.dialog: QProgressDialog | None = None
        self.outcome = None

    def on_progress(self, fraction: float) -> None:
        if self.dialog is not None:
            self.dialog.setValue(int(fraction * 1000))

    def on_success(self, job, path) -> None:
        self.outcome = ("ok", path)
        self.window._export_done(path)

    def on_failure(self, job, message: str) -> None:
        self.outcome = ("error", message)
        self.window._export_failed(message)

    def on_finished(self) -> None:
        if self.outcome is None:
            self.outcome = ("cancelled", None)
        if self.dialog is not None:
            self.dialog.reset()
            self.dialog.close()
            self.dialog.deleteLater()
            self.dialog = None
        self.window._prune_jobs()

