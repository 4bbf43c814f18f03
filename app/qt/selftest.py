"""``rephoto --selftest``: check what a broken install or bundle would lack, and say it plainly.

The checks, in order: Qt's platform plugin loads (tested with a plugin loader first, because a
QApplication without its plugin aborts the process with no useful message); every icon is there
and draws (which needs Qt's SVG plugin); the demo session opens in a real window and the worker
solves it; one export writes a readable file into a temporary folder.  The run leaves the user's
settings alone and writes nowhere else.  Exit status 0 when all pass, 1 otherwise.
"""
from __future__ import annotations

import argparse
import glob
import os
import sys
import tempfile
import time
from collections.abc import Callable

from .. import assets

__all__ = ["main", "platform_name", "check_platform_plugin"]


class CheckFailed(Exception):
    """One check did not pass; the message says what is missing."""


def platform_name() -> str:
    """The Qt platform this run will use, choosing ``offscreen`` when there is no display."""
    name = os.environ.get("QT_QPA_PLATFORM", "")
    if not name:
        if os.environ.get("WAYLAND_DISPLAY"):
            name = "wayland"
        elif os.environ.get("DISPLAY"):
            name = "xcb"
        else:
            name = "offscreen"
            os.environ["QT_QPA_PLATFORM"] = name  # a check needs no screen
    return name.split(":", 1)[0].split(";", 1)[0]


def check_platform_plugin(name: str) -> str:
    """Load the platform plugin ``name`` without a QApplication; return where it is, or raise."""
    from PySide6.QtCore import QCoreApplication, QPluginLoader

    folders = [os.path.join(p, "platforms") for p in QCoreApplication.libraryPaths()]
    extra = os.environ.get("QT_QPA_PLATFORM_PLUGIN_PATH")
    if extra:
        folders.insert(0, extra)
    candidates = [f for d in folders for f in sorted(glob.glob(os.path.join(d, f"*q{name}.*")))]
    if not candidates:
        looked = ", ".join(folders) or "(Qt reports no plugin folder)"
        raise CheckFailed(f"Qt platform plugin '{name}' is missing (looked in {looked})")
    loader = QPluginLoader(candidates[0])
    if not loader.load():
        raise CheckFailed(f"Qt platform plugin '{name}' at {candidates[0]} does not load: {loader.errorString()}")
    return candidates[0]


def _wait(app, done: Callable[[], bool], timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > deadline:
            return False
        app.processEvents()
        time.sleep(0.01)
    return True


def _check_icons() -> str:
    import numpy as np
    from PySide6.QtGui import QIcon, QImage

    folder = assets.root() / "icons"
    absent = [f"{n}.svg" for n in assets.ICONS if assets.icon_path(n) is None]
    if absent:
        raise CheckFailed(f"icons missing from {folder}: {', '.join(absent)}")
    blank = []
    for n in assets.ICONS:
        img = QIcon(str(assets.icon_path(n))).pixmap(32, 32).toImage()
        if img.isNull():
            blank.append(n)
            continue
        img = img.convertToFormat(QImage.Format.Format_RGBA8888)
        alpha = np.frombuffer(img.constBits(), np.uint8, img.sizeInBytes())[3::4]
        if not alpha.any():
            blank.append(n)
    if blank:
        raise CheckFailed(f"icons do not draw (is Qt's SVG plugin missing?): {', '.join(blank)}")
    return f"{len(assets.ICONS)} icons in {folder}"


def _check_demo(app, window, timeout_s: float) -> str:
    absent = [f for f in assets.missing() if f.startswith("demo/")]
    if absent:
        raise CheckFailed(f"demo files missing from {assets.root()}: {', '.join(absent)}")
    if not window.act_demo.isEnabled():
        raise CheckFailed("File > Open the Demo Session is disabled")
    window.act_demo.trigger()  # the menu action a person uses
    if window.errors_shown:
        raise CheckFailed("the demo session does not open: " + "; ".join(t for _, t in window.errors_shown))
    if not _wait(app, lambda: window.model.good_result is not None or bool(window.errors_shown), timeout_s):
        raise CheckFailed(f"the demo session was not solved within {timeout_s:.0f} s")
    if window.errors_shown:
        raise CheckFailed("the demo session does not solve: " + "; ".join(t for _, t in window.errors_shown))
    result = window.model.good_result
    pairs = len(window.model.session.line_pairs)
    if not result.max_residual < 1.0:
        raise CheckFailed(f"the demo session solved badly: largest residual {result.max_residual:.2f} px")
    from asapcore.solve import factor

    backend = "CHOLMOD" if factor.HAVE_CHOLMOD else "SuperLU (cholespy is missing: slower)"
    return f"opened and solved with {backend} ({pairs} line pairs, largest residual {result.max_residual:.2f} px)"


def _check_export(app, window, folder: str, timeout_s: float) -> str:
    from ..model import core
    from .dialogs import ExportChoice

    path = os.path.join(folder, "selftest_warped.png")
    job = window.export_warped(ExportChoice(path=path, what="warped"))
    if job is None:
        raise CheckFailed("export did not start (no session ready)")
    relay = window.export_relay  # the GUI-thread receiver of the job's outcome
    if not _wait(app, lambda: relay.outcome is not None, timeout_s):
        job.cancel()
        raise CheckFailed(f"export did not finish within {timeout_s:.0f} s")
    _wait(app, job.isFinished, 10)
    kind, detail = relay.outcome
    if kind != "ok":
        raise CheckFailed(f"export {'failed: ' + str(detail) if kind == 'error' else 'was cancelled'}")
    if not os.path.exists(path):
        raise CheckFailed(f"export wrote no file at {path}")
    image = core.read_image(path).pixels
    ref = window.model.photos["reference"]
    if image.shape[:2] != (ref.height, ref.width):
        raise CheckFailed(f"export wrote a {image.shape[1]}x{image.shape[0]} picture, not {ref.width}x{ref.height}")
    return f"wrote a {ref.width}x{ref.height} PNG ({os.path.getsize(path) // 1024} KB)"


def run(timeout_s: float = 60.0, out=None) -> int:
    """Run every check, print one line per check to ``out``; 0 when all pass, else 1."""
    out = out or sys.stdout
    from asapcore import __version__

    print(f"rephoto {__version__} self-test (resources: {assets.root()})", file=out)
    failed: list[str] = []

    def report(name: str, check: Callable[[], str]) -> bool:
        try:
            detail = check()
        except CheckFailed as exc:
            failed.append(name)
            print(f"  FAIL  {name}: {exc}", file=out)
            return False
        except Exception as exc:  # a broken install fails in ways nobody listed
            failed.append(name)
            print(f"  FAIL  {name}: {type(exc).__name__}: {exc}", file=out)
            return False
        print(f"  ok    {name}: {detail}", file=out)
        return True

    name = platform_name()
    if not report("Qt platform", lambda: f"plugin '{name}' loads ({check_platform_plugin(name)})"):
        print("self-test FAILED: Qt cannot start, so nothing else was checked", file=out)
        return 1

    from PySide6.QtCore import QSettings

    from .gui import make_application
    from .main_window import MainWindow

    app = make_application()
    with tempfile.TemporaryDirectory(prefix="rephoto-selftest-") as folder:
        # settings, recovery files and locks in the temporary folder: the user's stay untouched
        # (the XDG variables steer Qt's standard paths on Linux; this process ends after the test)
        for var in ("XDG_DATA_HOME", "XDG_CONFIG_HOME", "XDG_CACHE_HOME"):
            os.environ[var] = os.path.join(folder, var.lower())
        settings = QSettings(os.path.join(folder, "settings.ini"), QSettings.Format.IniFormat)
        report("icons", _check_icons)
        window = MainWindow(settings=settings)
        window.show_error = lambda title, text: window.errors_shown.append((title, text))
        window.ask_unsaved = lambda: "discard"
        try:
            window.show()
            if report("demo session", lambda: _check_demo(app, window, timeout_s)):
                report("export", lambda: _check_export(app, window, folder, timeout_s))
            else:
                failed.append("export")
                print("  FAIL  export: not tried (it needs the demo session)", file=out)
        finally:
            window.model._saved = window.model.session  # nothing to ask about on close
            window.close()
            window.shutdown()
            app.processEvents()
    if failed:
        print(f"self-test FAILED: {', '.join(dict.fromkeys(failed))}", file=out)
        return 1
    print("self-test passed", file=out)
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rephoto --selftest", description="Check that this installation is whole.")
    p.add_argument("--timeout", type=float, default=60.0, help="seconds each of the demo and export checks may take")
    args = p.parse_args(argv)
    return run(args.timeout)
