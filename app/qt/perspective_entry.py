"""Where the perspective mode meets the rest of the app: menu entries, welcome buttons, routing.

:func:`install` is the one call the main window makes: it adds "New Perspective Correction..."
and "Open the Perspective Demo" to the File menu and the welcome page, and the main window asks
:func:`route` whether a session it is opening belongs to this mode.  Perspective windows are
kept on the main window (``perspective_windows``) so that they live, and are stopped, with it.
"""
from __future__ import annotations

import os
from pathlib import Path

from PySide6.QtGui import QAction
from PySide6.QtWidgets import QPushButton

from asapcore.perspective import correct as P

from ..model import core
from . import filedialogs, perspective_autosave

__all__ = ["install", "route", "new_perspective", "open_any", "open_window", "perspective_demo_path"]

PHOTO_FILTER = filedialogs.PHOTO_FILTER  # asapcore.io.formats: the readers' list


def perspective_demo_path() -> Path:
    from .main_window import RESOURCES

    return RESOURCES / "demo" / "dogman-perspective.rephoto.json"


def install(main, file_menu) -> None:
    """Add the mode's entries to ``main``'s File menu (after its New action) and welcome page."""
    main.perspective_windows = []
    act = QAction("New &Perspective Correction\u2026", main)
    act.setObjectName("act_new_perspective")
    act.setToolTip("Correct the perspective of one photo: make verticals vertical, level horizontals")
    act.triggered.connect(lambda: new_perspective(main))
    demo = QAction("Open the P&erspective Demo", main)
    demo.setObjectName("act_perspective_demo")
    demo.triggered.connect(lambda: open_demo(main))
    actions = file_menu.actions()
    after = actions[1] if len(actions) > 1 else None  # after New and Open
    file_menu.insertAction(after, act)
    file_menu.insertAction(after, demo)
    main.act_new_perspective, main.act_perspective_demo = act, demo
    welcome = main.welcome
    lay = welcome.demo_button.parentWidget().layout()
    index = lay.indexOf(welcome.new_button) + 1
    welcome.new_perspective_button = QPushButton("New perspective correction\u2026")
    welcome.new_perspective_button.setObjectName("new_perspective_button")
    welcome.perspective_demo_button = QPushButton("Open the perspective demo")
    welcome.perspective_demo_button.setObjectName("perspective_demo_button")
    for k, b in enumerate((welcome.new_perspective_button,)):
        b.setMinimumHeight(34)
        lay.insertWidget(index + k, b)
    welcome.perspective_demo_button.setMinimumHeight(34)
    lay.insertWidget(lay.indexOf(welcome.demo_button) + 1, welcome.perspective_demo_button)
    welcome.new_perspective_button.clicked.connect(act.trigger)
    welcome.perspective_demo_button.clicked.connect(demo.trigger)
    available = perspective_demo_path().exists()
    welcome.perspective_demo_button.setEnabled(available)
    demo.setEnabled(available)


def open_window(main, session, path: str | None, as_template: bool = False):
    from .perspective_window import PerspectiveWindow

    settings = getattr(main, "settings", None)
    win = PerspectiveWindow(session, None if as_template else path, settings=settings)
    win.parent_main = main
    perspective_autosave.install(win)  # a recovery file shortly after edits, offered back after a crash
    if main is not None:
        main.perspective_windows.append(win)
        win.closed.connect(lambda w: main.perspective_windows.remove(w) if w in main.perspective_windows else None)
    win.show()
    win.raise_()
    win.activateWindow()
    return win


def may_close_all(main) -> bool:
    """Ask each of ``main``'s perspective windows with unsaved work (Save / Discard / Cancel), the
    window raised so that the person sees which; False at the first Cancel (or a failed save):
    then nothing is closed, and the windows already answered keep their work as it is."""
    for win in list(getattr(main, "perspective_windows", ())):
        if win.dirty:
            win.raise_()
            win.activateWindow()
        if not win.maybe_save():
            return False
    return True


def close_all(main) -> None:
    """Close ``main``'s perspective windows without asking again (:func:`may_close_all` has, or the
    app is quitting without questions): their threads stop and they leave the screen."""
    for win in list(getattr(main, "perspective_windows", ())):
        win.close_without_asking()


def route(main, session, path: str | None, as_template: bool = False) -> bool:
    """Open ``session`` in a perspective window if it is one; False leaves it to the main window."""
    if getattr(session, "mode", "rephoto") != "perspective":
        return False
    open_window(main, session, path, as_template)
    return True


def new_perspective(main, parent=None, photo: str | None = None):
    """Ask for one photo and open a perspective window on it."""
    asker = parent if parent is not None else main
    if photo is None:
        start = main.last_folder() if main is not None and hasattr(main, "last_folder") else ""
        photo = asker.ask_path("open", "Photo to correct", start, PHOTO_FILTER)
    if not photo:
        return None
    try:
        w, h = core.image_size(photo)
        limit = core.photo_io.DEFAULT_MAX_PIXELS
        if w * h > limit:
            raise ValueError(f"at {w} x {h} pixels it is larger than the {limit / 1e6:.0f} megapixels Rephoto opens")
    except Exception as exc:
        asker.show_error("Cannot open the photo", f"{photo} could not be read:\n\n{exc}")
        return None
    if main is not None and hasattr(main, "remember_folder"):
        main.remember_folder(photo)
    return open_window(main, P.new_session(os.path.abspath(photo)), None)


def open_demo(main):
    p = perspective_demo_path()
    if not p.exists():
        main.show_error("Demo not installed", f"The perspective demo {p} is not there.")
        return None
    session = core.load_session(p)
    return open_window(main, session, str(p), as_template=True)


def open_any(main, path: str, parent=None):
    """Open a session file of either mode."""
    try:
        session = core.load_session(path)
    except (core.SessionError, OSError, ValueError) as exc:
        (parent or main).show_error("Cannot open the session", f"{path} could not be opened:\n\n{exc}")
        return None
    if session.mode == "perspective":
        return open_window(main, session, path)
    if main is not None:
        main.open_session(path)
    return None
