"""TEMPORARY SHIM -- a stand-in for ``asapcore.session``, which another engineer is still writing.

Delete this file once ``asapcore.session`` exists;
:mod:`app.core` picks the real module first and only falls back to these.  Nothing here is
meant to be the product's implementation: it follows the announced APIs just closely enough
for the GUI to run and be tested in the meantime.
"""
from __future__ import annotations

import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from asapcore import Grid, LinePair, PointPair, Warper, preset
from asapcore.errors import RephotoError
from asapcore.photo_io import image_size


# --- session ----------------------------------------------------------------------------------
class SessionError(RephotoError):
    pass


@dataclass(frozen=True)
class Method:
    name: str = "aaap"
    alpha: float = 1.0
    beta: float = 1e-3
    cells: int = 60
    samples_per_cell: float = 1.0
    border: str = "free"


@dataclass(frozen=True)
class Session:
    reference_path: str
    moving_path: str
    line_pairs: tuple = ()
    point_pairs: tuple = ()
    method: Method = field(default_factory=Method)
    view: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    @classmethod
    def new(cls, reference_path, moving_path):
        return cls(os.fspath(reference_path), os.fspath(moving_path))

    def solve(self):
        w, h = image_size(self.moving_path)
        grid = Grid.for_image(w, h, self.method.cells)
        warper = Warper(grid, self.method.alpha, self.method.beta, self.method.border, self.method.samples_per_cell)
        return warper.solve([*self.line_pairs, *self.point_pairs])


def _pair_json(p):
    if isinstance(p, LinePair):
        return {"id": p.id, "kind": p.kind, "moving": p.moving, "reference": p.reference, "angle": p.angle,
                "enabled": p.enabled}
    return {"id": p.id, "moving": p.moving, "reference": p.reference, "enabled": p.enabled}


def save(session: Session, path) -> None:
    path = Path(path)
    base = path.parent.resolve()

    def rel(p):
        try:
            return os.path.relpath(Path(p).resolve(), base)
        except ValueError:
            return str(p)

    data = {
        "format": "rephoto-session", "version": 1,
        "reference": rel(session.reference_path), "moving": rel(session.moving_path),
        "method": session.method.__dict__,
        "line_pairs": [_pair_json(p) for p in session.line_pairs],
        "point_pairs": [_pair_json(p) for p in session.point_pairs],
        "view": session.view, "extra": session.extra,
    }
    fd, tmp = tempfile.mkstemp(dir=base, suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def load(path) -> Session:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise SessionError(f"{path}: not a readable session file ({exc})") from None
    base = path.parent
    try:
        tup = lambda s: None if s is None else tuple(tuple(map(float, q)) for q in s)  # noqa: E731
        lines = tuple(LinePair(moving=tup(d["moving"]), reference=tup(d.get("reference")), kind=d.get("kind", "flexible"),
                               id=d["id"], angle=d.get("angle"), enabled=d.get("enabled", True))
                      for d in data.get("line_pairs", []))
        points = tuple(PointPair(moving=tuple(d["moving"]), reference=tuple(d["reference"]), id=d["id"],
                                 enabled=d.get("enabled", True)) for d in data.get("point_pairs", []))
        return Session(str((base / data["reference"]).resolve()), str((base / data["moving"]).resolve()),
                       lines, points, Method(**data.get("method", {})), data.get("view", {}), data.get("extra", {}))
    except (KeyError, TypeError, ValueError, RephotoError) as exc:
        raise SessionError(f"{path}: broken session file ({exc})") from None


def method_from_preset(name: str, **kw) -> Method:
    p = preset(name)
    return Method(name=name, alpha=p.alpha, beta=p.beta, **kw)

