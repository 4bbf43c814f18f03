"""What a person uses, for journey tests: menu actions found by their text, toolbar buttons,
modal dialogs filled through their widgets, and the pixels the screen really shows."""
from __future__ import annotations

import time

import numpy as np
from PySide6.QtCore import QTimer
from PySide6.QtGui import QGuiApplication, QImage
from PySide6.QtWidgets import QAbstractButton, QApplication, QDialogButtonBox, QLineEdit, QMenu, QToolButton


def _plain(text: str) -> str:
    return text.replace("&", "").replace("\u2026", "").replace("...", "").strip()


def menu_action(window, *path: str):
    """The QAction at menu path, e.g. ``menu_action(win, "File", "Export Warped Photo")``."""
    actions = window.menuBar().actions()
    found = None
    for k, name in enumerate(path):
        matches = [a for a in actions if _plain(a.text()) == name or _plain(a.text()).startswith(name)]
        assert matches, f"no menu entry {name!r} among {[_plain(a.text()) for a in actions]}"
        found = matches[0]
        if k < len(path) - 1:
            menu = found.menu()
            assert isinstance(menu, QMenu), f"{name!r} is not a menu"
            menu.aboutToShow.emit()  # menus filled on show (Recent) fill themselves
            actions = menu.actions()
    return found


def all_menu_actions(window):
    """Every (path, action) reachable from the menu bar, sub-menus included."""
    out = []

    def walk(menu, prefix):
        menu.aboutToShow.emit()
        for a in menu.actions():
            if a.isSeparator():
                continue
            if a.menu() is not None:
                walk(a.menu(), prefix + (_plain(a.text()),))
            else:
                out.append((prefix + (_plain(a.text()),), a))

    for top in window.menuBar().actions():
        walk(top.menu(), (_plain(top.text()),))
    return out


def toolbar_button(window, action):
    """The QToolButton that shows ``action`` on one of the window's toolbars."""
    from PySide6.QtWidgets import QToolBar

    for tb in window.findChildren(QToolBar):
        w = tb.widgetForAction(action)
        if isinstance(w, QToolButton):
            return w
    raise AssertionError(f"{_plain(action.text())!r} is on no toolbar")


def on_next_modal(handler, timeout_s: float = 60.0, besides=None):
    """Run ``handler(dialog)`` once a modal dialog is up (call before what opens it); ``besides``:
    a dialog already up that is not the one to wait for (the parent of a nested dialog).

    Returns a dict whose "seen" entry holds the dialog (or None) and "error" any exception the
    handler raised (re-raise it in the test)."""
    state = {"seen": None, "error": None}
    deadline = time.monotonic() + timeout_s

    def poll():
        dlg = QApplication.activeModalWidget()
        if dlg is not None and dlg.isVisible() and dlg is not besides:
            state["seen"] = dlg
            try:
                handler(dlg)
            except BaseException as exc:  # surfaced by the test, never swallowed
                state["error"] = exc
                dlg.close()
            return
        if time.monotonic() < deadline:
            QTimer.singleShot(20, poll)

    QTimer.singleShot(0, poll)
    return state


def fill_file_dialog(dlg, path: str) -> None:
    """Type ``path`` in Qt's file dialog (the app never uses native ones) and accept it."""
    assert dlg.objectName() == "file_dialog", f"expected the app's file dialog, got {dlg!r}"
    edit = dlg.findChild(QLineEdit, "fileNameEdit")
    edit.setText(path)
    dlg.accept()


def press_button(dlg, text: str) -> None:
    """Click the button whose text is ``text`` (ampersands ignored) in a dialog."""
    for b in dlg.findChildren(QAbstractButton):
        if _plain(b.text()) == text and b.isVisible():
            b.click()
            return
    raise AssertionError(f"no button {text!r} in {dlg.windowTitle()!r}: "
                         f"{[_plain(b.text()) for b in dlg.findChildren(QAbstractButton)]}")


def dialog_ok(dlg) -> None:
    box = dlg.findChild(QDialogButtonBox)
    box.button(QDialogButtonBox.StandardButton.Ok).click()


def screen_pixels(widget) -> np.ndarray:
    """What the window system holds for ``widget`` now (its backing store), as (h, w, 3) uint8.

    Unlike ``widget.grab()``, which paints the widget afresh, this is the last picture actually
    painted: a view that moved but never repainted still shows the old one here.
    """
    window = widget.window().windowHandle()
    screen = QGuiApplication.primaryScreen()
    top_left = widget.mapTo(widget.window(), widget.rect().topLeft())
    pm = screen.grabWindow(window.winId(), top_left.x(), top_left.y(), widget.width(), widget.height())
    img = pm.toImage().convertToFormat(QImage.Format.Format_RGB888)
    arr = np.frombuffer(img.constBits(), np.uint8).reshape(img.height(), img.bytesPerLine())
    return arr[:, : img.width() * 3].reshape(img.height(), img.width(), 3).copy()
