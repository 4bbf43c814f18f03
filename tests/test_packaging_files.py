"""The desktop files in packaging/: consistent with each other and with the package, and valid."""
from __future__ import annotations

import configparser
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

import asapcore

PACKAGING = Path(__file__).resolve().parents[1] / "packaging"
APP_ID = "org.rephoto.Rephoto"
SIZES = (16, 22, 24, 32, 48, 64, 128, 256, 512)


def _desktop_entry():
    parser = configparser.ConfigParser(interpolation=None)
    parser.optionxform = str
    parser.read(PACKAGING / f"{APP_ID}.desktop")
    return parser["Desktop Entry"]


def test_desktop_entry_starts_rephoto_with_the_app_icon():
    entry = _desktop_entry()
    assert entry["Type"] == "Application" and entry["Icon"] == APP_ID
    assert entry["Exec"].split()[0] == "rephoto" and "Graphics" in entry["Categories"].split(";")
    code = ("from app.qt.gui import make_application; a = make_application(); "
            "print(a.desktopFileName(), a.applicationName())")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=PACKAGING.parent,
                         env={**os.environ, "QT_QPA_PLATFORM": "offscreen"}, timeout=300)
    # Wayland shells match the window to this entry by the desktop file name, X11 ones by the class
    assert run.stdout.split() == [APP_ID, entry["StartupWMClass"]], run.stderr
    mime = ET.parse(PACKAGING / f"{APP_ID}.mime.xml").getroot()
    types = [t.get("type") for t in mime.iter("{http://www.freedesktop.org/standards/shared-mime-info}mime-type")]
    assert entry["MimeType"].rstrip(";").split(";") == types


def test_metainfo_names_the_desktop_entry_and_the_current_version():
    root = ET.parse(PACKAGING / f"{APP_ID}.metainfo.xml").getroot()
    assert root.findtext("id") == APP_ID
    assert root.findtext("launchable") == f"{APP_ID}.desktop"
    assert root.findtext("provides/binary") == "rephoto"
    versions = [r.get("version") for r in root.iter("release")]
    assert versions[0] == asapcore.__version__, "add a <release> for the new version"


def test_icons_at_every_size_are_square_and_drawn():
    import numpy as np
    from PIL import Image

    for n in SIZES:
        img = Image.open(PACKAGING / "icons" / "hicolor" / f"{n}x{n}" / "apps" / f"{APP_ID}.png")
        assert img.size == (n, n)
        alpha = np.asarray(img.convert("RGBA"))[..., 3]
        assert 0.2 < (alpha > 0).mean() < 1.0  # a picture with a transparent margin, not a blank square


@pytest.mark.skipif(shutil.which("appstreamcli") is None,
                    reason="appstreamcli is not installed (apt install appstream)")
def test_metainfo_validates_with_appstreamcli():
    run = subprocess.run(["appstreamcli", "validate", "--no-net", str(PACKAGING / f"{APP_ID}.metainfo.xml")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout + run.stderr


@pytest.mark.skipif(shutil.which("desktop-file-validate") is None,
                    reason="desktop-file-validate is not installed (apt install desktop-file-utils)")
def test_desktop_entry_validates():
    run = subprocess.run(["desktop-file-validate", str(PACKAGING / f"{APP_ID}.desktop")],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0 and not run.stdout.strip(), run.stdout + run.stderr
