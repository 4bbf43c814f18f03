"""Fuzzing: hypothesis-drawn session files (valid, near-valid, hostile, the demo mutated).

Each case is loaded, solved and saved by a worker child process capped at 2 GiB of address
space (asapcore.experiments.fuzz.Runner); a sample also goes through ``rephoto info`` in a capped child.
Only the documented errors may come out, each in one line; no case may hang, kill the worker,
write to stderr or change a photo.  ``python -m asapcore.experiments.fuzz --cases 10000`` runs the long
version and prints the counts.
"""
from __future__ import annotations

import json

import pytest

pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings  # noqa: E402

from asapcore.experiments import fuzz  # noqa: E402

CASES = 200
CLI_CASES = 8


#: a case slower than this is a hang: generous, since a loaded CI machine is 2-3x slower than
#: this one and the first case also starts the worker (numpy, scipy, OpenCV)
SLOW_S = 180.0


@pytest.fixture(scope="module")
def sandbox(tmp_path_factory):
    return fuzz.make_sandbox(tmp_path_factory.mktemp("fuzz"))


@pytest.fixture(scope="module")
def runner(sandbox):
    r = fuzz.Runner(sandbox, hang_s=SLOW_S)
    yield r
    r.stop()


def _check(result, family, text):
    detail = f"{family} case gave {result}\n{text[:600]}"
    assert result["outcome"] in ("ok", "documented"), detail
    assert not result.get("stderr"), detail
    if result["outcome"] == "documented":
        assert result["type"] in fuzz.DOCUMENTED and "\n" not in result["message"], detail


@settings(max_examples=CASES, database=None, deadline=None, phases=[Phase.generate],
          suppress_health_check=list(HealthCheck))
@given(case=fuzz.session_cases())
def test_fuzzed_sessions_give_only_documented_errors(runner, case):
    family, text = case
    _check(runner.run(text), family, text)


@settings(max_examples=CLI_CASES, database=None, deadline=None, phases=[Phase.generate],
          suppress_health_check=list(HealthCheck))
@given(case=fuzz.session_cases())
def test_fuzzed_sessions_through_the_cli(sandbox, case):
    family, text = case
    result = fuzz.run_cli(sandbox, text, timeout=SLOW_S)
    assert result["outcome"] in ("ok", "documented"), f"{family}: {result}\n{text[:600]}"


@pytest.mark.parametrize("photo", fuzz.HOSTILE_PHOTOS)
@pytest.mark.parametrize("role", ["reference", "moving"])
def test_hostile_photos_one_line_each(runner, sandbox, role, photo):
    data = json.loads((sandbox / "demo.rephoto.json").read_text())
    data[role] = {"path": photo}
    text = json.dumps(data)
    _check(runner.run(text), "photo", text)
    if role == "reference" and not photo.startswith("bomb"):
        return  # the CLI reads the reference as it reads the moving photo: once is enough
    cli = fuzz.run_cli(sandbox, text, timeout=SLOW_S)
    if photo == "bomb14k.png":
        # under the pixel limit: its header is all 'info' reads, so it may be used
        assert cli["outcome"] in ("ok", "documented"), cli
    else:
        assert cli["outcome"] == "documented", cli
        assert photo in cli["message"] or role in cli["message"], cli


def test_the_runner_sees_a_runaway_allocation(runner):
    """The harness itself can fail: a case that really allocates 3 GB kills nothing but is caught."""
    import subprocess
    import sys

    code = "import numpy as np; np.ones(3 << 30, dtype=np.uint8)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300,
                          preexec_fn=fuzz._cap_memory)
    assert done.returncode != 0 and "MemoryError" in done.stderr


def test_the_runner_reports_a_hang_and_a_crash(sandbox):
    """A worker that never answers is a hang; one that dies is a crash: the harness can tell."""
    r = fuzz.Runner(sandbox, hang_s=2, command=["sleep", "30"])
    try:
        assert r.run("{}")["outcome"] == "hang"
    finally:
        r.stop()
    r = fuzz.Runner(sandbox, hang_s=10, command=["true"])
    try:
        assert r.run("{}")["outcome"] == "crash"
    finally:
        r.stop()
