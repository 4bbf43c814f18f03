#!/usr/bin/env bash
# Replay the issue-9 restructure on /work/arch from the current main.
#   run.sh            rehearse (no commits)
#   run.sh --commit   commit on branch arch in four commits
set -euo pipefail
R=$(cd "$(dirname "$0")" && pwd)
cd "${ARCH_TREE:-/work/arch}"  # a git worktree of this repo: reset to main here
COMMIT=${1:-}
git reset -q --hard main
git clean -fdq -e .venv -e .mypy_cache
commit() { if [ "$COMMIT" = "--commit" ]; then git add -A asapcore app tests scripts packaging docs README.md pyproject.toml setup.py .ci && git commit -q -m "$1" && git log --oneline -1; fi; }
python3 $R/restructure.py moves
commit "Restructure (1/4): git mv the core into sub-packages (mesh, solve, transforms, rendering, io, perspective, experiments) and app into model (Qt-free) and qt

Moves only; imports are rewritten in the next commit (this one does not import).
Mapping replayed by a script, issue 9."
python3 $R/restructure.py rewrite
python3 $R/fixups.py
.venv/bin/pip install -q --disable-pip-version-check -e '.[test]' >/dev/null 2>&1 || true
commit "Restructure (2/4): every import, dotted name and documented command follows its module; import-linter contracts for the layers

asapcore's public names stay (render, session and photo_io load their new modules lazily).
Contracts: core never imports Qt/app; app.model never imports Qt; app.launcher > app.qt >
app.model > asapcore; inside the core cli > experiments > evaluation > methods > perspective >
io > rendering > solve > transforms > mesh. No module left at an old path."
python3 $R/lint_setup.py config
.venv/bin/pip install -q --disable-pip-version-check -e '.[test]' >/dev/null 2>&1 || true
python3 $R/lint_setup.py fix
python3 $R/lint_setup.py mypy
commit "ruff and mypy in CI (README's test command and .ci/run), clean on the whole tree

ruff: E, F, W, I, B, UP at the code's width; fixes are ruff --fix (imports sorted, pyupgrade)
plus small hand fixes without behaviour change.  mypy: lenient (untyped bodies unchecked,
untyped libraries Any); modules that had errors when it was introduced are listed in
pyproject.toml as typing debt (ignore_errors) so the rest of the tree is checked from now on."
python3 $R/docs_setup.py
commit "docs/architecture: the new layout, its contracts, and the path of a drag from the mouse to the pixels"
.venv/bin/python $R/check_commands.py
.venv/bin/lint-imports --no-cache | tail -8
.venv/bin/ruff check . && .venv/bin/mypy
