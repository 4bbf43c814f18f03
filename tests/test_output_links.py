"""Issue 12, defect 5: no command writes over the session or its photos, whatever name reaches them.

The guard itself is :mod:`asapcore.io.outputs` (issue 7); these tests hold every writing command
of the CLI to it through symlinks and hard links, with sha256 of the originals before and after.
"""
from __future__ import annotations

import hashlib
import io
import os
import shutil
from pathlib import Path

import pytest

pytest.importorskip("asapcore.io.outputs", reason="the output guard of issue 7 is not merged yet")

from asapcore import cli  # noqa: E402

DEMO = Path(__file__).resolve().parents[1] / "resources" / "demo"


@pytest.fixture
def job(tmp_path):
    for f in DEMO.iterdir():
        shutil.copy(f, tmp_path / f.name)
    return tmp_path


def digests(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in folder.iterdir() if p.is_file()
            and not p.is_symlink()}


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    return cli.main([str(a) for a in argv], out, err), err.getvalue()


CASES = [
    # (command, output name, what it reaches, how)
    ("warp", "link.png", "demo.rephoto.json", "symlink"),
    ("composite", "link.png", "demo.rephoto.json", "symlink"),
    ("warp", "link.png", "dogman_angle.png", "symlink"),
    ("warp", "hard.png", "dogman_front.png", "hardlink"),
    ("export-mesh", "demo.rephoto.json", "demo.rephoto.json", "itself"),
    ("export-mesh", "link.json", "demo.rephoto.json", "symlink"),
    ("export-mesh", "hard.json", "demo.rephoto.json", "hardlink"),
]


@pytest.mark.parametrize("command, name, target, how", CASES, ids=[f"{c[0]}-{c[3]}-{c[2]}" for c in CASES])
def test_no_command_writes_over_the_session_or_its_photos(job, command, name, target, how):
    out = job / name
    if how == "symlink":
        os.symlink(job / target, out)
    elif how == "hardlink":
        os.link(job / target, out)
    before = digests(job)
    code, err = run(command, job / "demo.rephoto.json", "-o", out, "--overwrite")
    assert code == 2, err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert digests(job) == before  # byte-identical, the link's target included
    assert not [p for p in job.iterdir() if p.name.endswith(".tmp")]
