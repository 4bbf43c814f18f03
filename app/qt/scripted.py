"""``rephoto gui [SESSION] --screenshot OUT.png``: a run nobody watches.

It never opens a modal dialog (every question gets the answer that changes nothing, every error
goes to stderr), stops at ``--timeout`` whatever happens, shoots the welcome panel when no session
is given, says the real cause when it fails, writes through the output guard, and works on a
scratch copy of the settings so that the user's recent list and window layout stay as they were.
"""
from __future__ import annotations

import os
import sys
import tempfile
import time
from dataclasses import dataclass

__all__ = ["screenshot_run", "save_window_picture"]


def _say(text: str) -> None:
    print(f"rephoto: {text}", file=sys.stderr, flush=True)


def save_window_picture(window, path: str, overwrite: bool, protected=()) -> None:
    """Grab ``window`` and write it to ``path`` (atomically, through the output guard).

    Raises
    ------
    asapcore.io.outputs.OutputError or OSError with a one-line message.
    """
    from asapcore.io.outputs import check_output
    from asapcore.io.photos import atomic_write

    out = check_output(path, overwrite=overwrite, protected=protected, kinds="screenshot")
    image = window.grab().toImage()
    if image.isNull():
        raise OSError("the window could not be grabbed")
    from PySide6.QtCore import QBuffer, QByteArray, QIODevice

    data = QByteArray()
    buf = QBuffer(data)
    buf.open(QIODevice.OpenModeFlag.WriteOnly)
    fmt = "JPG" if out.suffix.lower() in (".jpg", ".jpeg") else "PNG"
    if not image.save(buf, fmt):
        raise OSError(f"the picture could not be encoded as {fmt}")
    buf.close()
    payload = data.data()
    atomic_write(out, lambda f: f.write(payload))


@dataclass
class _Outcome:
    """How the run ends: the exit status once decided (None while running) and why."""

    code: int | None = None
    why: str = ""


def screenshot_run(app, session_path: str | None, out: str, size: tuple[int, int], timeout_s: float,
                   overwrite: bool = False) -> int:
    """Open, wait for the first solve and render (or the welcome panel), save, quit: exit status."""
    from PySide6.QtCore import QSettings, QTimer

    from .main_window import MainWindow

    scratch = tempfile.TemporaryDirectory(prefix="rephoto-shot-")
    settings = QSettings(os.path.join(scratch.name, "settings.ini"), QSettings.Format.IniFormat)
    window = MainWindow(settings=settings)
    state = _Outcome()
    protected = [p for p in (session_path,) if p]

    def finish(code: int, why: str = "") -> int:
        """End the run with ``code`` (the first call decides); the exit status."""
        if state.code is not None:
            return state.code
        state.code, state.why = code, why
        if why:
            _say(why)
        window.shutdown()  # no unsaved-changes question on close
        window.close()
        app.quit()
        return code

    # nobody is there to answer: the answers that change nothing
    def error(title: str, text: str) -> None:
        window.errors_shown.append((title, text))
        finish(2, f"{title}: {' '.join(text.split())}")

    window.show_error = error
    window.ask_unsaved = lambda: "discard"
    window.ask_path = lambda *a, **k: ""
    window.ask_overwrite = lambda path: False
    window.ask_locate = lambda side, text: False

    def shoot() -> None:
        if state.code is not None:
            return
        try:
            # a perspective session opens in its own window: that is the picture
            target = (getattr(window, "perspective_windows", None) or [window])[-1]
            save_window_picture(target, out, overwrite, protected)
        except Exception as exc:  # OutputError, OSError: the real cause, in one line
            finish(2, f"could not save the screenshot: {exc}")
            return
        print(out)
        finish(0)

    started = time.monotonic()
    QTimer.singleShot(int(timeout_s * 1000),
                      lambda: finish(1, f"gave up after {timeout_s:g} s: the first solve and render did not arrive "
                                        f"({_waiting_for(window)})"))
    try:
        window.resize(*size)
        window.show()
        if session_path:
            if not window.open_session(session_path):
                return finish(2, f"cannot open {session_path}")
            perspective = getattr(window, "perspective_windows", None)
            session = perspective[-1].state.session if perspective else window.model.session
            protected += [str(session.reference_path), str(session.moving_path)]
            missing = dict(getattr(session, "missing", {}))
            if missing:
                names = ", ".join(f"the {side} photo {p}" for side, p in missing.items())
                return finish(2, f"cannot find {names} (open the session in the app to relink it)")
            # fail now, before any waiting, when the picture could not be written anyway
            from asapcore.io.outputs import OutputError, check_output

            try:
                check_output(out, overwrite=overwrite, protected=protected, kinds="screenshot")
            except OutputError as exc:
                return finish(2, str(exc))
            window.screenshot_when_ready(out, max(0.1, timeout_s - (time.monotonic() - started)),
                                         lambda ok: shoot() if ok else None, save=False)
        else:
            QTimer.singleShot(400, shoot)  # the welcome panel: once it is laid out and painted
        if state.code is None:
            app.exec()
    finally:
        window.shutdown()
        scratch.cleanup()
    return state.code if state.code is not None else 1


def _waiting_for(window) -> str:
    m = window.model
    if m.session is None:
        return "no session open"
    missing = [side for side, photo in m.photos.items() if photo is None]
    if missing:
        return f"still loading the {' and '.join(missing)} photo"
    if m.result is None:
        return "the solver has not answered"
    if not m.result.ok:
        return f"the solve failed: {m.result.error}"
    return "the overlay was not drawn"
