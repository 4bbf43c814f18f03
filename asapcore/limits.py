"""What a session may ask of the engine, and why: the limits every numeric field is held to.

The session format accepts any JSON number, but the engine runs on a desktop machine (a few
GB of memory, two cores).  Each limit below is chosen so that the largest session it allows
still solves within about 2 GB and a few seconds, and each is refused *before* the work it
would cause, with the place in the file (the ``json_path`` of :class:`SessionError`) and the
reason.  ``docs/session-format.md`` lists them for users.

The costs behind them (measured on this class of machine; see the module tests):

- ``cells``: the factorisation grows a little faster than the vertex count; a 300-cell
  square grid (90,601 vertices) factors in about 3 s at about 700 MB.  500 cells took 67 s.
- samples: the solver keeps a dense matrix over the sample coordinates of all enabled
  pairs (``2 s`` square) and one over their rows (at most ``2 s`` square): 2,000 samples
  make two 128 MB matrices.
- touched vertices: the Green's-function table is ``2 V`` square over the grid vertices the
  samples touch; 3,000 vertices make 288 MB (the solver's own cache bound).
"""
from __future__ import annotations

import json
import math
import os
import stat
from collections.abc import Iterable
from pathlib import Path

import numpy as np

__all__ = [
    "MAX_CELLS",
    "MAX_SAMPLES_PER_CELL",
    "MAX_PAIRS",
    "MAX_SAMPLES",
    "MAX_TOUCHED_VERTICES",
    "MAX_COORDINATE",
    "COORDINATE_MARGIN",
    "ALPHA_RANGE",
    "BETA_RATIO_RANGE",
    "MAX_PHOTO_PIXELS",
    "MIN_SEGMENT_PX",
    "MAX_DEPTH",
    "too_deep",
    "bad_text",
    "photo_size",
    "check_regular_file",
    "check_coordinates",
    "check_load",
    "samples_of",
    "check_solver_load",
]

#: grid cells along the long side of the moving photo
MAX_CELLS = 300
#: sampling density of a line (per cell crossed)
MAX_SAMPLES_PER_CELL = 20.0
#: lines and points in a session, together
MAX_PAIRS = 1000
#: samples of all enabled pairs together (a point is one sample)
MAX_SAMPLES = 2000
#: grid vertices the samples of all enabled pairs touch
MAX_TOUCHED_VERTICES = 3000
#: any coordinate in the file, in pixels (beyond every photo the pixel limit allows)
MAX_COORDINATE = 1e7
#: coordinates lie within this many long sides of their photo, on every side
COORDINATE_MARGIN = 10.0
#: alpha, and beta / alpha (the warp depends on the ratio only).  At 300 cells a ratio of 120
#: solves to 1e-6 px, 200 missed by 1e7 px and 1e4 stopped being positive definite; 120 also
#: covers the app's beta slider (up to 10) with the mean-value alpha (0.0855).
ALPHA_RANGE = (1e-3, 1e3)
BETA_RATIO_RANGE = (1e-6, 120.0)
#: pixels of either photo, read from its header before anything is decoded
MAX_PHOTO_PIXELS = 200_000_000
#: shortest segment, in pixels: shorter ones cannot be solved in a stable way
MIN_SEGMENT_PX = 0.5
#: nesting of JSON arrays and objects (a session needs 4)
MAX_DEPTH = 64


def _problem(where: str, text: str):
    from .io.session import SessionError  # session imports this module

    return SessionError(f"{where}: {text}" if where else text, where)


def _child(path: str, key) -> str:
    """``path.key``, or ``path["key"]`` (JSON-escaped) for a key that is not a plain name, so that a
    hostile key (a newline, a lone surrogate) cannot break the one-line message."""
    if isinstance(key, str) and key.isidentifier() and key.isascii():
        return f"{path}.{key}" if path else key
    return f"{path}[{json.dumps(key)}]"


def too_deep(value, limit: int = MAX_DEPTH, where: str = "") -> str | None:
    """The JSON path of the first place nested deeper than ``limit``, or None.

    Iterative, so that it cannot itself run out of stack on a hostile file.
    """
    stack = [(value, where, 0)]
    while stack:
        item, path, depth = stack.pop()
        if isinstance(item, (dict, list)):
            if depth >= limit:
                return path or "(top)"
            if isinstance(item, dict):
                stack.extend((v, _child(path, k), depth + 1) for k, v in item.items())
            else:
                stack.extend((v, f"{path}[{k}]", depth + 1) for k, v in enumerate(item))
    return None


def _encodable(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:  # a lone surrogate: JSON can spell it (\\ud800), UTF-8 cannot
        return False
    return True


def bad_text(value, where: str = "") -> str | None:
    """The JSON path of the first text (key or value) that is not valid Unicode, or None."""
    stack = [(value, where)]
    while stack:
        item, path = stack.pop()
        if isinstance(item, str):
            if not _encodable(item):
                return path or "(top)"
        elif isinstance(item, dict):
            for k, v in item.items():
                sub = _child(path, k)
                if isinstance(k, str) and not _encodable(k):
                    return path or "(top)"
                stack.append((v, sub))
        elif isinstance(item, list):
            stack.extend((v, f"{path}[{k}]") for k, v in enumerate(item))
    return None


_KINDS = (
    (stat.S_ISDIR, "is a folder, not a photo"),
    (stat.S_ISFIFO, "is a pipe (FIFO), not a photo file"),
    (stat.S_ISCHR, "is a device, not a photo file"),
    (stat.S_ISBLK, "is a device, not a photo file"),
    (stat.S_ISSOCK, "is a socket, not a photo file"),
)


def check_regular_file(path: os.PathLike | str) -> None:
    """Refuse, without opening it, anything but a regular file (links followed).

    Opening a FIFO blocks until a writer comes, and a device such as /dev/zero never ends.

    Raises
    ------
    PhotoError : the name is not a regular file; FileNotFoundError is left to the caller.
    """
    from .io.photos import PhotoError

    path = Path(path)
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if os.path.islink(path):
            raise PhotoError(f"The photo '{path.name}' is a link to a file that does not exist.", path) from None
        raise
    except (OSError, ValueError):
        return  # let open() say what is wrong
    if stat.S_ISREG(mode):
        return
    for test, text in _KINDS:
        if test(mode):
            raise PhotoError(f"'{path.name}' {text}.", path)
    raise PhotoError(f"'{path.name}' is not a regular file, not a photo.", path)


def photo_size(path: os.PathLike | str, role: str) -> tuple[int, int]:
    """``(width, height)`` from the header of the ``role`` photo, refused above the pixel limit.

    Raises
    ------
    PhotoError : unreadable, or more pixels than :data:`MAX_PHOTO_PIXELS`.
    """
    from .io.photos import PhotoError, image_size

    width, height = image_size(path)
    if width * height > MAX_PHOTO_PIXELS:
        raise PhotoError(
            f"The {role} photo '{Path(path).name}' is {width} x {height} pixels ({width * height / 1e6:.0f} "
            f"megapixels), more than the {MAX_PHOTO_PIXELS / 1e6:.0f} megapixels Rephoto works with; reduce it first.",
            path,
        )
    return width, height


def _segments(pair):
    if hasattr(pair, "kind"):
        yield "moving", pair.moving
        if pair.reference is not None:
            yield "reference", pair.reference
    else:
        yield "moving", (pair.moving,)
        yield "reference", (pair.reference,)


def check_coordinates(pairs_with_paths: Iterable[tuple[str, object]], sizes: dict) -> None:
    """Refuse coordinates further than :data:`COORDINATE_MARGIN` long sides from their photo.

    ``sizes`` maps ``"moving"`` / ``"reference"`` to ``(width, height)``.
    """
    for where, pair in pairs_with_paths:
        for side, points in _segments(pair):
            if side not in sizes:
                continue
            w, h = sizes[side]
            span = COORDINATE_MARGIN * max(w, h)
            for k, (x, y) in enumerate(points):
                if not (-span <= x <= w + span and -span <= y <= h + span):
                    place = f"{where}.{side}" + (f"[{k}]" if hasattr(pair, "kind") else "")
                    raise _problem(
                        place,
                        f"({x:.6g}, {y:.6g}) lies more than {COORDINATE_MARGIN:g} photo widths outside the "
                        f"{side} photo ({w} x {h}); such a warp cannot be solved to pixel accuracy",
                    )


def samples_of(pair, grid, samples_per_cell: float) -> np.ndarray:
    """The moving-side sample points the solver will take for ``pair`` (as compile_constraint)."""
    from .solve.constraints import clip_segment

    if not hasattr(pair, "kind"):
        return np.asarray([pair.moving], dtype=float)
    a, b = pair.moving
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    interval = clip_segment(a, b, grid.extent)
    if interval is None or length == 0:
        return np.zeros((0, 2))
    t0, t1 = interval
    spc = pair.samples_per_cell if pair.samples_per_cell is not None else samples_per_cell
    count = max(1, math.ceil((t1 - t0) * length / grid.cell_size * spc - 1e-9))
    if count > MAX_SAMPLES:
        return np.zeros((count + 1, 0))  # its length is all that matters: too many already
    t = t0 + (t1 - t0) * np.arange(count + 1) / count
    pa, pb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return pa[None, :] * (1 - t[:, None]) + pb[None, :] * t[:, None]


def check_load(pairs_with_paths, grid, samples_per_cell: float) -> None:
    """Refuse enabled pairs whose solve would need more memory than the limits allow.

    Raises
    ------
    SessionError : too many samples (``json_path`` the pair that crosses the limit) or too
        many grid vertices touched.
    """
    total = 0
    cells = []
    for where, pair in pairs_with_paths:
        pts = samples_of(pair, grid, samples_per_cell)
        total += len(pts)
        if total > MAX_SAMPLES:
            raise _problem(
                where,
                f"the enabled lines and points up to here take {total} samples, more than the {MAX_SAMPLES} "
                "one solve can hold in memory; lower samples_per_cell, use fewer cells or fewer lines",
            )
        if pts.shape[1] == 2 and len(pts):
            cells.append(grid.locate(pts)[0])
    if cells:
        index = grid.cells[np.unique(np.concatenate(cells))]
        touched = len(np.unique(index))
        if touched > MAX_TOUCHED_VERTICES:
            raise _problem(
                "lines",
                f"the enabled lines and points touch {touched} grid vertices, more than the "
                f"{MAX_TOUCHED_VERTICES} one solve can hold in memory; use fewer cells or fewer lines",
            )


def check_solver_load(sample_counts, vertex_sets) -> None:
    """The solver's own bound, for callers that skip the session: refuse before the dense work.

    ``sample_counts``: samples of each compiled constraint; ``vertex_sets``: the grid vertices
    each one touches.

    Raises
    ------
    ConstraintError : more samples or touched vertices than the limits.
    """
    from .errors import ConstraintError

    total = int(sum(sample_counts))
    if total > MAX_SAMPLES:
        raise ConstraintError(f"the constraints take {total} samples, more than the {MAX_SAMPLES} one solve can hold "
                              "in memory; lower samples_per_cell or use fewer constraints")
    sets = list(vertex_sets)
    # their sum bounds the distinct vertices: only a sum over the limit needs the union (a drag
    # frame asked for it every time, 0.1 ms of a 1 ms solve)
    touched = int(sum(len(v) for v in sets))
    if touched > MAX_TOUCHED_VERTICES:
        touched = len(np.unique(np.concatenate(sets)))
    if touched > MAX_TOUCHED_VERTICES:
        raise ConstraintError(f"the constraints touch {touched} grid vertices, more than the {MAX_TOUCHED_VERTICES} "
                              "one solve can hold in memory; use fewer cells or fewer constraints")
