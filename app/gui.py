"""Starting the desktop application: ``rephoto``, ``rephoto SESSION``, ``rephoto gui [SESSION] [--screenshot OUT]``."""
from __future__ import annotations

import argparse
import logging
import os
import sys
import traceback

__all__ = ["main", "build_parser", "make_application"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rephoto gui", description="Open the Rephoto desktop application.")
    p.add_argument("session", nargs="?", help="a *.rephoto.json session to open")
    p.add_argument("--screenshot", metavar="OUT.png",
                   help="open SESSION, wait for the first solve and render, save a picture of the window, quit")
    p.add_argument("--size", default="1500x900", help="window size WxH for --screenshot (default 1500x900)")
    p.add_argument("--timeout", type=float, default=90.0, help="seconds --screenshot waits at most (default 90)")
    p.add_argument("--selftest", action="store_true", help="start the window, then quit (for packaging checks)")
    return p


def _dark_palette(app) -> None:
    from PySide6.QtGui import QColor, QPalette

    app.setStyle("Fusion")
    pal = QPalette()
    base, window, text = QColor(37, 37, 40), QColor(50, 50, 54), QColor(225, 225, 225)
    for role, colour in (
        (QPalette.ColorRole.Window, window), (QPalette.ColorRole.WindowText, text),
        (QPalette.ColorRole.Base, base), (QPalette.ColorRole.AlternateBase, window),
        (QPalette.ColorRole.ToolTipBase, window), (QPalette.ColorRole.ToolTipText, text),
        (QPalette.ColorRole.Text, text), (QPalette.ColorRole.Button, window),
        (QPalette.ColorRole.ButtonText, text), (QPalette.ColorRole.Highlight, QColor(66, 99, 216)),
        (QPalette.ColorRole.HighlightedText, QColor("white")), (QPalette.ColorRole.Link, QColor(110, 160, 255)),
        (QPalette.ColorRole.PlaceholderText, QColor(140, 140, 140)),
    ):
        pal.setColor(role, colour)
    pal.setColor(QPalette.ColorGroup.Disabled, QPalette.ColorRole.Text, QColor(120, 120, 120))
    pal.setColor(QPalette.ColorGroup.Disabled, QPalette.ColorRole.ButtonText, QColor(120, 120, 120))
    pal.setColor(QPalette.ColorGroup.Disabled, QPalette.ColorRole.WindowText, QColor(120, 120, 120))
    app.setPalette(pal)


def make_application(argv=None):
    """The QApplication (created once), with names for QSettings and the dark Fusion look."""
    from PySide6.QtWidgets import QApplication

    app = QApplication.instance()
    if app is None:
        app = QApplication(list(argv) if argv is not None else [sys.argv[0]])
        app.setOrganizationName("Rephoto")
        app.setApplicationName("Rephoto")
        _dark_palette(app)
    return app


def _recovery_path() -> str:
    from PySide6.QtCore import QStandardPaths

    folder = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.AppDataLocation) or os.path.expanduser("~")
    os.makedirs(folder, exist_ok=True)
    return os.path.join(folder, "recovered.rephoto.json")


def _install_excepthook(window) -> None:
    """An unexpected error: save the work to a recovery file, then say so in plain words."""
    from PySide6.QtWidgets import QMessageBox

    def hook(exc_type, exc, tb):
        logging.getLogger("rephoto").error("".join(traceback.format_exception(exc_type, exc, tb)))
        saved = ""
        autosave = getattr(window, "autosave", None)
        if autosave is not None and window.model.dirty:
            # the window's own recovery file: offered back at the next start if this one dies
            if autosave.write_now():
                saved = f"\n\nYour work was saved to {autosave.store.recovery_path}."
            else:
                saved = f"\n\n(The work could not be saved to a recovery file: {autosave.last_error})"
        QMessageBox.critical(window, "Something went wrong",
                             f"An unexpected error happened: {exc}{saved}\n\nThe session is still open.")

    sys.excepthook = hook


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY") and not os.environ.get("QT_QPA_PLATFORM"):
        if args.screenshot or args.selftest:
            os.environ["QT_QPA_PLATFORM"] = "offscreen"
        else:
            print("rephoto: no display found (set DISPLAY, or QT_QPA_PLATFORM=offscreen for scripted use)",
                  file=sys.stderr)
            return 2
    app = make_application()
    from PySide6.QtCore import QTimer

    from .main_window import MainWindow

    window = MainWindow()
    status = {"code": 0}
    if args.screenshot:
        try:
            w, h = (int(v) for v in args.size.lower().split("x"))
        except ValueError:
            print(f"rephoto: --size must look like 1500x900, not {args.size!r}", file=sys.stderr)
            return 2
        window.resize(w, h)
    else:
        _install_excepthook(window)
    if args.screenshot:
        # a scripted run has nobody to click a dialog away: errors go to stderr instead
        window.show_error = lambda title, text: (window.errors_shown.append((title, text)),
                                                 print(f"rephoto: {title}: {text}", file=sys.stderr))
    window.show()
    restored = None
    if not (args.screenshot or args.selftest):
        if window.autosave.offer_restore():  # work of a window that crashed or was killed
            restored = window.model.path
    if args.session and not (restored and os.path.abspath(args.session) == restored):
        if not window.open_session(args.session):
            if args.screenshot:
                window.shutdown()
                return 2
    if args.screenshot:

        def done(ok: bool) -> None:
            status["code"] = 0 if ok else 1
            if ok:
                print(args.screenshot)
            else:
                print("rephoto: the first solve and render did not arrive in time", file=sys.stderr)
            window.model._saved = window.model.session  # nothing to ask about: this run only looks
            window.close()
            app.quit()

        window.screenshot_when_ready(args.screenshot, args.timeout, done)
    elif args.selftest:
        QTimer.singleShot(300, window.close)
    code = app.exec()
    window.shutdown()
    return status["code"] or code
