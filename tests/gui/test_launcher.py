"""The ``rephoto`` command: which arguments open the window, the screenshot mode, the bench."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import moving_point

from app import launcher
from app.model import core, edits
from app.qt.main_window import demo_session_path
from asapcore import LinePair

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("argv, gui", [
    ([], True), (["gui"], True), (["gui", "x.rephoto.json", "--screenshot", "o.png"], True),
    (["some.rephoto.json"], True), (["warp", "a", "b"], False), (["info", "s.json"], False), (["--help"], False),
])
def test_which_arguments_open_the_window(argv, gui):
    assert launcher.wants_gui(argv) is gui


def test_core_sub_commands_go_to_the_cli_without_qt(monkeypatch):
    code = ("import sys; from app import launcher; import asapcore.cli as cli; "
            "cli.main = lambda argv: print('cli', argv) or 0; "
            "rc = launcher.main(['info', 'x']); "
            "print('qt' if any(m.startswith('PySide6') for m in sys.modules) else 'no-qt'); sys.exit(rc)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "cli ['info', 'x']" in out.stdout and "no-qt" in out.stdout


def _session_file(photos, tmp_path):
    pairs = [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
             for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]
    path = tmp_path / "shot.rephoto.json"
    core.save_session(edits.put_pair(edits.put_pair(edits.put_pair(core.Session.new(*photos), pairs[0]), pairs[1]), pairs[2]), path)
    return path


@pytest.mark.gui
def test_screenshot_mode_waits_for_the_first_render_and_quits(photos, tmp_path):
    session = _session_file(photos, tmp_path)
    out = tmp_path / "window.png"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", XDG_CONFIG_HOME=str(tmp_path / "config"),
               XDG_DATA_HOME=str(tmp_path / "data"))
    run = subprocess.run([sys.executable, "-m", "app.launcher", "gui", str(session), "--screenshot", str(out),
                          "--size", "1000x640"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert run.returncode == 0, run.stderr
    from PIL import Image

    img = Image.open(out)
    assert img.size == (1000, 640)
    import numpy as np

    assert np.unique(np.asarray(img.convert("L"))).size > 50  # a real picture, not a blank window


@pytest.mark.gui
def test_opening_a_session_keeps_the_window_open(tmp_path):
    """`rephoto SESSION` (the README's main command) opens and stays open until closed."""
    import time

    from gui_helpers import wait_for_window

    data_dir = tmp_path / "appdata-child"
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", XDG_CONFIG_HOME=str(tmp_path / "config"),
               XDG_DATA_HOME=str(tmp_path / "data"), REPHOTO_DATA_DIR=str(data_dir))
    demo = ROOT / "resources" / "demo" / "demo.rephoto.json"
    proc = subprocess.Popen([sys.executable, "-m", "app.launcher", str(demo)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        wait_for_window(proc, data_dir)  # the session is open in its window (a fixed sleep may end before)
        time.sleep(3)  # and it stays open: a window that quits by itself would be gone by now
        assert proc.poll() is None, f"the app quit by itself: {proc.communicate()[1]}"
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.mark.gui
def test_screenshot_mode_with_a_broken_session_says_why_and_exits_2(tmp_path):
    broken = tmp_path / "broken.rephoto.json"
    broken.write_text('{"format": "rephoto-session", "version": 1, "lines": [')
    env = dict(os.environ, QT_QPA_PLATFORM="offscreen", XDG_CONFIG_HOME=str(tmp_path / "config"),
               XDG_DATA_HOME=str(tmp_path / "data"))
    run = subprocess.run([sys.executable, "-m", "app.launcher", "gui", str(broken), "--screenshot",
                          str(tmp_path / "o.png")], capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert run.returncode == 2
    assert "not valid JSON" in run.stderr
    assert not (tmp_path / "o.png").exists()


@pytest.mark.gui
def test_bench_runs_and_reports(photos, tmp_path, qapp):
    from app.qt import bench

    figures = bench.run(str(_session_file(photos, tmp_path)), moves=40, interval_ms=8, app=qapp)
    assert figures["moves"] == 40
    assert figures["latency_median_ms"] > 0 and figures["gui_block_max_ms"] >= 0
    assert figures["results_shown"] >= 1
    assert figures["errors"] == []


@pytest.mark.gui
def test_the_demo_session_opens(qtbot, window):
    if not demo_session_path().exists():
        pytest.skip(f"the demo session is not at {demo_session_path()}")
    window.welcome.demo_button.click()
    from gui_helpers import SLOW_MS, wait_for_state

    wait_for_state(qtbot, window, timeout=SLOW_MS)
    assert len(window.model.session.line_pairs) > 3
    assert window.model.good_result.max_residual < 1.0
    assert window.model.path is None and not window.model.dirty  # Save will ask where: the demo stays as shipped
