#!/usr/bin/env python3
"""Every `python -m X` that README.md, docs/ and packaging/README.md mention must resolve to a runnable module."""
import importlib.util
import re
import sys
from pathlib import Path

sys.path.insert(0, ".")

bad = []
for f in [Path("README.md"), Path("packaging/README.md"), *Path("docs").glob("*.md")]:
    if not f.exists():
        continue
    for name in sorted(set(re.findall(r"python -m ([A-Za-z_][\w.]*)", f.read_text()))):
        if name.split(".")[0] not in ("asapcore", "app"):
            continue
        spec = importlib.util.find_spec(name)
        if spec is None:
            bad.append(f"{f}: python -m {name}: no such module")
            continue
        if spec.submodule_search_locations:  # a package: needs __main__
            if importlib.util.find_spec(name + ".__main__") is None:
                bad.append(f"{f}: python -m {name}: package without __main__")
        elif "__main__" not in Path(spec.origin).read_text():
            bad.append(f"{f}: python -m {name}: module has no __main__ guard")
        else:
            print(f"ok  {f}: python -m {name}")
print("\n".join(bad) or "all documented python -m commands resolve")
sys.exit(1 if bad else 0)
