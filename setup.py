"""The package layout ``pyproject.toml`` cannot say; everything else is there.

- The GUI lives in the repository's ``app/`` folder but installs as ``rephoto_app``: a top-level
  package called ``app`` in site-packages would collide with any other project's ``app`` (a common
  name for a project's own code) and shadow it or be overwritten by it.
- The repository's top-level ``resources/`` folder (icons, the demo session and its licence notice)
  stays the one source; the wheel carries it inside the GUI package as ``rephoto_app/resources``,
  where ``app/assets.py`` finds it with :mod:`importlib.resources`.
- ``pip install .`` builds in the source tree; the build folder goes to a temporary folder instead,
  so the tree is left as it was.
"""
import atexit
import os
import shutil
import tempfile
from pathlib import Path

from setuptools import find_packages, setup
from setuptools.command.build import build
from setuptools.command.egg_info import egg_info

APP = "rephoto_app"
_scratch: list[str] = []


def _scratch_dir() -> str:
    if not _scratch:
        _scratch.append(tempfile.mkdtemp(prefix="rephoto-build-"))
        atexit.register(shutil.rmtree, _scratch[0], True)
    return _scratch[0]


class _BuildOutOfTree(build):
    def initialize_options(self):
        super().initialize_options()
        self.build_base = _scratch_dir()


class _EggInfoOutOfTree(egg_info):
    def initialize_options(self):
        super().initialize_options()
        self.egg_base = _scratch_dir()


# every folder of resources/ is named as a (data-only) package, so that setuptools ships all its files
_DATA = [".".join((APP, *Path(folder).parts)) for folder, _, _ in os.walk("resources")
         if "__pycache__" not in folder]

setup(
    packages=(find_packages(include=["asapcore", "asapcore.*"])
              + [APP] + [f"{APP}.{p}" for p in find_packages("app")] + _DATA),
    package_dir={APP: "app", f"{APP}.resources": "resources"},
    package_data={name: ["*"] for name in _DATA},
    cmdclass={"build": _BuildOutOfTree, "egg_info": _EggInfoOutOfTree},
)
