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
                   help="open SESSION (or the welcome panel without one), wait for the first solve and render, "
                        "save a picture of the window, quit; never asks anything and leaves your settings alone")
    p.add_argument("--size", default="1500x900", help="window size WxH for --screenshot (default 1500x900)")
    p.add_argument("--timeout", type=float, default=90.0, help="seconds --screenshot waits at most (default 90)")
    p.add_argument("--overwrite", action="store_true", help="--screenshot may replace an existing picture")
    p.add_argument("--selftest", action="store_true", help="the same as 'rephoto --selftest'")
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

    from asapcore.io import decode as photo_decode

    photo_decode.capture_library_messages = False  # fd 2 is shared with Qt and the app's threads
    app = QApplication.instance()
    if app is None:
        app = QApplication(list(argv) if argv is not None else [sys.argv[0]])
        app.setOrganizationName("Rephoto")
        app.setApplicationName("Rephoto")
        # the desktop entry's name (packaging/): Wayland shells find the window's icon and menu entry by it
        app.setDesktopFileName("org.rephoto.Rephoto")
        _dark_palette(app)
    from . import gcguard

    gcguard.install()  # cyclic garbage (closed windows, dialogs) freed on the GUI thread, never a worker's
    return app


def _recovery_path() -> str:
    from PySide6.QtCore import QStandardPaths

    # GenericDataLocation + "Rephoto": AppDataLocation already ends in organisation/application,
    # which gave a doubled Rephoto/Rephoto folder
    base = QStandardPaths.writableLocation(QStandardPaths.StandardLocation.GenericDataLocation)
    folder = os.path.join(base, "Rephoto") if base else os.path.expanduser("~")
    os.makedirs(folder, exist_ok=True)
    return os.path.join(folder, "recovered.rephoto.json")


def _install_excepthook(window) -> None:
    """An unexpected error: save the work to a recovery file, then say so in plain words."""
    from PySide6.QtWidgets import QMessageBox

    def hook(exc_type, exc, tb):
        logging.getLogger("rephoto").error("".join(traceback.format_exception(exc_type, exc, tb)))
        saved = ""
        for other in getattr(window, "perspective_windows", ()):
            other.autosave.write_now()  # each perspective window's own recovery file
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


def _parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size must look like 1500x900, not {text!r}") from None
    if not (100 <= w <= 10000 and 100 <= h <= 10000):
        raise ValueError(f"--size must be between 100x100 and 10000x10000, not {text!r}")
    return w, h


def _quit_on_sigint(app, window) -> None:
    """Ctrl+C in the terminal quits (Qt's event loop would otherwise never let Python see it);
    unsaved work is kept in the recovery file first."""
    import signal

    from PySide6.QtCore import QTimer

    def quit_now() -> None:
        for other in getattr(window, "perspective_windows", ()):  # their work is offered back too
            other.autosave.write_now(keep=True)
        if window.model.dirty:
            # the window's recovery file, kept on this close and offered back at the next start
            if window.autosave.write_now(keep=True):
                print(f"rephoto: interrupted; your unsaved work is in {window.autosave.store.recovery_path}",
                      file=sys.stderr)
            else:
                print(f"rephoto: interrupted; the work could not be saved: {window.autosave.last_error}",
                      file=sys.stderr)
        else:
            print("rephoto: interrupted", file=sys.stderr)
        window.interrupted = True
        window.shutdown()  # sets _closing: no unsaved-changes question
        window.close()
        app.quit()

    signal.signal(signal.SIGINT, lambda *a: QTimer.singleShot(0, quit_now))
    window._sigint_tick = QTimer(window)  # wakes the interpreter so that the handler runs
    window._sigint_tick.timeout.connect(lambda: None)
    window._sigint_tick.start(200)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.selftest:  # also `rephoto SESSION --selftest`: there is one self-test
        from .selftest import run

        return run()
    size = None
    if args.screenshot:
        try:
            size = _parse_size(args.size)
            if not args.timeout > 0:
                raise ValueError("--timeout must be a positive number of seconds")
        except ValueError as exc:
            print(f"rephoto: {exc}", file=sys.stderr)
            return 2
    if args.session and not os.path.isfile(args.session):
        print(f"rephoto: no such session file: {args.session}", file=sys.stderr)
        return 2
    if args.screenshot:
        from asapcore.io.outputs import OutputError, check_output

        try:  # the photos are checked too, once the session is read
            check_output(args.screenshot, overwrite=args.overwrite, protected=[args.session], kinds="screenshot")
        except OutputError as exc:
            print(f"rephoto: {exc}", file=sys.stderr)
            return 2
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY") and not os.environ.get("QT_QPA_PLATFORM"):
        if args.screenshot or args.selftest:
            os.environ["QT_QPA_PLATFORM"] = "offscreen"
        else:
            print("rephoto: no display found (set DISPLAY, or QT_QPA_PLATFORM=offscreen for scripted use)",
                  file=sys.stderr)
            return 2
    app = make_application()
    if args.screenshot:
        from .scripted import screenshot_run

        assert size is not None  # parsed above for every screenshot run
        return screenshot_run(app, args.session, args.screenshot, size, args.timeout, args.overwrite)

    from PySide6.QtCore import QTimer

    from .main_window import MainWindow

    window = MainWindow()
    window.interrupted = False
    try:
        _install_excepthook(window)
        _quit_on_sigint(app, window)
        window.show()
        restored = window.autosave.offer_restore() if not args.selftest else False  # after a crash or a kill
        if args.session and not (restored and window.model.path == os.path.abspath(args.session)):
            window.open_session(args.session)
        if args.selftest:
            QTimer.singleShot(300, window.close)
        code = app.exec()
    finally:
        window.shutdown()
    return 130 if window.interrupted else code
