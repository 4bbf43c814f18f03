"""Generated scenes for the solver's robustness: consistent ones must solve, contradictory ones degrade.

A *consistent* scene is drawn in the moving photo (a projected box, a facade with windows and
ledges, lines with junctions) and sent to the reference frame by one homography ``H``, so an
exact solution exists: every constraint must hold to 1e-5 px and none may be reported as a
conflict, whatever beta, grid size or border.  *Contradictory* scenes (the same point sent to
two places, a common vertex pulled apart, hand noise on facade endpoints) must give a finite,
fold-free warp naming the pairs that miss.

``python -m asapcore.experiments.robustness --cases 10000`` runs that many consistent scenes and prints the
counts (the issue's acceptance run); the property tests draw from the same generators.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..mesh.grid import Grid
from ..solve.constraints import LinePair, PointPair, check_ids, compile_constraint
from ..solve.fold_rule import HAND_PX
from ..solve.guards import VISIBLE_PX
from ..solve.solver import Warper

__all__ = [
    "Scene",
    "homography",
    "apply_homography",
    "consistent_scene",
    "noisy_facade",
    "constraint_misses",
    "held_out_error",
    "SCENE_KINDS",
    "main",
]

#: the promise for a consistent scene: every constraint met to this many px
HOLD_PX = 1e-5
SCENE_KINDS = ("box", "facade", "junctions", "border")


@dataclass(frozen=True)
class Scene:
    """Constraints over a ``width`` x ``height`` moving photo and the true map ``H``."""

    width: int
    height: int
    pairs: tuple
    H: np.ndarray
    border: str = "free"
    held_out: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    kind: str = ""


def homography(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """The 3x3 homography sending four points ``src`` to ``dst`` (direct linear solve)."""
    A, b = [], []
    for (x, y), (u, v) in zip(src, dst):
        A.append([x, y, 1, 0, 0, 0, -u * x, -u * y])
        A.append([0, 0, 0, x, y, 1, -v * x, -v * y])
        b += [u, v]
    h = np.linalg.solve(np.array(A, float), np.array(b, float))
    return np.r_[h, 1.0].reshape(3, 3)


def apply_homography(H: np.ndarray, pts) -> np.ndarray:
    p = np.asarray(pts, dtype=float).reshape(-1, 2)
    q = np.c_[p, np.ones(len(p))] @ H.T
    return (q[:, :2] / q[:, 2:]).reshape(np.shape(pts))


def _random_h(rng, w, h, strength):
    src = np.array([[0, 0], [w, 0], [w, h], [0, h]], float)
    dst = src + rng.uniform(-strength, strength, (4, 2)) * [w, h]
    return homography(src, dst)


def _point(p: np.ndarray) -> tuple[float, float]:
    return float(p[0]), float(p[1])


def _line(a, b, H, kind, pid):
    a, b = np.asarray(a, float), np.asarray(b, float)
    ra, rb = apply_homography(H, np.array([a, b]))
    return LinePair((_point(a), _point(b)), (_point(ra), _point(rb)), kind=kind, id=pid)


def _box_segments(rng, w, h):
    """Edges of a box seen in perspective: every corner is shared by three edges."""
    size = rng.uniform(0.6, 1.4, 3)
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * size
    yaw, pitch = rng.uniform(-0.8, 0.8), rng.uniform(-0.5, 0.5)
    Ry = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0], [-math.sin(yaw), 0, math.cos(yaw)]])
    Rx = np.array([[1, 0, 0], [0, math.cos(pitch), -math.sin(pitch)], [0, math.sin(pitch), math.cos(pitch)]])
    cam = corners @ (Rx @ Ry).T + [0, 0, rng.uniform(4.0, 8.0)]
    p = cam[:, :2] / cam[:, 2:]
    lo, hi = p.min(axis=0), p.max(axis=0)
    scale = min(0.7 * w / (hi - lo)[0], 0.7 * h / (hi - lo)[1])
    p = (p - (lo + hi) / 2) * scale + [w / 2, h / 2]
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    return [(p[i], p[j]) for i, j in edges]


def _facade_segments(rng, w, h):
    """A facade in perspective: outline, windows sharing corners, ledges ending on the walls
    (T-junctions), a sub-segment of the base, a line 2 px from a window edge, a ledge ending on
    a window's side."""
    P = _random_h(rng, 1.0, 1.0, 0.06)
    x0, y0, x1, y1 = 0.15, 0.12, 0.85, 0.88
    segs = [((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))]
    cols, rows = int(rng.integers(1, 4)), int(rng.integers(1, 3))
    windows = []
    for i in range(cols):
        for j in range(rows):
            wx0 = x0 + (x1 - x0) * (i + 0.25) / cols
            wx1 = x0 + (x1 - x0) * (i + 0.75) / cols
            wy0 = y0 + (y1 - y0) * (j + 0.3) / rows
            wy1 = y0 + (y1 - y0) * (j + 0.7) / rows
            windows.append((wx0, wy0, wx1, wy1))
            if rng.random() < 0.7:
                segs += [((wx0, wy0), (wx1, wy0)), ((wx1, wy0), (wx1, wy1)), ((wx1, wy1), (wx0, wy1)), ((wx0, wy1), (wx0, wy0))]
            else:
                segs += [((wx0, wy0), (wx1, wy0)), ((wx0, wy0), (wx0, wy1))]
    ly = y0 + (y1 - y0) * rng.uniform(0.05, 0.25)
    segs.append(((x0, ly), (x1, ly)))  # ledge: both ends on the walls (T-junctions)
    t0, t1 = np.sort(rng.uniform(0.2, 0.8, 2))
    if t1 - t0 > 0.1:
        segs.append(((x0 + (x1 - x0) * t0, y1), (x0 + (x1 - x0) * t1, y1)))  # sub-segment of the base
    wx0, wy0, wx1, wy1 = windows[int(rng.integers(len(windows)))]
    segs.append(((x0, (wy0 + wy1) / 2), (wx0, (wy0 + wy1) / 2)))  # wall to a window's side
    out = [(apply_homography(P, a) * [w, h], apply_homography(P, b) * [w, h]) for a, b in segs]
    # a line 2 px beside a window's top edge, in photo pixels
    a, b = out[4]
    n = np.array([-(b - a)[1], (b - a)[0]]) / np.hypot(*(b - a))
    out.append((a + 2.0 * n + 0.2 * (b - a), b + 2.0 * n - 0.2 * (b - a)))
    return out


def _junction_segments(rng, w, h):
    """Random lines, some ending on another line, some sharing an endpoint, near-parallel pairs."""
    out = []
    for _ in range(int(rng.integers(2, 6))):
        a = rng.uniform([0.1 * w, 0.1 * h], [0.9 * w, 0.9 * h])
        b = rng.uniform([0.1 * w, 0.1 * h], [0.9 * w, 0.9 * h])
        if np.hypot(*(b - a)) > 0.1 * max(w, h):
            out.append((a, b))
    if not out:
        out.append((np.array([0.2 * w, 0.3 * h]), np.array([0.8 * w, 0.6 * h])))
    for _ in range(int(rng.integers(1, 5))):
        a, b = out[int(rng.integers(len(out)))]
        choice = rng.integers(3)
        c = rng.uniform([0.1 * w, 0.1 * h], [0.9 * w, 0.9 * h])
        if choice == 0:  # an endpoint on another line
            out.append((a + rng.uniform(0.2, 0.8) * (b - a), c))
        elif choice == 1:  # a snapped common vertex
            out.append((b, c))
        else:  # nearly parallel, 1-3 px away
            n = np.array([-(b - a)[1], (b - a)[0]]) / np.hypot(*(b - a))
            off = rng.uniform(1.0, 3.0)
            out.append((a + off * n + 0.1 * (b - a), b + off * n - 0.1 * (b - a)))
    return [(a, b) for a, b in out if np.hypot(*(np.subtract(b, a))) > 4.0]


def consistent_scene(rng: np.random.Generator, kind: str | None = None, width: int = 800, height: int = 600,
                     border: str | None = None) -> Scene:
    """A scene with an exact solution: every reference side is ``H`` of its moving side."""
    kind = kind or SCENE_KINDS[int(rng.integers(len(SCENE_KINDS)))]
    w, h = width, height
    if kind == "border":
        border = border or ("fixed", "sliding")[int(rng.integers(2))]
    border = border or "free"
    held_border = border != "free"
    # with a held border the scene stays clear of it and moves mildly (it must still be exact)
    H = _random_h(rng, w, h, 0.02 if held_border else 0.08)
    if kind == "box":
        segs = _box_segments(rng, w, h)
    elif kind == "facade":
        segs = _facade_segments(rng, w, h)
    else:
        segs = _junction_segments(rng, w, h)
    if held_border:
        c = np.array([w, h]) / 2
        segs = [(c + 0.6 * (np.asarray(a) - c), c + 0.6 * (np.asarray(b) - c)) for a, b in segs]
    pairs = []
    for k, (a, b) in enumerate(segs):
        pairs.append(_line(a, b, H, "linear" if rng.random() < 0.25 else "flexible", k))
    for k in range(int(rng.integers(0, 3))):  # points, one on a line's sample-free interior
        a, b = segs[int(rng.integers(len(segs)))]
        p = np.asarray(a) + rng.uniform(0.1, 0.9) * (np.asarray(b) - np.asarray(a))
        pairs.append(PointPair(tuple(p), tuple(apply_homography(H, p)), id=f"p{k}"))
    if held_border:
        # constraints on the held border, consistent with it: a corner and the top border held
        # where they are; on a sliding border a point on the top border slides along it
        x0, y0, x1, y1 = -0.5, -0.5, w - 0.5, h - 0.5
        grid_box = (x0, y0, x1, y1)
        pairs.append(PointPair((x0, y0), (x0, y0), id="corner"))
        pairs.append(LinePair(((x0, y0), (x1, y0)), ((x0, y0), (x1, y0)), id="top"))
        if border == "sliding":
            pairs.append(PointPair((w / 3, y0), (w / 3 + 4.0, y0), id="slide"))
        del grid_box
    held = rng.uniform([0.15 * w, 0.15 * h], [0.85 * w, 0.85 * h], (20, 2))
    return Scene(w, h, tuple(pairs), H, border, held, kind)


def noisy_facade(rng: np.random.Generator, noise: float = 1.0, width: int = 800, height: int = 600) -> Scene:
    """A facade whose reference endpoints carry hand noise, one offset per distinct endpoint
    (snapped common vertices stay common), and the true map for held-out points."""
    w, h = width, height
    H = _random_h(rng, w, h, 0.08)
    segs = _facade_segments(rng, w, h)
    offsets: dict[tuple, np.ndarray] = {}

    def noisy(p):
        key = (round(float(p[0]), 6), round(float(p[1]), 6))
        if key not in offsets:
            offsets[key] = rng.normal(0, noise, 2)
        return apply_homography(H, p) + offsets[key]

    pairs = []
    for k, (a, b) in enumerate(segs):
        pairs.append(LinePair((tuple(a), tuple(b)), (tuple(noisy(a)), tuple(noisy(b))), id=k))
    held = rng.uniform([0.2 * w, 0.2 * h], [0.8 * w, 0.8 * h], (40, 2))
    return Scene(w, h, tuple(pairs), H, "free", held, "noisy-facade")


def constraint_misses(warp, pairs, cell_size: float, samples_per_cell: float = 1.0) -> dict:
    """Each constraint's largest miss (px), measured on the warp itself: the images of its
    samples against the reference point, segment or line (independent of the solver's rows)."""
    out = {}
    box = warp.grid.extent
    for c in check_ids(pairs):
        if isinstance(c, PointPair):
            out[c.id] = float(np.hypot(*(warp(np.array([c.moving]))[0] - c.reference)))
            continue
        if c.reference is None:  # a direction line: nothing in the reference frame to measure against
            raise ValueError(f"constraint {c.id!r} ({c.kind}) has no reference segment to measure a miss from")
        cc = compile_constraint(c, box, cell_size, samples_per_cell)
        img = warp(cc.samples)
        ra, rb = (np.asarray(p, float) for p in c.reference)
        (a, b) = (np.asarray(p, float) for p in c.moving)
        t = (cc.samples - a) @ (b - a) / ((b - a) @ (b - a))
        target = ra + t[:, None] * (rb - ra)
        if c.kind == "linear":
            miss = np.hypot(*(img - target).T)
        else:
            n = np.array([-(rb - ra)[1], (rb - ra)[0]]) / np.hypot(*(rb - ra))
            miss = np.abs((img - ra) @ n)
            ends = np.isclose(t, 0.0, atol=1e-12) | np.isclose(t, 1.0, atol=1e-12)
            if ends.any() and c.kind != "on-line":  # on-line ends slide along the line
                miss[ends] = np.hypot(*(img[ends] - target[ends]).T)
        out[c.id] = float(miss.max())
    return out


def held_out_error(warp, scene: Scene) -> float:
    """RMS distance (px) between the warp and the true map at the scene's held-out points."""
    d = warp(scene.held_out) - apply_homography(scene.H, scene.held_out)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


#: grid sizes (cells on the long side) the run draws from, 10..201 log-spaced: a grid value
#: is shared by many cases so that one Warper (one factorisation) serves all of them
GRID_CELLS = (10, 14, 20, 29, 42, 60, 90, 135, 201)
#: betas, 1e-4..10 at half decades, shared for the same reason
BETAS = tuple(float(10 ** (e / 2)) for e in range(-8, 3))


def _cells_for(rng, max_cells: int = 201) -> int:
    sizes = [c for c in GRID_CELLS if c <= max_cells] or [max_cells]
    # smaller grids more often (rows crowd their cells; a large grid's case costs ~cells^2 in
    # Green's functions), every size still drawn: weight 1/cells
    weights = 1.0 / np.asarray(sizes, dtype=float)
    return int(sizes[int(rng.choice(len(sizes), p=weights / weights.sum()))])


def draw_case(seed: int, index: int, max_cells: int = 201) -> tuple[Scene, int, float]:
    """Case ``index`` of run ``seed``: (scene, cells, beta), reproducible one by one."""
    rng = np.random.default_rng([seed, index])
    cells = _cells_for(rng, max_cells)
    beta = BETAS[int(rng.integers(len(BETAS)))]
    return consistent_scene(rng), cells, beta


def rows_consistent(scene: Scene, grid: Grid, samples_per_cell: float = 1.0) -> tuple[float, float]:
    """The oracle: ``(miss, reach)`` of the minimum-norm least-squares solve of the scene's rows
    with the border's coordinates held (dense LAPACK gelsd, rank at rounding level): the rows'
    miss (px) and the largest vertex displacement (px) an exact solution needs.

    A homography is not bilinear, so rows crowded into a few cells, or a point a hair from a
    line's sample, can ask for more than any sane grid warp gives: an exact solution may exist
    only by moving vertices thousands of pixels.  :func:`is_consistent` calls a scene
    consistent when ``miss`` is at rounding level *and* ``reach`` is within the photo.
    """
    import scipy.linalg as sla

    from ..solve.solver import constraint_rows, fixed_dofs

    compiled = [compile_constraint(c, grid.extent, grid.cell_size, samples_per_cell) for c in check_ids(scene.pairs)]
    C, d, _ = constraint_rows(grid, compiled)
    n = grid.n_vertices
    g = np.r_[grid.vertices[:, 0], grid.vertices[:, 1]]
    fixed = fixed_dofs(grid, scene.border)
    is_free = np.ones(2 * n, bool)
    is_free[fixed] = False
    C = C.tocsc()
    rhs = d - C @ g
    Cf = C[:, is_free]
    cols = np.flatnonzero(np.diff(Cf.indptr))
    A = Cf[:, cols].toarray()
    if A.size == 0:
        return float(np.abs(rhs).max(initial=0.0)), 0.0
    x, *_ = sla.lstsq(A, rhs, cond=1e-13, lapack_driver="gelsd")
    return float(np.abs(A @ x - rhs).max()), float(np.abs(x).max())


def is_consistent(scene: Scene, grid: Grid) -> bool:
    miss, reach = rows_consistent(scene, grid)
    return miss <= 1e-9 and reach <= math.hypot(scene.width, scene.height)


def _empty_counts() -> dict:
    return {"cases": 0, "false_conflicts": 0, "misses": 0, "errors": 0, "folded": 0, "fold_free": 0, "worst_px": 0.0,
            "inconsistent": 0, "refused_inconsistent": 0, "degraded_inconsistent": 0,
            # consistent only through a fold (the fold rule's category): count, degraded, largest miss,
            # broken promises (a fold left, a pair named wrongly, a pair it keeps exact missing)
            "through_fold": 0, "through_fold_degraded": 0, "through_fold_worst_px": 0.0, "through_fold_failures": 0,
            "through_fold_misses": [], "through_fold_softened": [],  # per scene: largest miss, share softened
            # the old definition (every oracle-consistent scene held exactly, folds and all)
            "old_false_conflicts": 0, "old_misses": 0, "old_worst_px": 0.0,
            "failures": []}


#: counts merged by taking the largest
_MAXED = ("worst_px", "through_fold_worst_px", "old_worst_px")


def _merge(total: dict, part: dict) -> None:
    for k, v in part.items():
        if k in _MAXED:
            total[k] = max(total[k], v)
        elif isinstance(v, list):
            total[k] += v
        else:
            total[k] += v


def _case_key(seed: int, index: int, max_cells: int) -> tuple:
    sc, cells, beta = draw_case(seed, index, max_cells)
    return (cells, beta, sc.border)


def run_group(seed: int, indices: list[int], max_cells: int = 201) -> dict:
    """Solve the cases ``indices`` (all of one grid, beta and border) with one Warper.

    Reusing the Warper is the GUI's own path (its Green's functions and blocks are cached
    across solves); every case still gets the complete solve of its own constraints.
    """
    counts = _empty_counts()
    warpers: dict[tuple, Warper] = {}
    for index in indices:
        sc, cells, beta = draw_case(seed, index, max_cells)
        grid = Grid.for_image(sc.width, sc.height, cells=cells)
        key = (sc.width, sc.height, cells, beta, sc.border)
        if key not in warpers:
            warpers.clear()
            warpers[key] = Warper(grid, 1.0, beta, border=sc.border)
        warper = warpers[key]
        grid = warper.grid
        counts["cases"] += 1
        try:
            warp = warper.solve(sc.pairs)
        except Exception as exc:  # noqa: BLE001 - counted and reported, the run goes on
            # a refusal is a failure only where an exact solution exists (the oracle's call,
            # as for misses and conflicts); on the others it is counted on its own line
            if not is_consistent(sc, grid):
                counts["inconsistent"] += 1
                counts["refused_inconsistent"] += 1
                continue
            counts["errors"] += 1
            counts["failures"].append((index, cells, beta, sc.border, sc.kind, repr(exc)))
            continue
        misses = constraint_misses(warp, sc.pairs, grid.cell_size)
        worst = max(misses.values(), default=0.0)
        if len(warp.folded_cells):
            counts["folded"] += 1
        else:
            counts["fold_free"] += 1
        rule = warp.info.get("fold_rule") or {}
        if rule.get("acted"):
            # the exact warp folds and the rows at the hand's precision do not: consistent only
            # through a fold (if consistent at all), degraded by the rule like a contradiction
            if not is_consistent(sc, grid):
                counts["inconsistent"] += 1
                counts["degraded_inconsistent"] += 1
                continue
            _through_fold(counts, warper, sc, warp, misses, (index, cells, beta, sc.border, sc.kind))
            continue
        if warp.conflicts or worst > HOLD_PX:
            if not is_consistent(sc, grid):
                counts["inconsistent"] += 1
                continue
            counts["worst_px"] = max(counts["worst_px"], worst)
            counts["old_worst_px"] = max(counts["old_worst_px"], worst)
            if warp.conflicts:
                counts["false_conflicts"] += 1
                counts["old_false_conflicts"] += 1
                counts["failures"].append((index, cells, beta, sc.border, sc.kind, f"conflicts {dict(warp.conflicts)}"))
            if worst > HOLD_PX:
                counts["misses"] += 1
                counts["old_misses"] += 1
                counts["failures"].append((index, cells, beta, sc.border, sc.kind, f"miss {worst:.3g} px"))
        else:
            counts["worst_px"] = max(counts["worst_px"], worst)
            counts["old_worst_px"] = max(counts["old_worst_px"], worst)
    return counts


def fold_rule_broken(warp, misses: dict) -> str:
    """What the fold rule's warp breaks of its promise ("" if nothing): it folds nothing, names
    exactly the pairs it leaves visibly inexact (miss over ``VISIBLE_PX``, measured on the warp),
    and holds every pair it did not soften to ``HOLD_PX``."""
    softened = set(warp.info["fold_rule"]["softened"])
    named = {i for i, v in misses.items() if v > VISIBLE_PX}
    if len(warp.folded_cells):
        return f"fold rule: {len(warp.folded_cells)} cells still folded"
    if set(warp.conflicts) != named:
        return f"fold rule: conflicts {sorted(map(str, warp.conflicts))} but visible misses {sorted(map(str, named))}"
    loose = {i: v for i, v in misses.items() if i not in softened and v > HOLD_PX}
    if loose:
        return f"fold rule: pairs kept exact miss {loose}"
    return ""


def _through_fold(counts: dict, warper: Warper, sc: Scene, warp, misses: dict, where: tuple) -> None:
    """Count a consistent scene the fold rule degraded, check its promise, and count the old
    definition's figures on the exact warp (solved again with the rule off)."""
    counts["through_fold"] += 1
    counts["through_fold_degraded"] += 1
    worst = max(warp.conflicts.values(), default=0.0)
    counts["through_fold_worst_px"] = max(counts["through_fold_worst_px"], worst)
    counts["through_fold_misses"].append(worst)
    counts["through_fold_softened"].append(len(warp.info["fold_rule"]["softened"]) / max(1, len(misses)))
    broken = fold_rule_broken(warp, misses)
    if broken:
        counts["through_fold_failures"] += 1
        counts["failures"].append((*where, broken))
    warper.fold_rule = False
    try:
        exact = warper.solve(sc.pairs)
    except Exception:  # noqa: BLE001 - the old definition's refusal: counted as its error
        counts["old_false_conflicts"] += 1
        return
    finally:
        warper.fold_rule = True
    worst = max(constraint_misses(exact, sc.pairs, warper.grid.cell_size).values(), default=0.0)
    counts["old_worst_px"] = max(counts["old_worst_px"], worst)
    counts["old_false_conflicts"] += bool(exact.conflicts)
    counts["old_misses"] += worst > HOLD_PX


def _run_group_args(args):
    return run_group(*args)


def run_case(seed: int, index: int, max_cells: int = 201) -> dict:
    """Case ``index`` of run ``seed`` alone, with a Warper of its own: what it is, what the
    solver did, and the oracle's ``(miss, reach)`` (for reproducing one failure of a run)."""
    sc, cells, beta = draw_case(seed, index, max_cells)
    grid = Grid.for_image(sc.width, sc.height, cells=cells)
    out: dict = {"index": index, "kind": sc.kind, "cells": cells, "beta": beta, "border": sc.border,
                 "constraints": len(sc.pairs)}
    t0 = time.perf_counter()
    try:
        warp = Warper(grid, 1.0, beta, border=sc.border).solve(sc.pairs)
    except Exception as exc:  # noqa: BLE001 - reported
        out["error"] = repr(exc)
    else:
        misses = constraint_misses(warp, sc.pairs, grid.cell_size)
        out["worst_px"] = max(misses.values(), default=0.0)
        out["worst_id"] = max(misses, key=misses.__getitem__) if misses else None
        out["conflicts"] = dict(warp.conflicts)
        out["folded_cells"] = len(warp.folded_cells)
        out["rank"], out["rows"] = warp.info.get("rank"), warp.info.get("rows")
        out["fold_rule"] = warp.info.get("fold_rule")
    out["seconds"] = time.perf_counter() - t0
    out["oracle_miss_px"], out["oracle_reach_px"] = rows_consistent(sc, grid)
    out["consistent"] = is_consistent(sc, grid)
    return out


def run(cases: int, seed: int = 0, progress=None, max_seconds: float | None = None, max_cells: int = 201,
        workers: int = 1, chunk: int = 25) -> dict:
    """Solve ``cases`` consistent scenes; count false conflicts and misses over ``HOLD_PX``.

    A scene the solver does not meet is checked by the oracle :func:`rows_consistent`; only
    if an exact solution exists is it counted as a failure ("inconsistent" otherwise).  Cases
    are grouped by grid, beta and border (one factorisation per group) and run in chunks of
    ``chunk`` cases on ``workers`` processes; ``max_seconds`` stops handing out chunks.
    """
    groups: dict[tuple, list[int]] = {}
    for index in range(cases):
        groups.setdefault(_case_key(seed, index, max_cells), []).append(index)
    jobs = [(seed, idx[i : i + chunk], max_cells) for idx in groups.values() for i in range(0, len(idx), chunk)]
    jobs.sort(key=lambda j: j[1][0])  # the first cases first: a time-limited run covers the start
    counts = _empty_counts()
    t0 = time.perf_counter()

    def add(part):
        _merge(counts, part)
        if progress is not None:
            progress(counts)

    if workers <= 1:
        for job in jobs:
            add(run_group(*job))
            if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
                break
    else:
        import concurrent.futures as cf
        import multiprocessing

        with cf.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            pending = {pool.submit(_run_group_args, job) for job in jobs}
            for fut in cf.as_completed(pending):
                add(fut.result())
                if max_seconds is not None and time.perf_counter() - t0 > max_seconds:
                    for f in pending:
                        f.cancel()
                    break
    counts["seconds"] = time.perf_counter() - t0
    counts["failures"].sort()
    return counts


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m asapcore.experiments.robustness", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=1000, help="consistent scenes to solve (default 1000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--max-seconds", type=float, default=None, help="stop after this long and report what ran")
    parser.add_argument("--max-cells", type=int, default=201, help="largest grid (cells on the long side; default 201)")
    parser.add_argument("--workers", type=int, default=1, help="worker processes (default 1)")
    parser.add_argument("--case", type=int, action="append", default=None, metavar="INDEX",
                        help="run only case INDEX of the seed, alone, and describe it (repeatable)")
    args = parser.parse_args(argv)
    if args.case:
        bad = 0
        for index in args.case:
            res = run_case(args.seed, index, args.max_cells)
            print(" ".join(f"{k}={v!r}" for k, v in res.items()), flush=True)
            failed = "error" in res or res.get("conflicts") or res.get("worst_px", 0.0) > HOLD_PX
            bad += bool(failed and res["consistent"])
        return 1 if bad else 0

    def progress(c):
        shown = getattr(progress, "shown", 0)
        for f in c["failures"][shown:]:  # as they come: a run cut short still names them
            print("  failure:", f, file=sys.stderr, flush=True)
        progress.shown = len(c["failures"])  # type: ignore[attr-defined]
        if c["cases"] // 250 == getattr(progress, "last", -1):
            return
        progress.last = c["cases"] // 250  # type: ignore[attr-defined]
        print(f"  {c['cases']} cases, {c['false_conflicts']} false conflicts, {c['misses']} misses > {HOLD_PX:g} px, "
              f"{c['errors']} errors", file=sys.stderr, flush=True)

    counts = run(args.cases, args.seed, progress, args.max_seconds, args.max_cells, args.workers)
    print(f"{counts['cases']} consistent scenes (beta 1e-4..10, grids 10..{args.max_cells} cells, free/fixed/sliding borders) "
          f"in {counts['seconds']:.0f} s (seed {args.seed})")
    print(f"scenes with no exact grid solution within the photo's size (oracle, not counted): {counts['inconsistent']}"
          f" (of which refused with an error: {counts['refused_inconsistent']})")
    print(f"consistent only through a fold (exact warp folds, the rows at {HAND_PX:g} px do not; not counted "
          f"below): {counts['through_fold']}, degraded by the fold rule: {counts['through_fold_degraded']}, "
          f"largest miss {counts['through_fold_worst_px']:.3g} px, broken promises {counts['through_fold_failures']} "
          f"(of the oracle's inconsistent scenes the rule degraded {counts['degraded_inconsistent']})")
    if counts["through_fold_misses"]:
        q = np.percentile(counts["through_fold_misses"], [50, 90, 99])
        print(f"  their largest miss per scene: median {q[0]:.3g} px, 90% {q[1]:.3g} px, 99% {q[2]:.3g} px; pairs "
              f"solved softly: median {100 * float(np.median(counts['through_fold_softened'])):.0f}% of a scene's pairs")
    print(f"false conflicts: {counts['false_conflicts']}")
    print(f"constraints missing by more than {HOLD_PX:g} px: {counts['misses']}  (worst {counts['worst_px']:.2e} px)")
    print(f"errors raised: {counts['errors']}")
    print(f"old definition (every oracle-consistent scene held exactly, folds and all): false conflicts "
          f"{counts['old_false_conflicts']}, misses > {HOLD_PX:g} px {counts['old_misses']} (worst {counts['old_worst_px']:.2e} px)")
    print(f"returned warps fold-free: {counts['fold_free']}, with a folded cell (the energy's folds, allowed): "
          f"{counts['folded']}")
    for f in counts["failures"][:50]:
        print("  failure:", f)
    return 0 if not (counts["false_conflicts"] or counts["misses"] or counts["errors"]
                     or counts["through_fold_failures"]) else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
