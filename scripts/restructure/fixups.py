#!/usr/bin/env python3
"""Hand fixes after restructure.py (run from the repository root).  Each edit must apply once."""
from __future__ import annotations

import json
import re
import sys
from pathlib import Path

FAILED = []


def edit(path: str, old: str, new: str, count: int = 1, regex: bool = False):
    p = Path(path)
    text = p.read_text()
    if regex:
        n = len(re.findall(old, text))
        new_text = re.sub(old, new, text)
    else:
        n = text.count(old)
        new_text = text.replace(old, new)
    if n != count:
        FAILED.append(f"{path}: expected {count} of {old[:60]!r}, found {n}")
        return
    p.write_text(new_text)


# the public lazy names follow their modules (README: `asapcore.render(...)`, `from asapcore import session`)
MAPPING = json.loads(Path(__file__).with_name("last_mapping.json").read_text())
init = Path("asapcore/__init__.py").read_text()
m = re.search(r"^_LAZY = \(([^)]*)\)(.*)$", init, flags=re.M)
if m is None:
    FAILED.append("asapcore/__init__.py: no _LAZY tuple")
else:
    names = re.findall(r'"([\w]+)"', m.group(1))
    where = {n: "." + MAPPING.get(f"asapcore.{n}", f"asapcore.{n}").removeprefix("asapcore.") for n in names}
    body = ", ".join(f'"{n}": "{w}"' for n, w in where.items())
    comment = m.group(2).strip()
    line = (f"{comment}\n" if comment else "") + f"_LAZY = {{{body}}}"
    Path("asapcore/__init__.py").write_text(init[:m.start()] + line + init[m.end():])
edit("asapcore/__init__.py",
     'return importlib.import_module(f".{name}", __name__)',
     'return importlib.import_module(_LAZY[name], __name__)')

# the Qt-free check imports every core module, now in sub-packages; the contracts are more than two
edit("tests/test_layers.py",
     'modules = sorted(p.stem for p in (ROOT / "asapcore").glob("*.py") if p.stem != "__main__")',
     'modules = sorted(".".join(p.relative_to(ROOT / "asapcore").with_suffix("").parts).removesuffix(".__init__")\n'
     '                     for p in (ROOT / "asapcore").rglob("*.py") if p.stem != "__main__")')
edit("tests/test_layers.py", '"2 kept, 0 broken" in out.stdout', '" kept, 0 broken" in out.stdout')

CONTRACTS = '''[tool.importlinter]
root_packages = ["asapcore", "app"]
include_external_packages = true

[[tool.importlinter.contracts]]
name = "The numeric core never imports Qt or the app"
type = "forbidden"
source_modules = ["asapcore"]
forbidden_modules = ["PySide6", "shiboken6", "PyQt5", "PyQt6", "qtpy", "app"]
allow_indirect_imports = false

[[tool.importlinter.contracts]]
name = "The app's model never imports Qt"
type = "forbidden"
source_modules = ["app.model.model"]
forbidden_modules = ["PySide6", "shiboken6", "PyQt5", "PyQt6", "qtpy", "app.qt", "app.launcher"]
allow_indirect_imports = false

[[tool.importlinter.contracts]]
name = "Layers of the program: launcher > Qt face > Qt-free model > core"
type = "layers"
layers = ["app.launcher", "app.qt", "app.model.model", "asapcore"]

[[tool.importlinter.contracts]]
name = "Layers of the core"
type = "layers"
containers = ["asapcore"]
layers = [
    "cli",
    "bench",
    "experiments",
    "evaluation",
    "(methods)",
    "perspective",
    "io",
    "rendering",
    "solve",
    "transforms",
    "mesh",
]
# limits holds the guard values of every layer; it names io's error types lazily, to raise them
ignore_imports = [
    "asapcore.limits -> asapcore.io.session",
    "asapcore.limits -> asapcore.io.photos",
    # a session file may name any registered method; the session checks the name against the registry
    "asapcore.io.session -> asapcore.methods",
]
'''
p = Path("pyproject.toml")
text = p.read_text()
i = text.index("[tool.importlinter]")
# the import-linter block runs to the end of the file or to the next non-importlinter table
m = re.search(r"^\[(?!tool\.importlinter|\[tool\.importlinter)", text[i + 1:], flags=re.M)
j = len(text) if m is None else i + 1 + m.start()
p.write_text(text[:i] + CONTRACTS + ("\n" + text[j:] if j < len(text) else ""))

# `python -m asapcore.bench.solver` stays the benchmark command (the brief names it): a package with a __main__
Path("asapcore/bench/__main__.py").write_text(
    '"""``python -m asapcore.bench.solver``: the solver benchmark, and the renderer\'s unless ``--no-render``."""\n'
    "from .solver import main\n\n"
    'if __name__ == "__main__":\n'
    "    raise SystemExit(main())\n")
for doc in ["README.md", *map(str, Path("docs").glob("*.md")), *map(str, Path("tests").rglob("*.py")),
            *map(str, Path("asapcore").rglob("*.py"))]:
    t = Path(doc).read_text()
    if "python -m asapcore.bench.solver.solver" in t:
        Path(doc).write_text(t.replace("python -m asapcore.bench.solver.solver", "python -m asapcore.bench.solver"))

if FAILED:
    print("fixups FAILED:\n  " + "\n  ".join(FAILED), file=sys.stderr)
    sys.exit(1)
print("fixups: done")
