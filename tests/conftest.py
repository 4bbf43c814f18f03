"""Test-wide set-up: property tests draw the same cases on every run.

The suite is README's test command and CI's gate, so a property test must not pass on one run and
fail on the next: the default hypothesis profile is derandomised (cases follow from the test's
own code).  Exploring new cases is the job of ``python -m asapcore.experiments.robustness`` and
``python -m asapcore.experiments.fuzz`` (10,000 cases each), or of ``pytest --hypothesis-profile=explore``;
what they find is kept here as named regression cases.
"""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

DEMO = Path(__file__).resolve().parents[1] / "resources" / "demo"

try:
    from hypothesis import HealthCheck, settings
except ImportError:  # the fuzz and property tests skip or fail on their own import
    pass
else:
    # nor may the machine's speed decide: no per-example deadline and no "too slow" health check
    # (both time the test; a loaded CI machine is 2-3x slower), for every property test, also
    # those whose own @settings do not say so
    settings.register_profile("default", derandomize=True, database=None, deadline=None,
                              suppress_health_check=[HealthCheck.too_slow])
    settings.register_profile("explore", derandomize=False)
    settings.load_profile("default")


@pytest.fixture()
def demo(tmp_path):
    """A copy of the demo session in a scratch folder (so outputs never land in the repo)."""
    for f in DEMO.iterdir():
        shutil.copy(f, tmp_path / f.name)
    return tmp_path / "demo.rephoto.json"
