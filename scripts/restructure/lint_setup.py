#!/usr/bin/env python3
"""ruff and mypy for the tree (run from the repository root after restructure.py and fixups.py).

    python lint_setup.py config   # pyproject config, test extras, README/.ci/run commands
    python lint_setup.py fix      # hand fixes, then ruff --fix (no behaviour change)
    python lint_setup.py mypy     # run mypy; modules still failing get ignore_errors (listed)
"""
from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

VENV = Path(".venv/bin")

RUFF = '''
[tool.ruff]
# the code's own width: lines run to about 160 characters (docstring tables, long numpy expressions)
line-length = 160
target-version = "py311"
extend-exclude = ["build", "dist"]

[tool.ruff.lint]
select = ["E", "F", "W", "I", "B", "UP"]
ignore = [
    # zip(strict=True) would raise where lengths differ; they are equal by construction, and adding
    # it is a behaviour change this step does not make
    "B905",
    # the paper's notation: I (identity), l, O are names in the equations the code follows
    "E741",
]

[tool.ruff.lint.per-file-ignores]
# test helpers take read-only array defaults, loop closures are called in their iteration,
# terse numeric set-ups share a line; one test checks only that any error is raised
"tests/**" = ["B008", "B017", "B023", "E702"]
# the timed closures are called inside the loop iteration that binds them
"asapcore/experiments/bench*.py" = ["B023"]
# a one-off regeneration script kept in its terse form
"scripts/make_demo_session.py" = ["E401", "E702"]

[tool.ruff.lint.flake8-bugbear]
extend-immutable-calls = ["asapcore.rendering.framing.Framing"]

[tool.ruff.lint.isort]
known-first-party = ["asapcore", "app"]

[tool.mypy]
# lenient but real: the whole tree, untyped functions' bodies not checked, untyped libraries
# (cv2, tifffile, cholespy, hypothesis strategies) taken as Any
files = ["asapcore", "app", "tests", "scripts", "packaging", "setup.py"]
python_version = "3.11"
ignore_missing_imports = true
explicit_package_bases = true
exclude = ['^\\.venv/', '^build/']
# Optional narrowing the code does by construction; tests and benches replace methods on purpose
disable_error_code = ["union-attr", "method-assign", "annotation-unchecked"]
'''


def edit(path, old, new, count=1):
    p = Path(path)
    text = p.read_text()
    n = text.count(old)
    if n != count:
        print(f"lint_setup: WARNING {path}: expected {count} of {old[:60]!r}, found {n}", file=sys.stderr)
        return
    p.write_text(text.replace(old, new))


def config():
    p = Path("pyproject.toml")
    text = p.read_text()
    if "[tool.ruff]" not in text:
        i = text.index("[tool.importlinter]")
        text = text[:i] + RUFF.lstrip() + "\n" + text[i:]
    text = re.sub(r'(test = \[[^\]]*"hypothesis>=[^"]*")\]', r'\1, "ruff>=0.5", "mypy>=1.10"]', text, count=1)
    p.write_text(text)
    edit("README.md", "./scripts/setup.sh && .venv/bin/python -m pytest\n",
         "./scripts/setup.sh && .venv/bin/ruff check . && .venv/bin/mypy && .venv/bin/python -m pytest\n")
    edit("README.md", "the test suite, offscreen; CI runs exactly this",
         "the linter (ruff), the type checker (mypy) and the test suite, offscreen; CI runs exactly this")
    edit(".ci/run", "./scripts/setup.sh && .venv/bin/python -m pytest\n",
         "./scripts/setup.sh && .venv/bin/ruff check . && .venv/bin/mypy && .venv/bin/python -m pytest\n")


def fix():
    # a loop variable reused the name of a closure defined above it (F811): a name of its own
    edit("asapcore/evaluation/cases.py",
         "        ok = (q[:, 2] > 0) & _inside(q[:, :2] / np.where(q[:, 2:3] > 0, q[:, 2:3], 1), size2, 0.0)\n"
         "        src.append(cand[ok])\n",
         "        keep = (q[:, 2] > 0) & _inside(q[:, :2] / np.where(q[:, 2:3] > 0, q[:, 2:3], 1), size2, 0.0)\n"
         "        src.append(cand[keep])\n")
    # unused locals (F841) whose right side has no effect
    edit("asapcore/solve/kkt.py", "    m = C.shape[0]\n", "")
    edit("tests/test_solver.py", "        samples = img[:: max(1, len(img) // 10)]\n", "")
    # a runtime alias ruff will not rewrite itself (UP007); `|` of classes works from 3.10
    edit("asapcore/solve/constraints.py", "Constraint = Union[LinePair, PointPair]", "Constraint = LinePair | PointPair")
    # (ruff's F401 then drops the unused `Union` import)
    edit("asapcore/methods/transform.py",
         "def _lattice_error(fn, warp: Warp, singular=np.zeros((0, 2)), radius: float = 0.0) -> tuple[float, float]:\n",
         "def _lattice_error(fn, warp: Warp, singular=np.zeros((0, 2)), radius: float = 0.0) -> tuple[float, float]:  # noqa: B008 (read only)\n")
    subprocess.run([VENV / "ruff", "check", "--fix", "-q", "."])
    # renames of unused loop variables to _name, Union -> |, unused tuple targets: safe here, checked by tests
    subprocess.run([VENV / "ruff", "check", "--fix", "--unsafe-fixes", "-q", "--select", "B007,UP007,F841", "."])
    r = subprocess.run([VENV / "ruff", "check", "--statistics", "."], capture_output=True, text=True)
    print("ruff after fixes:\n" + r.stdout + r.stderr)


def mypy():
    r = subprocess.run([VENV / "mypy"], capture_output=True, text=True)
    print(r.stdout.splitlines()[-1] if r.stdout else r.stderr)
    files = sorted({line.split(":")[0] for line in r.stdout.splitlines() if ": error:" in line})
    mods = []
    for f in files:
        parts = list(Path(f).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods.append(".".join(parts))
    p = Path("pyproject.toml")
    text = p.read_text()
    text = re.sub(r"\n# typing debt.*?\n(?=\n\[|\Z)", "\n", text, flags=re.S)
    if mods:
        block = ("\n# typing debt: modules with mypy errors when the checker was introduced (issue 9);\n"
                 "# take a module off this list by fixing its errors\n"
                 "[[tool.mypy.overrides]]\n"
                 "module = [\n" + "".join(f'    "{m}",\n' for m in mods) + "]\n"
                 "ignore_errors = true\n")
        i = text.index("[tool.importlinter]")
        text = text[:i] + block.lstrip("\n") + "\n" + text[i:]
    p.write_text(text)
    print(f"{len(mods)} modules on the typing-debt list")
    r = subprocess.run([VENV / "mypy"], capture_output=True, text=True)
    print(r.stdout[-2000:])


if __name__ == "__main__":
    {"config": config, "fix": fix, "mypy": mypy}[sys.argv[1]]()
