"""What ``pip install .`` gives a user: the wheel's contents, an install run from another folder, the version."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import asapcore

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    """The wheel pip builds from the source tree (build isolation, as for a user's ``pip install .``)."""
    out = tmp_path_factory.mktemp("wheel")
    had_build = (ROOT / "build").exists()
    run = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "--disable-pip-version-check",
                          "-w", str(out), str(ROOT)], capture_output=True, text=True, timeout=300)
    if run.returncode != 0:
        pytest.fail(f"pip wheel failed:\n{run.stdout}\n{run.stderr}")
    if not had_build:
        assert not (ROOT / "build").exists(), "building the wheel left build/ in the source tree"
    (path,) = out.glob("rephoto-*.whl")
    return path


@pytest.mark.slow
def test_the_wheel_carries_every_icon_and_the_demo(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    shipped = {f"rephoto_app/{p.relative_to(ROOT).as_posix()}" for p in (ROOT / "resources").rglob("*") if p.is_file()}
    assert shipped - names == set()  # every file of resources/, wherever it sits
    from app import assets

    for icon in assets.ICONS:
        assert f"rephoto_app/resources/icons/{icon}.svg" in names
    for f in assets.DEMO_FILES:
        assert f"rephoto_app/resources/demo/{f}" in names
    # the GUI ships under a name that cannot collide with another project's top-level "app"
    assert not any(n.startswith("app/") for n in names)
    assert "rephoto_app/launcher.py" in names and "asapcore/cli/__init__.py" in names and "asapcore/cli/writing.py" in names
    entry = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    assert "rephoto = rephoto_app.launcher:main" in zipfile.ZipFile(wheel).read(entry).decode()


@pytest.mark.slow
@pytest.mark.gui
def test_an_install_run_from_another_folder_finds_its_resources_and_passes_its_selftest(wheel, tmp_path):
    site = tmp_path / "site"
    run = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--disable-pip-version-check",
                          "--target", str(site), str(wheel)], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # the installed copy first on the path; this venv's own packages (PySide6, numpy, ...) after it
    env = {**os.environ, "PYTHONPATH": str(site), "QT_QPA_PLATFORM": "offscreen",
           "XDG_CONFIG_HOME": str(tmp_path / "config"), "XDG_DATA_HOME": str(tmp_path / "data")}
    env.pop("REPHOTO_RESOURCES", None)
    probe = subprocess.run([sys.executable, "-c", "import rephoto_app.assets as a; print(a.__file__); "
                            "print(a.root()); print(a.missing())"],
                           capture_output=True, text=True, cwd=elsewhere, env=env, timeout=300)
    assert probe.returncode == 0, probe.stderr
    module, root, missing = probe.stdout.splitlines()
    assert Path(module).is_relative_to(site) and Path(root) == site / "rephoto_app" / "resources"
    assert missing == "[]"
    selftest = subprocess.run([sys.executable, "-m", "rephoto_app.launcher", "--selftest"], capture_output=True,
                              text=True, cwd=elsewhere, env=env, timeout=300)
    assert selftest.returncode == 0, selftest.stdout + selftest.stderr
    assert f"resources: {site / 'rephoto_app' / 'resources'}" in selftest.stdout
    assert "ok    demo session:" in selftest.stdout and "ok    export:" in selftest.stdout


def _rephoto(*args):
    return subprocess.run([sys.executable, "-m", "app.launcher", *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=300, env={**os.environ, "QT_QPA_PLATFORM": "offscreen"})


def test_version_is_the_package_version():
    from importlib.metadata import version

    run = _rephoto("--version")
    assert run.returncode == 0
    assert run.stdout.strip() == f"rephoto {asapcore.__version__}"
    assert version("rephoto") == asapcore.__version__  # one source: pyproject reads asapcore.__version__


def test_top_level_help_lists_gui_and_selftest():
    run = _rephoto("--help")
    assert run.returncode == 0
    lines = run.stdout.splitlines()
    assert any(line.split()[:1] == ["gui"] for line in lines)
    assert "--selftest" in run.stdout and "--version" in run.stdout
