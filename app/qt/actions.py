"""The main window's actions, declared once: name, text, shortcut, icon, handler; and where each
appears (menus, toolbar).  :func:`build_actions` turns the table into ``QAction``s on the window
(attribute ``name``), :func:`build_menus` fills the menu bar from :data:`MENUS`.

A handler is the name of a window method called *without* arguments (``triggered(bool)`` would
hand its ``checked`` flag to the slot's first parameter: ``export_warped(choice=False)`` once
failed so), with ``arg`` when given; an ``option`` action toggles that :class:`ViewOptions` flag.
"""
from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from PySide6.QtGui import QAction, QActionGroup, QIcon, QKeySequence
from PySide6.QtWidgets import QMainWindow, QMenu, QMenuBar

from ..assets import icon_path
from ..model import edits
from ..model.model import COMPARISON_MODES

__all__ = ["ActionSpec", "ACTIONS", "MENUS", "TOOLBAR", "build_actions", "build_menus", "icon"]

Key = Any  # a QKeySequence.StandardKey, a string, or a tuple of either


@dataclass(frozen=True)
class ActionSpec:
    """One action of the window.

    Attributes
    ----------
    name : the window's attribute for it (and its object name unless ``object_name``).
    text : menu text (``&`` marks the mnemonic).
    handler : the window method it calls, or None (``option`` actions).
    shortcut, icon, tip : as Qt shows them; ``checkable`` for toggles.
    option : the ViewOptions flag it toggles (checked = on).
    arg : passed to ``handler`` (the kind or comparison mode an entry picks).
    group : actions of one group are exclusive (one checked).
    """

    name: str
    text: str
    handler: str | None = None
    shortcut: Key = None
    icon: str | None = None
    checkable: bool = False
    tip: str | None = None
    option: str | None = None
    arg: Any = None
    group: str | None = None
    object_name: str | None = None


K = QKeySequence.StandardKey
ACTIONS: tuple[ActionSpec, ...] = (
    ActionSpec("act_new", "&New Session\u2026", "new_session", K.New, "new"),
    ActionSpec("act_open", "&Open Session\u2026", "open_session_dialog", K.Open, "open"),
    ActionSpec("act_demo", "Open the &Demo Session", "open_demo"),
    ActionSpec("act_save", "&Save", "save", K.Save, "save"),
    ActionSpec("act_save_as", "Save &As\u2026", "save_as", K.SaveAs),
    ActionSpec("act_close", "&Close Session", "close_session", K.Close),
    ActionSpec("act_relink_ref", "Relink &Reference Photo\u2026", "relink", arg="reference"),
    ActionSpec("act_relink_mov", "Relink &Moving Photo\u2026", "relink", arg="moving"),
    ActionSpec("act_export", "&Export Warped Photo\u2026", "export_warped", "Ctrl+E", "export"),
    ActionSpec("act_export_comp", "Export &Composite\u2026", "export_composite", "Ctrl+Shift+E"),
    ActionSpec("act_quit", "&Quit", "close", K.Quit),
    ActionSpec("act_undo", "&Undo", "undo", K.Undo, "undo"),
    ActionSpec("act_redo", "&Redo", "redo", ("Ctrl+Shift+Z", "Ctrl+Y"), "redo"),
    ActionSpec("act_delete", "&Delete Pair", "delete_selected", (K.Delete, "Backspace"), "delete"),
    ActionSpec("act_enabled", "&Enabled", "toggle_enabled", "E", checkable=True,
               tip="Use the selected pair in the warp"),
    *(ActionSpec(f"kind_{kind}", kind.capitalize(), "set_kind_selected", f"Ctrl+{k + 1}", checkable=True,
                 arg=kind, group="kind") for k, kind in enumerate(edits.EDITABLE_KINDS)),
    ActionSpec("act_tool_line", "Draw &Lines", "set_tool", "Shift+L", "line_tool", checkable=True, arg="line",
               group="tool", tip="A drag on empty canvas draws a line pair"),
    ActionSpec("act_tool_point", "Place &Points", "set_tool", "Shift+P", "point_tool", checkable=True, arg="point",
               group="tool", tip="A click on empty canvas places a point pair"),
    ActionSpec("act_fit", "&Fit", "fit_views", "F", "fit", tip="Show the whole photos (F)"),
    ActionSpec("act_one", "&1:1", "one_to_one", "1", "one_to_one", tip="One photo pixel per screen pixel (1)"),
    ActionSpec("act_zoom_in", "Zoom &In", "zoom_focused", K.ZoomIn, arg=1.25),
    ActionSpec("act_zoom_out", "Zoom &Out", "zoom_focused", K.ZoomOut, arg=0.8),
    ActionSpec("act_linked", "&Linked Views", option="linked", icon="link", shortcut="L"),
    ActionSpec("act_mesh", "Deformed &Mesh", option="show_mesh", icon="mesh", shortcut="M"),
    ActionSpec("act_residuals", "&Residuals", option="show_residuals", icon="residuals", shortcut="R"),
    ActionSpec("act_overlay", "Warped &Overlay", option="show_overlay", icon="overlay", shortcut="O"),
    ActionSpec("act_snap", "&Snap to Endpoints", option="snap"),
    ActionSpec("act_loupe", "&Loupe While Dragging", option="loupe"),
    *(ActionSpec(f"mode_{mode}", mode.capitalize(), "set_mode", f"Alt+{k + 1}", checkable=True, arg=mode,
                 group="mode") for k, mode in enumerate(COMPARISON_MODES)),
    ActionSpec("act_compare", "Compare &Methods\u2026", "compare_methods", "Ctrl+Shift+M",
               tip="The session warped by several methods side by side; click one to use it"),
    ActionSpec("act_about", "&About Rephoto", "about"),
)

#: the menu bar: "-" a separator, "@name" a place the window fills (a submenu or entries), a
#: (title, entries) tuple a submenu
MENUS: tuple[tuple[str, tuple], ...] = (
    ("&File", ("act_new", "act_open", "@recent", "act_demo", "@perspective", "-", "act_save", "act_save_as", "-",
               "act_relink_ref", "act_relink_mov", "-", "act_export", "act_export_comp", "-", "act_close",
               "act_quit")),
    ("&Edit", ("act_undo", "act_redo", "-", "act_delete", "act_enabled",
               ("&Kind", tuple(f"kind_{k}" for k in edits.EDITABLE_KINDS)), "-", "act_tool_line", "act_tool_point",
               "act_snap")),
    ("&View", ("act_fit", "act_one", "act_zoom_in", "act_zoom_out", "act_linked", "-",
               ("&Comparison", tuple(f"mode_{m}" for m in COMPARISON_MODES)), "act_compare", "act_overlay",
               "act_mesh", "act_residuals", "act_loupe", "-", "@docks")),
    ("&Help", ("act_about",)),
)
#: the main toolbar ("@new_kind": the kind box of new lines)
TOOLBAR = ("act_new", "act_open", "act_save", "-", "act_undo", "act_redo", "-", "act_tool_line", "act_tool_point",
           "@new_kind", "-", "act_fit", "act_one", "act_linked", "act_mesh", "act_residuals")


def icon(name: str) -> QIcon:
    p = icon_path(name)
    return QIcon(str(p)) if p is not None else QIcon()


def _keys(shortcut: Key) -> list[QKeySequence]:
    items = shortcut if isinstance(shortcut, (list, tuple)) else (shortcut,)
    return [QKeySequence(s) for s in items]


def build_actions(window: QMainWindow, specs: Iterable[ActionSpec] = ACTIONS) -> dict[str, QAction]:
    """A QAction per spec, added to ``window`` (shortcuts work without a menu) and set as its
    attribute; exclusive groups become QActionGroups."""
    made: dict[str, QAction] = {}
    groups: dict[str, QActionGroup] = {}
    options = getattr(window, "options", None)
    for spec in specs:
        a = QAction(spec.text, window)
        a.setObjectName(spec.object_name or (f"act_{spec.option}" if spec.option else spec.name))
        if spec.icon:
            a.setIcon(icon(spec.icon))
        if spec.shortcut is not None:
            a.setShortcuts(_keys(spec.shortcut))
        a.setCheckable(spec.checkable or spec.option is not None)
        if spec.tip:
            a.setStatusTip(spec.tip)
            a.setToolTip(spec.tip)
        if spec.option is not None and options is not None:
            a.setChecked(bool(getattr(options, spec.option)))
            a.toggled.connect(lambda on, o=spec.option: setattr(options, o, on))
        elif spec.handler is not None:
            a.triggered.connect(_caller(window, spec.handler, spec.arg))
        if spec.group is not None:
            groups.setdefault(spec.group, QActionGroup(window)).addAction(a)
        window.addAction(a)
        setattr(window, spec.name, a)
        made[spec.name] = a
    return made


def _caller(window: QMainWindow, handler: str, arg: Any) -> Callable[..., None]:
    def call(checked: bool = False) -> None:  # ``checked`` is not passed on (see the module doc)
        method = getattr(window, handler)
        method() if arg is None else method(arg)

    return call


def fill(container: QMenu | QMenuBar, entries: Iterable, actions: dict[str, QAction],
         places: dict[str, Callable[[QMenu], None]]) -> None:
    """Add ``entries`` (see :data:`MENUS`) to a menu."""
    for entry in entries:
        if entry == "-":
            container.addSeparator()
        elif isinstance(entry, tuple):
            sub = QMenu(entry[0], container)
            container.addMenu(sub)
            fill(sub, entry[1], actions, places)
        elif entry.startswith("@"):
            assert isinstance(container, QMenu)
            places[entry[1:]](container)
        else:
            container.addAction(actions[entry])


def build_menus(window: QMainWindow, actions: dict[str, QAction], places: dict[str, Callable[[QMenu], None]]) -> None:
    bar = window.menuBar()
    for title, entries in MENUS:
        fill(bar.addMenu(title), entries, actions, places)
