"""Where the app's icons and demo session are, installed or not.  No Qt here.

The repository keeps them in the top-level ``resources/`` folder.  A wheel carries that folder
inside this package as ``<package>/resources`` (``setup.py`` maps it there), and the PyInstaller
bundle puts it at the same place, so :func:`importlib.resources.files` finds it in both.  A source
checkout without an install has no such sub-folder: the folder beside the package is used instead.

``REPHOTO_RESOURCES`` names another folder to use; ``rephoto --selftest`` and its tests use it to
check what a broken install would look like.
"""
from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

__all__ = ["ENV_VAR", "ICONS", "DEMO_FILES", "root", "icon_path", "demo_session", "missing"]

ENV_VAR = "REPHOTO_RESOURCES"

#: every icon the app asks for (a test checks that the window asks for no other)
ICONS = ("app", "new", "open", "save", "export", "undo", "redo", "delete", "fit", "one_to_one",
         "link", "mesh", "residuals", "overlay", "line_tool", "point_tool")

#: the demo session, its two photos and their licence notice; the perspective demo and its photo
DEMO_FILES = ("demo.rephoto.json", "dogman_front.png", "dogman_angle.png", "NOTICE.md",
              "dogman-perspective.rephoto.json", "dogman_leaning.png")


def root() -> Path:
    """The resources folder in use (it may lack files: see :func:`missing`)."""
    override = os.environ.get(ENV_VAR)
    if override:
        return Path(override)
    packaged = resources.files(__package__) / "resources"
    if packaged.is_dir():
        # installed packages are plain folders on disk; Qt needs real file names
        return Path(str(packaged))
    return Path(__file__).resolve().parent.parent / "resources"


def icon_path(name: str) -> Path | None:
    """The SVG of icon ``name``, or None when it is not installed."""
    p = root() / "icons" / f"{name}.svg"
    return p if p.is_file() else None


def demo_session() -> Path:
    """The demo session file (check ``.exists()``: an install may lack it)."""
    return root() / "demo" / "demo.rephoto.json"


def missing() -> list[str]:
    """Resource files the app needs that are not there, as paths relative to :func:`root`."""
    base = root()
    wanted = [f"icons/{n}.svg" for n in ICONS] + [f"demo/{n}" for n in DEMO_FILES]
    return [w for w in wanted if not (base / w).is_file()]
