"""Scripted and terminal runs of the app (issue 7, items 5, 6, 10): never a modal dialog, the
real cause on failure, the user's settings untouched, a clean exit on bad --size and on Ctrl+C."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from gui_helpers import wait_for_window

pytestmark = pytest.mark.gui

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "resources" / "demo"


@pytest.fixture
def demo(tmp_path):
    for f in DEMO.iterdir():
        shutil.copy(f, tmp_path / f.name)
    return tmp_path / "demo.rephoto.json"


def _env(tmp_path, display=True):
    env = dict(os.environ, XDG_CONFIG_HOME=str(tmp_path / "config"), XDG_DATA_HOME=str(tmp_path / "data"),
               HOME=str(tmp_path / "home"))
    if display:
        env["QT_QPA_PLATFORM"] = "offscreen"
    else:
        for k in ("QT_QPA_PLATFORM", "DISPLAY", "WAYLAND_DISPLAY"):
            env.pop(k, None)
    return env


def rephoto(tmp_path, *args, timeout=300, display=True):
    t0 = time.monotonic()
    run = subprocess.run([sys.executable, "-m", "app.launcher", *map(str, args)], capture_output=True, text=True,
                         cwd=ROOT, env=_env(tmp_path, display), timeout=timeout)
    return run, time.monotonic() - t0


def _settings_files(tmp_path):
    return [p for p in (tmp_path / "config").rglob("*") if p.is_file()] if (tmp_path / "config").exists() else []


def test_missing_photos_give_a_message_not_a_dialog(demo, tmp_path):
    (tmp_path / "dogman_angle.png").rename(tmp_path / "moved_away.png")
    # the message comes at once, not after the screenshot's wait: a run that waited for its
    # --timeout would outlast subprocess's timeout and fail (no measured time decides it)
    run, _ = rephoto(tmp_path, "gui", demo, "--screenshot", tmp_path / "o.png", "--timeout", "900", timeout=300)
    assert run.returncode == 2, run.stderr
    assert "cannot find" in run.stderr and "dogman_angle.png" in run.stderr
    assert not (tmp_path / "o.png").exists()


def test_the_welcome_panel_can_be_shot_and_settings_stay_untouched(tmp_path):
    out = tmp_path / "welcome.png"
    # shot without waiting for a solve: a run that waited for its --timeout would outlast
    # subprocess's timeout (and exit 1 on giving up)
    run, _ = rephoto(tmp_path, "gui", "--screenshot", out, "--size", "900x600", "--timeout", "900", timeout=300)
    assert run.returncode == 0, run.stderr
    from PIL import Image

    img = np.asarray(Image.open(out).convert("L"))
    assert img.shape == (600, 900) and np.unique(img).size > 20
    assert _settings_files(tmp_path) == []


def test_a_session_screenshot_leaves_the_recent_list_and_layout_alone(demo, tmp_path):
    run, _ = rephoto(tmp_path, "gui", demo, "--screenshot", tmp_path / "s.png", "--size", "1000x640")
    assert run.returncode == 0, run.stderr
    assert _settings_files(tmp_path) == []


def test_timeout_is_honoured_and_says_what_it_waited_for(demo, tmp_path):
    run, took = rephoto(tmp_path, "gui", demo, "--screenshot", tmp_path / "t.png", "--timeout", "0.05")
    assert run.returncode == 1, run.stderr
    assert "gave up after 0.05 s" in run.stderr
    assert not (tmp_path / "t.png").exists()


def test_a_failed_save_reports_the_real_cause(demo, tmp_path):
    out = tmp_path / "locked.png"
    out.write_bytes(b"locked")
    out.chmod(0o444)
    run, _ = rephoto(tmp_path, "gui", demo, "--screenshot", out, "--overwrite")
    assert run.returncode == 2
    assert "could not save the screenshot" in run.stderr and "read-only" in run.stderr
    assert "did not arrive" not in run.stderr
    assert out.read_bytes() == b"locked"


@pytest.mark.parametrize("target", ["session", "photo", "exists"])
def test_screenshot_never_writes_over_the_session_or_its_photos(demo, tmp_path, target):
    path = {"session": demo, "photo": tmp_path / "dogman_angle.png", "exists": tmp_path / "NOTICE.png"}[target]
    if target == "exists":
        path.write_bytes(b"mine")
    before = path.read_bytes()
    args = ["gui", demo, "--screenshot", path] + (["--overwrite"] if target != "exists" else [])
    run, _ = rephoto(tmp_path, *args)
    assert run.returncode == 2, run.stderr
    assert path.read_bytes() == before
    assert run.stderr.strip().count("\n") <= 1


def test_a_bad_size_exits_2_without_a_thread_abort(demo, tmp_path):
    run, _ = rephoto(tmp_path, "gui", demo, "--screenshot", tmp_path / "o.png", "--size", "big")
    assert run.returncode == 2
    assert "--size" in run.stderr and "QThread" not in run.stderr


def test_a_missing_session_is_named_even_without_a_display(tmp_path):
    run, _ = rephoto(tmp_path, "nosuch.rephoto.json", display=False)
    assert run.returncode == 2
    assert "no such session file" in run.stderr and "display" not in run.stderr


def test_ctrl_c_in_the_terminal_quits_the_app(demo, tmp_path):
    data_dir = tmp_path / "appdata-child"
    proc = subprocess.Popen([sys.executable, "-m", "app.launcher", str(demo)], cwd=ROOT,
                            env={**_env(tmp_path), "REPHOTO_DATA_DIR": str(data_dir)},
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_window(proc, data_dir)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    assert "interrupted" in err and "QThread" not in err and "Traceback" not in err


def test_recovery_file_is_not_in_a_doubled_folder(qapp, tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    from app.qt.gui import _recovery_path

    names = qapp.organizationName(), qapp.applicationName()
    qapp.setOrganizationName("Rephoto")  # as make_application names the real app
    qapp.setApplicationName("Rephoto")
    try:
        path = _recovery_path()
    finally:
        qapp.setOrganizationName(names[0])
        qapp.setApplicationName(names[1])
    assert path.startswith(str(tmp_path))
    assert f"Rephoto{os.sep}Rephoto" not in path
