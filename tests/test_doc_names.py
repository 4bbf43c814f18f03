"""Every module, file and name that docs/architecture.md and README.md name in backticks exists.

The checks read the source with ``ast`` (nothing is imported, so no Qt), which makes them fast and
the same on every machine.  A renamed module or function then fails here, naming the doc's line,
instead of leaving the doc describing code that is gone.
"""
from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ARCH = ROOT / "docs" / "architecture.md"
README = ROOT / "README.md"

#: where a relative module path of the docs is looked up, in order
BASES = (ROOT, ROOT / "asapcore", ROOT / "app", ROOT / "app" / "qt", ROOT / "app" / "qt" / "canvas", ROOT / "app" / "model")
#: paths the docs name that are not in the checkout: where an install or a build puts things
NOT_IN_CHECKOUT = {"rephoto_app", "rephoto_app/resources", "app/resources", "build/", "dist/rephoto/",
                   "dist/rephoto/rephoto", "share/", "results.md"}
_IDENT = r"[A-Za-z_]\w*"
_PATHLIKE = re.compile(rf"^(?:{_IDENT}/)+(?:{_IDENT}(?:\.{_IDENT})*(?:\.py|\.md)?)?$|^{_IDENT}\.(?:py|md|toml)$")
_DOTTED = re.compile(rf"^(?:asapcore|app)(?:\.{_IDENT})+(?:\(.*\))?$")


@functools.cache
def _defined(path: Path) -> dict[str, set[str]]:
    """Top-level names of a module, each with the names its class body defines (empty otherwise)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: dict[str, set[str]] = {}

    def targets(node) -> list[str]:
        if isinstance(node, ast.Assign):
            return [t.id for t in node.targets if isinstance(t, ast.Name)]
        if isinstance(node, ast.AnnAssign | ast.AugAssign) and isinstance(node.target, ast.Name):
            return [node.target.id]
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            return [node.name]
        if isinstance(node, ast.ImportFrom | ast.Import):
            return [(a.asname or a.name).split(".")[0] for a in node.names]
        return []

    for node in tree.body:
        if isinstance(node, ast.Assign) and isinstance(node.value, ast.Dict) and any(t.startswith("_LAZY") for t in targets(node)):
            # names a package's __getattr__ loads on first use
            out.update({k.value: set() for k in node.value.keys if isinstance(k, ast.Constant) and isinstance(k.value, str)})
        for name in targets(node):
            out.setdefault(name, set())
        if isinstance(node, ast.ClassDef):
            for item in ast.walk(node):
                if isinstance(item, ast.FunctionDef | ast.AsyncFunctionDef):
                    out[node.name].add(item.name)
                elif isinstance(item, ast.Assign | ast.AnnAssign):
                    out[node.name].update(targets(item))
                    # self.x = ... in a method names an attribute too
                for t in getattr(item, "targets", [getattr(item, "target", None)]):
                    if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self":
                        out[node.name].add(t.attr)
    return out


def _module_file(parts: list[str], base: Path) -> Path | None:
    p = base.joinpath(*parts)
    if p.with_suffix(".py").is_file():
        return p.with_suffix(".py")
    if (p / "__init__.py").is_file():
        return p / "__init__.py"
    return None


def _resolve(parts: list[str], bases=BASES) -> str | None:
    """None when some base holds module ``parts[:k]`` defining ``parts[k:]`` (at most two deep); else why not."""
    for base in bases:
        for k in range(len(parts), 0, -1):
            f = _module_file(parts[:k], base)
            if f is None:
                continue
            rest = parts[k:]
            names = _defined(f)
            if not rest or (rest[0] in names and (len(rest) == 1 or rest[1] in names[rest[0]] or not names[rest[0]])):
                return None
            if rest and rest[0] not in names and k == len(parts) - len(rest):
                break  # the module is there, the name is not: try another base
    return "no such module or name"


def _in_file(path: Path, name: str) -> bool:
    """``name`` (``f``, ``Class`` or ``Class.member``) is defined in the file, a bare name also as a method."""
    names = _defined(path)
    head, _, member = name.partition(".")
    if member:
        return member in names.get(head, set())
    return head in names or any(head in members for members in names.values())


def _tokens(doc: Path):
    for number, line in enumerate(doc.read_text(encoding="utf-8").splitlines(), 1):
        for token in re.findall(r"`([^`\n]+)`", line):
            yield number, token


def _check_path(token: str) -> str | None:
    if token in NOT_IN_CHECKOUT:
        return None
    if token.endswith("/"):
        return None if any((b / token).is_dir() for b in BASES) else "no such folder"
    if any((b / token).is_file() for b in BASES):
        return None
    if re.search(r"\.(py|md|toml)$", token):
        return "no such file"
    folders, last = token.rsplit("/", 1)
    return _resolve(folders.split("/") + last.split("."))


def _problems(doc: Path) -> list[str]:
    bad = []
    for number, token in _tokens(doc):
        token = token.strip()
        if _PATHLIKE.match(token):
            why = _check_path(token)
        elif _DOTTED.match(token):
            why = _resolve(token.split("(")[0].split("."), bases=(ROOT,))
        else:
            continue
        if why:
            bad.append(f"{doc.name}:{number}: `{token}`: {why}")
    return bad


@pytest.mark.parametrize("doc", [ARCH, README], ids=lambda p: p.name)
def test_every_backticked_module_path_and_dotted_name_exists(doc):
    assert _problems(doc) == []


def _section(text: str, heading: str) -> str:
    start = text.index(heading)
    end = text.find("\n## ", start + len(heading))
    return text[start:] if end < 0 else text[start:end]


def test_the_core_table_names_every_module_of_each_folder_and_only_those():
    """The table of asapcore's folders is the layout: a module added or removed changes it."""
    text = ARCH.read_text(encoding="utf-8")
    rows = re.findall(r"^\| `(\w+)/` \| ([^|]+) \|", text, flags=re.M)
    assert {folder for folder, _ in rows} == {p.parent.name for p in (ROOT / "asapcore").glob("*/__init__.py")}
    for folder, modules in rows:
        named = set(re.findall(r"`(\w+)`", modules))
        there = {p.stem for p in (ROOT / "asapcore" / folder).glob("*.py")} - {"__init__", "__main__"}
        assert named == there, f"asapcore/{folder}: the doc names {sorted(named - there)} that are not there " \
                               f"and leaves out {sorted(there - named)}"


def test_the_app_section_names_every_module_of_the_app():
    text = _section(ARCH.read_text(encoding="utf-8"), "\n## app")
    named = {t.split(".")[0].split("/")[-1] for t in re.findall(r"`([\w./*]+)`", text)}
    globs = [n[:-1] for n in named if n.endswith("*")]
    missing = []
    for folder in ("app", "app/model", "app/qt", "app/qt/canvas"):
        for p in (ROOT / folder).glob("*.py"):
            if p.stem in ("__init__", "__main__") or p.stem in named or any(p.stem.startswith(g) for g in globs):
                continue
            missing.append(f"{folder}/{p.name}")
    assert missing == [], f"docs/architecture.md's app section does not name {missing}"


def test_each_step_of_the_drag_names_a_file_and_function_that_exist():
    text = ARCH.read_text(encoding="utf-8")
    block = _section(text, "### A drag, from the mouse to the pixels")
    block = block[block.index("```"):block.index("```", block.index("```") + 3)]
    # "-> path.py  name ...": the name is code when it has a dot, an underscore or a capital, or a call
    steps = [(path, name) for path, name, call in re.findall(r"->\s+(\S+\.py)\s+(\w+(?:\.\w+)?)(\(?)", block)
             if call or re.search(r"[._A-Z]", name)]
    assert len(steps) >= 8, "the drag's path is drawn step by step"
    bad = [f"{path} {name}" for path, name in steps if not (ROOT / path).is_file() or not _in_file(ROOT / path, name)]
    # steps named by class and method alone: some module of the tree defines them
    bare = re.findall(r"->\s+([A-Z]\w+)\.(\w+)", block)
    classes: dict[str, set[str]] = {}
    for f in [*(ROOT / "app").rglob("*.py"), *(ROOT / "asapcore").rglob("*.py")]:
        for name, members in _defined(f).items():
            classes.setdefault(name, set()).update(members)
    bad += [f"{c}.{m}" for c, m in bare if m not in classes.get(c, ())]
    assert bad == []


def test_the_checker_catches_a_name_that_is_gone(tmp_path):
    """The checks above can fail: a doc naming a missing module, name or folder is caught."""
    doc = tmp_path / "doc.md"
    doc.write_text("`asapcore/solve/solver.py` `asapcore.solve.solver.Warper` `app/qt/canvas/photo_view.PhotoView`\n"
                   "`asapcore/solve/nosuch.py` `asapcore.solve.solver.NoSuch` `app/perspective_entry.install` `nofolder/`\n",
                   encoding="utf-8")
    found = _problems(doc)
    assert [p.split("`")[1] for p in found] == [
        "asapcore/solve/nosuch.py", "asapcore.solve.solver.NoSuch", "app/perspective_entry.install", "nofolder/"]
