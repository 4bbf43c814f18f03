"""GUI test set-up: offscreen Qt, isolated settings, generated photos, and no thread left behind."""
from __future__ import annotations

import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import atexit  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import threading  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PySide6.QtCore import QSettings  # noqa: E402

# Every QSettings of this test process (a MainWindow built without one, as `gui.main` does; Qt's
# own file dialog history) lives in a scratch folder, never in the user's ~/.config: the tests
# neither read what a person or an earlier run left there nor change it.  Set before any
# QSettings exists (it does not move existing ones).
_SETTINGS_DIR = tempfile.mkdtemp(prefix="rephoto-test-settings-")
atexit.register(shutil.rmtree, _SETTINGS_DIR, True)
for _format in (QSettings.Format.NativeFormat, QSettings.Format.IniFormat):
    QSettings.setPath(_format, QSettings.Scope.UserScope, _SETTINGS_DIR)

DOGMAN = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "hpatches_v_dogman"

#: the moving photo is the reference seen through this homography (moving = H @ reference)
H_MOVING = np.array([[0.93, 0.06, 18.0], [-0.04, 0.97, 10.0], [-6e-5, 4e-5, 1.0]])


def facade(width: int = 480, height: int = 360) -> np.ndarray:
    """An RGB uint8 'building': gradient sky, a wall with a grid of windows, a few long edges."""
    y, x = np.mgrid[0:height, 0:width]
    img = np.zeros((height, width, 3), np.uint8)
    img[..., 0] = (90 + 100 * y / height).astype(np.uint8)
    img[..., 1] = (120 + 60 * x / width).astype(np.uint8)
    img[..., 2] = 200
    cv2.rectangle(img, (40, 60), (440, 330), (178, 120, 84), -1)
    rng = np.random.default_rng(3)
    for j in range(4):
        for i in range(6):
            x0, y0 = 60 + i * 64, 80 + j * 62
            colour = tuple(int(c) for c in rng.integers(20, 240, 3))
            cv2.rectangle(img, (x0, y0), (x0 + 40, y0 + 40), colour, -1)
            cv2.rectangle(img, (x0, y0), (x0 + 40, y0 + 40), (20, 20, 20), 2)
    cv2.line(img, (40, 60), (440, 60), (250, 250, 250), 3)
    cv2.line(img, (20, 345), (460, 345), (30, 30, 30), 4)
    return img


def moving_point(p):
    v = H_MOVING @ np.array([p[0], p[1], 1.0])
    return (float(v[0] / v[2]), float(v[1] / v[2]))


@pytest.fixture
def photos(tmp_path):
    """Paths of a generated reference photo and its perspective-changed moving photo (PNG)."""
    ref = facade()
    h, w = ref.shape[:2]
    mov = cv2.warpPerspective(ref, H_MOVING, (w + 20, h + 10), flags=cv2.INTER_LINEAR,
                              borderMode=cv2.BORDER_REPLICATE)
    rp, mp = tmp_path / "vintage.png", tmp_path / "modern.png"
    cv2.imwrite(str(rp), ref[:, :, ::-1])
    cv2.imwrite(str(mp), mov[:, :, ::-1])
    return str(rp), str(mp)


@pytest.fixture
def dogman():
    if not (DOGMAN / "1.ppm").exists():
        pytest.skip(f"HPatches v_dogman photos not found at {DOGMAN}")
    return str(DOGMAN / "1.ppm"), str(DOGMAN / "2.ppm")


@pytest.fixture
def settings(tmp_path):
    return QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)


@pytest.fixture(autouse=True)
def app_data(tmp_path, monkeypatch):
    """Autosave's locks and untitled recovery files go to a scratch folder, never the user's."""
    folder = tmp_path / "appdata"
    monkeypatch.setenv("REPHOTO_DATA_DIR", str(folder))
    return folder


def _close_windows_left_open() -> None:
    """Close what a test left on screen (a perspective window it never closed, a window of a test
    that failed half-way), its unsaved-work question answered "discard".

    Left open, it belongs to no later test, and the first one that quits the application
    (``gui.main``) had Qt close it: its "Save the changes?" box then waited for ever."""
    from PySide6.QtWidgets import QApplication

    if QApplication.instance() is None:
        return
    for widget in QApplication.topLevelWidgets():
        if hasattr(widget, "ask_unsaved"):
            widget.ask_unsaved = lambda: "discard"
        if widget.isVisible():
            widget.close()


@pytest.fixture(autouse=True)
def no_thread_left_running():
    """Fail the test when it leaves a QThread of the app, a Python thread or a live process running."""
    before = set(threading.enumerate())
    yield
    from app.qt.worker import running_threads, stop_all

    left = [t.objectName() for t in running_threads()]
    extra = [t.name for t in threading.enumerate()
             if t not in before and t.is_alive() and not isinstance(t, threading._DummyThread)]
    if left:
        stop_all()  # so that the process does not abort on a destroyed running QThread
    _close_windows_left_open()
    # the test's windows and dialogs are cyclic garbage: free them here, on the GUI thread,
    # not in a later test's worker thread (app.qt.gcguard)
    import gc

    gc.collect()
    gc.enable()  # the core's tests after these run as a plain Python program (a window disables it again)
    # the live solve's child processes end with their window (app.model.live_process)
    import multiprocessing

    children = [p for p in multiprocessing.active_children() if p.name == "rephoto-live"]
    for p in children:
        p.kill()
        p.join(10)
    if left or extra or children:
        pytest.fail(f"threads left running: {left + extra}; live processes left running: {len(children)}")


@pytest.fixture
def window(qtbot, settings):
    """A shown MainWindow with isolated settings; closed and its threads stopped afterwards."""
    from gui_helpers import SLOW_MS

    from app.qt.main_window import MainWindow

    win = MainWindow(settings=settings, preview_pixels=300_000)
    win.ask_unsaved = lambda: "discard"
    win.ask_rescale = lambda side, old, new: False  # a test that replaces a photo by a resized one says so
    win.errors = []
    win.show_error = lambda title, text: win.errors.append((title, text))
    qtbot.addWidget(win)
    win.resize(1200, 760)
    win.show()
    qtbot.waitExposed(win, timeout=SLOW_MS)
    yield win
    # closing the window asks about its perspective windows' unsaved work: nobody is there to answer
    for other in list(getattr(win, "perspective_windows", ())):
        other.ask_unsaved = lambda: "discard"
    win.close()
    win.shutdown()
