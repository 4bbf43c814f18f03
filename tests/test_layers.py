"""The core never imports Qt: checked by import-linter's contracts and by a clean interpreter."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_importing_the_whole_core_loads_no_qt():
    modules = sorted(".".join(p.relative_to(ROOT / "asapcore").with_suffix("").parts).removesuffix(".__init__")
                     for p in (ROOT / "asapcore").rglob("*.py") if p.stem != "__main__")
    code = (
        "import importlib, sys\n"
        f"for m in {modules!r}:\n"
        "    importlib.import_module('asapcore.' + m)\n"
        "bad = [m for m in sys.modules if m.split('.')[0] in ('PySide6', 'shiboken6', 'PyQt5', 'PyQt6', 'app')]\n"
        "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"asapcore imported {out.stdout.strip()}"


def test_import_linter_contracts_hold():
    """Run through this interpreter (not whatever ``lint-imports`` PATH finds); never skipped."""
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", code, "--no-cache"], cwd=ROOT, capture_output=True, text=True, env=env)
    assert "No module named 'importlinter'" not in out.stderr, (
        "import-linter is missing from this environment: pip install -e .[test]")
    assert out.returncode == 0, out.stdout + out.stderr
    assert " kept, 0 broken" in out.stdout


def test_only_app_qt_imports_qt():
    """Every app module that imports Qt lives in ``app/qt/`` (the folder says which side a module is on)."""
    import ast

    qt = ("PySide6", "shiboken6", "PyQt5", "PyQt6", "qtpy")
    outside = []
    for path in (ROOT / "app").rglob("*.py"):
        if path.relative_to(ROOT / "app").parts[0] == "qt":
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else (
                [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            if any(n.split(".")[0] in qt for n in names):
                outside.append(str(path.relative_to(ROOT)))
    assert outside == [], f"Qt imported outside app/qt: {sorted(set(outside))}"
