"""``rephoto --selftest`` and the resources it checks, through the command line a packager runs."""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from app import assets

ROOT = Path(__file__).resolve().parents[2]


def _selftest(tmp_path, **env_extra):
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen", "XDG_CONFIG_HOME": str(tmp_path / "config"),
           "XDG_DATA_HOME": str(tmp_path / "data"), **env_extra}
    return subprocess.run([sys.executable, "-m", "app.launcher", "--selftest"], capture_output=True, text=True,
                          cwd=ROOT, env=env, timeout=300)


def _resources_without(tmp_path, *relative):
    copy = tmp_path / "resources"
    shutil.copytree(ROOT / "resources", copy)
    for r in relative:
        (copy / r).unlink()
    return copy


@pytest.mark.gui
def test_the_window_asks_only_for_icons_the_helper_finds(qtbot, settings, monkeypatch):
    from PySide6.QtGui import QIcon

    from app.qt import actions
    from app.qt.main_window import MainWindow

    asked = []
    real = assets.icon_path
    # every icon of the window comes through the declared actions' helper (app/qt/actions.py)
    monkeypatch.setattr(actions, "icon_path", lambda name: asked.append(name) or real(name))
    win = MainWindow(settings=settings)
    qtbot.addWidget(win)
    try:
        assert set(asked) >= {"app", "undo", "line_tool"}  # the recording saw the window being built
        assert set(asked) <= set(assets.ICONS), "add the new icon to assets.ICONS so --selftest checks it"
        for name in set(asked):
            path = real(name)
            assert path is not None, f"{name}.svg not found in {assets.root() / 'icons'}"
            assert not QIcon(str(path)).pixmap(24, 24).isNull()
        assert assets.missing() == []
        assert not win.windowIcon().isNull()
        assert win.act_demo.isEnabled()
    finally:
        win.close()
        win.shutdown()


def test_the_resource_lookup_can_be_pointed_elsewhere(tmp_path, monkeypatch):
    folder = _resources_without(tmp_path, "icons/undo.svg")
    monkeypatch.setenv(assets.ENV_VAR, str(folder))
    assert assets.root() == folder
    assert assets.icon_path("undo") is None and assets.icon_path("redo") == folder / "icons" / "redo.svg"
    assert assets.missing() == ["icons/undo.svg"]


@pytest.mark.gui
@pytest.mark.slow
def test_selftest_passes_and_names_each_check(tmp_path):
    run = _selftest(tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    for check in ("Qt platform", "icons", "demo session", "export"):
        assert f"ok    {check}:" in run.stdout
    assert "16 icons" in run.stdout and "24 line pairs" in run.stdout
    assert "self-test passed" in run.stdout
    # the user's settings, recovery folder and locks are not touched
    assert not (tmp_path / "config").exists() and not (tmp_path / "data").exists()


@pytest.mark.gui
@pytest.mark.slow
def test_selftest_fails_naming_a_missing_icon(tmp_path):
    run = _selftest(tmp_path, REPHOTO_RESOURCES=str(_resources_without(tmp_path, "icons/undo.svg")))
    assert run.returncode == 1
    assert "FAIL  icons:" in run.stdout and "undo.svg" in run.stdout
    assert "ok    demo session:" in run.stdout and "ok    export:" in run.stdout  # the others still ran
    assert "self-test FAILED: icons" in run.stdout


@pytest.mark.gui
@pytest.mark.slow
def test_selftest_fails_naming_a_missing_demo_photo(tmp_path):
    run = _selftest(tmp_path, REPHOTO_RESOURCES=str(_resources_without(tmp_path, "demo/dogman_angle.png")))
    assert run.returncode == 1
    assert "FAIL  demo session:" in run.stdout and "dogman_angle.png" in run.stdout
    assert "FAIL  export: not tried" in run.stdout
    assert "ok    icons:" in run.stdout


@pytest.mark.gui
def test_selftest_fails_clearly_without_the_qt_platform_plugin(tmp_path):
    run = _selftest(tmp_path, QT_QPA_PLATFORM="nosuchplatform")
    assert run.returncode == 1  # not Qt's abort (134)
    assert "Qt platform plugin 'nosuchplatform' is missing" in run.stdout
    assert "nothing else was checked" in run.stdout


def test_gui_selftest_is_the_same_selftest(tmp_path):
    env = {**os.environ, "QT_QPA_PLATFORM": "nosuchplatform", "XDG_CONFIG_HOME": str(tmp_path / "config")}
    run = subprocess.run([sys.executable, "-m", "app.launcher", "gui", "--selftest"], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=300)
    assert run.returncode == 1
    assert "self-test" in run.stdout and "Qt platform plugin 'nosuchplatform' is missing" in run.stdout


def test_selftest_after_a_session_argument_is_the_same_selftest(tmp_path):
    env = {**os.environ, "QT_QPA_PLATFORM": "nosuchplatform", "XDG_CONFIG_HOME": str(tmp_path / "config")}
    run = subprocess.run([sys.executable, "-m", "app.launcher", str(assets.demo_session()), "--selftest"],
                         capture_output=True, text=True, cwd=ROOT, env=env, timeout=300)
    assert run.returncode == 1
    assert "Qt platform plugin 'nosuchplatform' is missing" in run.stdout
