#!/usr/bin/env python3
"""Re-playable package restructure for issue 9 (run from the repository root of a clean checkout).

    python scripts/restructure/restructure.py [--dry-run | moves | rewrite]   (no argument: both)

1. ``git mv`` every module of MAPPING to its new place (new sub-packages get an ``__init__.py``).
2. Rewrites every import statement (found with ``ast``) in asapcore/, app/, tests/, scripts/,
   packaging/, setup.py: a name that was a module follows the module; relative imports stay
   relative (``app`` installs as ``rephoto_app``, so it must), absolute stay absolute.
3. Rewrites dotted references outside import statements (``"asapcore.io.photos.x"`` in
   monkeypatch strings, ``python -m asapcore.experiments.demo``, ``asapcore/io/photos.py`` paths) in the
   same files and in README.md, docs/*.md, packaging/*, pyproject.toml, .ci/run.
Modules that the mapping does not know (new ones merged from branches) are reported, not moved.
"""
from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

CORE = {
    # the mesh: per-cell energies, sparse assembly, grids
    "energy": "mesh.energy",
    "assembly": "mesh.assembly",
    "grid": "mesh.grid",
    # the solve: constraints compiled to rows, the prefactored exact solve, its reference KKT
    "constraints": "solve.constraints",
    "solver": "solve.solver",
    "factor": "solve.factor",
    "kkt": "solve.kkt",
    # warp values and checks on them
    "warp": "transforms.grid_warp",
    "degenerate": "transforms.degenerate",
    # rendering and image evidence on rendered photos
    "render": "rendering.render",
    "_raster": "rendering._raster",
    "composite": "rendering.composite",
    "visual_diff": "rendering.visual_diff",
    "agreement": "rendering.agreement",
    "framing": "rendering.framing",
    # files: photos, sessions, the output guard, temp files
    "photo_io": "io.photos",
    "session": "io.session",
    "outputs": "io.outputs",
    "tempfiles": "io.tempfiles",
    # the single-photo perspective mode
    "perspective": "perspective.correct",
    "perspective_cli": "perspective.cli",
    "perspective_eval": "perspective.evaluate",
    "upright": "perspective.upright",
    "keystone": "perspective.keystone",
    "linefind": "perspective.linefind",
    # the paper's experiments, benchmarks, generated stress runs
    "fig6": "experiments.fig6",
    "demo": "experiments.demo",
    "bench": "bench.solver",
    "bench_render": "bench.render",
    "fuzz": "experiments.fuzz",
    "robustness": "experiments.robustness",
}
STAY_CORE = {"__init__", "cli", "errors", "limits", "__main__"}

APP_MODEL = ["model", "edits", "events", "interaction", "core", "composites", "exporting", "photos",
             "recovery", "solving", "perspective_live"]
APP_QT = ["autosave", "bench", "canvas", "commands", "compare", "dialogs", "filedialogs", "gui", "main_window", "panels",
          "perspective_canvas", "perspective_entry", "perspective_window", "scripted", "selftest", "worker"]
STAY_APP = {"__init__", "launcher", "assets"}

PACKAGE_DOCS = {
    "asapcore/mesh": "Meshes and their energies: per-cell matrices, the sparse assembly, square grids.",
    "asapcore/solve": "The solve: constraints compiled to rows, the prefactored exact saddle solve, a reference KKT.",
    "asapcore/transforms": "Warp values (the grid warp) and the checks made on them before use.",
    "asapcore/rendering": "Rendering a warp to pixels, composites, output framing and image evidence on renders.",
    "asapcore/io": "Files: photos (pixels and metadata), sessions, the one output guard, temporary files.",
    "asapcore/perspective": "The single-photo perspective mode: line finding, upright homographies, the correction.",
    "asapcore/experiments": "The paper's experiments, the demo and generated stress runs.",
    "asapcore/bench": "Benchmarks (``python -m asapcore.bench.solver``): the solver's and the renderer's.",
    "app/model": "The app's Qt-free part: the session model, edits, events, pointer logic, the live solve.",
    "app/qt": "The app's Qt face: windows, canvases, panels, dialogs, the worker thread.",
}

PY_ROOTS = ["asapcore", "app", "tests", "scripts", "packaging", "setup.py"]
TEXT_FILES = ["README.md", "pyproject.toml", ".ci/run", "packaging/README.md", "packaging/rephoto.spec",
              "packaging/build_bundle.sh", "scripts/setup.sh"]


def build_mapping(root: Path) -> dict[str, str]:
    mapping = {f"asapcore.{k}": f"asapcore.{v}" for k, v in CORE.items()}
    mapping.update({f"app.{m}": f"app.model.model.{m}" for m in APP_MODEL})
    mapping.update({f"app.{m}": f"app.qt.{m}" for m in APP_QT})
    for pkg, stay in (("asapcore", STAY_CORE), ("app", STAY_APP)):
        for p in sorted((root / pkg).glob("*.py")):
            if f"{pkg}.{p.stem}" not in mapping and p.stem not in stay:
                print(f"restructure: WARNING {pkg}/{p.name} is not in the mapping; it stays", file=sys.stderr)
    return {old: new for old, new in mapping.items()
            if (root / (old.replace(".", "/") + ".py")).exists()}


def module_of(path: Path) -> tuple[str, bool]:
    """Dotted module name of a file under the root, and whether it is a package's __init__."""
    parts = list(path.with_suffix("").parts)
    if parts[-1] == "__init__":
        return ".".join(parts[:-1]), True
    return ".".join(parts), False


def resolve(node: ast.ImportFrom, mod: str, is_pkg: bool) -> str:
    if not node.level:
        return node.module or ""
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    if node.level > 1:
        base = base[: len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def relative(target: str, new_mod: str, new_is_pkg: bool) -> str | None:
    """``target`` written relative to the package of ``new_mod`` (None: different top package)."""
    pkg = new_mod.split(".") if new_is_pkg else new_mod.split(".")[:-1]
    tgt = target.split(".")
    if not pkg or tgt[0] != pkg[0]:
        return None
    common = 0
    while common < min(len(pkg), len(tgt)) and pkg[common] == tgt[common]:
        common += 1
    level = len(pkg) - common + 1
    return "." * level + ".".join(tgt[common:])


def fmt_alias(name: str, asname: str | None) -> str:
    return f"{name} as {asname}" if asname and asname != name else name


def from_stmt(module: str, names: list[str], indent: str, limit: int = 110) -> str:
    line = f"from {module} import {', '.join(names)}"
    if len(indent) + len(line) <= limit or len(names) == 1:
        return line
    inner = (",\n" + indent + "    ").join(names)
    return f"from {module} import (\n{indent}    {inner},\n{indent})"


def rewrite_import(node, mapping, modules, mod, is_pkg, new_mod, new_is_pkg, indent):
    """New source for one import statement, or None when it does not change."""
    if isinstance(node, ast.Import):
        out, changed = [], False
        for a in node.names:
            new = mapping.get(a.name)
            if new is None:
                # `import asapcore.x.y` where only a prefix moved
                for old, nw in mapping.items():
                    if a.name.startswith(old + "."):
                        new = nw + a.name[len(old):]
            if new is not None:
                changed = True
                out.append(f"import {fmt_alias(new, a.asname)}")
            else:
                out.append(f"import {fmt_alias(a.name, a.asname)}")
        return ("\n" + indent).join(out) if changed else None
    src = resolve(node, mod, is_pkg)
    if src.split(".")[0] not in ("asapcore", "app"):
        return None
    groups: dict[str, list[str]] = {}
    changed = False
    for a in node.names:
        full = f"{src}.{a.name}"
        if full in mapping or full in modules:  # a module imported by name from its package
            new = mapping.get(full, full)
            parent, leaf = new.rsplit(".", 1)
            if new != full:
                changed = True
            groups.setdefault(parent, []).append(fmt_alias(leaf, a.asname or (a.name if leaf != a.name else None)))
        else:
            new_src = mapping.get(src, src)
            if new_src != src:
                changed = True
            groups.setdefault(new_src, []).append(fmt_alias(a.name, a.asname))
    # the file itself moved: its relative imports must be recomputed even if the targets did not
    if node.level and (new_mod != mod):
        changed = True
    if not changed:
        return None
    lines = []
    for target, names in groups.items():
        spell = target
        if node.level:
            r = relative(target, new_mod, new_is_pkg)
            spell = r if r is not None else target
        lines.append(from_stmt(spell, names, indent))
    return ("\n" + indent).join(lines)


def dotted_regex(mapping: dict[str, str]):
    olds = sorted(mapping, key=len, reverse=True)
    alt = "|".join(re.escape(o) for o in olds)
    # `asapcore.render(` is the public callable; everything else follows its module
    dotted = re.compile(rf"(?<![\w.])({alt})(?![\w])(?!\()")
    paths = {o.replace(".", "/") + ".py": n.replace(".", "/") + ".py" for o, n in mapping.items()}
    palt = "|".join(re.escape(p) for p in sorted(paths, key=len, reverse=True))
    pathre = re.compile(rf"(?<![\w/])({palt})")

    def sub(text: str) -> str:
        text = pathre.sub(lambda m: paths[m.group(1)], text)
        return dotted.sub(lambda m: mapping[m.group(1)], text)

    return sub


def rewrite_python(path: Path, text: str, mapping, modules, sub, old_path: Path) -> str:
    mod, is_pkg = module_of(old_path)
    new_mod, new_is_pkg = module_of(path)
    tree = ast.parse(text)
    lines = text.splitlines(keepends=True)
    offs = [0]
    for ln in lines:
        offs.append(offs[-1] + len(ln))

    def off(lineno, col):
        # ast columns are UTF-8 byte offsets
        line = lines[lineno - 1]
        return offs[lineno - 1] + len(line.encode()[:col].decode())

    edits = []
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            start, end = off(node.lineno, node.col_offset), off(node.end_lineno, node.end_col_offset)
            indent = " " * node.col_offset
            new = rewrite_import(node, mapping, modules, mod, is_pkg, new_mod, new_is_pkg, indent)
            edits.append((start, end, new))
    edits.sort()
    out, pos = [], 0
    for start, end, new in edits:
        out.append(sub(text[pos:start]))
        out.append(text[start:end] if new is None else new)
        pos = end
    out.append(sub(text[pos:]))
    return "".join(out)


def git(*args):
    subprocess.run(["git", *args], check=True)


MAPPING_FILE = Path(__file__).with_name("last_mapping.json")


def known_modules(root: Path, mapping: dict[str, str]) -> set[str]:
    modules = set()
    for pkg in ("asapcore", "app"):
        for p in (root / pkg).rglob("*.py"):
            modules.add(module_of(p)[0])
    modules |= set(mapping) | set(mapping.values())
    for m in list(modules):
        parts = m.split(".")
        for i in range(1, len(parts)):
            modules.add(".".join(parts[:i]))
    return modules


def step_moves(root: Path):
    mapping = build_mapping(root)
    for old, new in mapping.items():
        print(f"  {old:32s} -> {new}")
    MAPPING_FILE.write_text(json.dumps(mapping, indent=1))
    for pkg_dir, doc in PACKAGE_DOCS.items():
        d = root / pkg_dir
        d.mkdir(exist_ok=True)
        init = d / "__init__.py"
        if not init.exists():
            init.write_text(f'"""{doc}"""\n')
            git("add", str(init))
    for old, new in mapping.items():
        git("mv", old.replace(".", "/") + ".py", new.replace(".", "/") + ".py")


def step_rewrite(root: Path):
    mapping = json.loads(MAPPING_FILE.read_text())
    inverse = {Path(n.replace(".", "/") + ".py"): Path(o.replace(".", "/") + ".py") for o, n in mapping.items()}
    modules = known_modules(root, mapping)
    sub = dotted_regex(mapping)
    for r in PY_ROOTS:
        rp = root / r
        cands = [rp] if rp.is_file() else sorted(rp.rglob("*.py")) + sorted(rp.rglob("*.spec"))
        for p in cands:
            if ".venv" in p.parts or "__pycache__" in p.parts:
                continue
            text = p.read_text()
            if p.suffix == ".py":
                old_path = inverse.get(p, p)
                new = rewrite_python(p, text, mapping, modules, sub, old_path)
                depth = len(p.parts) - len(old_path.parts)
                if depth:
                    # paths found from the file's own place climb one more folder per level it went down
                    new = re.sub(r"(Path\(__file__\)\.resolve\(\)\.parents\[)(\d+)\]",
                                 lambda m: f"{m.group(1)}{int(m.group(2)) + depth}]", new)
            else:
                new = sub(text)
            if new != text:
                p.write_text(new)
    for t in TEXT_FILES + [str(p) for p in sorted((root / "docs").glob("*.md"))]:
        p = root / t
        if p.exists():
            text = p.read_text()
            new = sub(text)
            if new != text:
                p.write_text(new)
    print("restructure: imports rewritten; now run fixups.py")


def main(argv):
    root = Path(".")
    if "--dry-run" in argv:
        for old, new in build_mapping(root).items():
            print(f"  {old:32s} -> {new}")
    elif "moves" in argv:
        step_moves(root)
    elif "rewrite" in argv:
        step_rewrite(root)
    else:
        step_moves(root)
        step_rewrite(root)


if __name__ == "__main__":
    main(sys.argv[1:])
