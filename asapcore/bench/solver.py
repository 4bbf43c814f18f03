"""Benchmarks: ``python -m asapcore.bench [--quick] [--sizes 30,60,120,200]``.

Solver, for grids of 31^2 ... 201^2 vertices over a 1200 x 1200 photo with 10 flexible line
pairs: assembly, factorisation, and the per-edit re-solve when one *reference-side* endpoint
moves and when one *moving-side* endpoint moves (a drag: 2 px per mouse event, as the GUI
sends them; and a jump of the endpoint to a new place), against the baseline of building and
solving the whole KKT system from scratch with ``scipy.sparse.linalg.spsolve`` for the same
edit.  Each grid size runs in its own process so its peak memory (max RSS) is its own.
Times are medians; the ratios are baseline / warper in the same run.
"""
from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time

import numpy as np

from ..mesh.grid import Grid
from ..solve.constraints import LinePair
from ..solve.kkt import kkt_solve
from ..solve.solver import Warper

PHOTO = 1200


def bench_lines(seed: int = 11, count: int = 10) -> list[LinePair]:
    """Ten flexible pairs, 20-50 % of the photo long, references displaced by up to 30 px."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        length = rng.uniform(0.2, 0.5) * PHOTO
        angle = rng.uniform(0, np.pi)
        centre = rng.uniform(0.3 * PHOTO, 0.7 * PHOTO, 2)
        d = 0.5 * length * np.array([np.cos(angle), np.sin(angle)])
        a, b = centre - d, centre + d
        shift = rng.normal(0, 10, 2)
        r0, r1 = a + shift + rng.normal(0, 3, 2), b + shift + rng.normal(0, 3, 2)
        out.append(LinePair(moving=(_point(a), _point(b)), reference=(_point(r0), _point(r1)), kind="flexible", id=k))
    return out


def _point(p: np.ndarray) -> tuple[float, float]:
    return float(p[0]), float(p[1])


def _moved(pair: LinePair, side: str, step: np.ndarray) -> LinePair:
    if side == "reference":
        if pair.reference is None:
            raise ValueError("a reference-side drag needs a pair with a reference segment")
        r0, r1 = pair.reference
        return LinePair(pair.moving, (r0, _point(np.add(r1, step))), pair.kind, pair.id)
    m0, m1 = pair.moving
    return LinePair((m0, _point(np.add(m1, step))), pair.reference, pair.kind, pair.id)


def _timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return (time.perf_counter() - t) * 1e3


def run_size(cells: int, edits: int, baseline_edits: int) -> dict:
    grid = Grid.for_image(PHOTO, PHOTO, cells=cells)
    lines = bench_lines()
    t0 = time.perf_counter()
    # the paper's exact solve is what is timed (and what a drag frame runs): these random lines
    # fold 181-600 cells when met exactly, so the fold rule would act on every edit; its cost on
    # a settled solve is measured on its own below
    warper = Warper(grid, alpha=1.0, beta=1e-3, fold_rule=False)
    build_ms = (time.perf_counter() - t0) * 1e3
    first_ms = _timed(lambda: warper.solve(lines))
    out = {
        "vertices": grid.n_vertices,
        "grid": f"{cells + 1}^2",
        "assembly_ms": warper.assembly_ms,
        "factor_ms": warper.factor_ms,
        "build_ms": build_ms,
        "first_solve_ms": first_ms,
        "rows": warper.last_stats["rows"],
    }
    rng = np.random.default_rng(5)
    for side in ("reference", "moving"):
        current = list(lines)
        times, new_vertices = [], []
        for e in range(edits):
            k = (e // 10) % len(current)  # drag one line for ten events, then the next
            step = np.array([2.0, 1.0]) if (e // 10) % 2 == 0 else np.array([-1.0, 2.0])
            current[k] = _moved(current[k], side, step)
            times.append(_timed(lambda current=current: warper.solve(current)))
            new_vertices.append(warper.last_stats["new_vertices"])
        out[f"{side}_ms"] = statistics.median(times)
        out[f"{side}_p95_ms"] = float(np.percentile(times, 95))
        out[f"{side}_new_vertices"] = statistics.median(new_vertices)
        base = []
        for e in range(baseline_edits):
            k = e % len(current)
            current[k] = _moved(current[k], side, np.array([2.0, 1.0]))
            base.append(_timed(lambda current=current: kkt_solve(grid, current, 1.0, 1e-3)))
        out[f"{side}_baseline_ms"] = statistics.median(base)
    # a jump: the moving endpoint lands somewhere new (worst case: all its samples are new)
    current = list(lines)
    jumps = []
    for e in range(max(3, edits // 10)):
        k = e % len(current)
        current[k] = _moved(current[k], "moving", rng.uniform(-80, 80, 2))
        jumps.append(_timed(lambda: warper.solve(current)))
    out["jump_ms"] = statistics.median(jumps)
    # a settled solve of the bench's lines (warm caches), exact and with the fold rule
    exact_ms = [_timed(lambda: warper.solve(lines)) for _ in range(3)]
    out["folded_exact"] = len(warper.solve(lines).folded_cells)
    warper.fold_rule = True
    rule_ms = [_timed(lambda: warper.solve(lines)) for _ in range(3)]
    out["fold_rule_acted"] = bool(warper.solve(lines).info.get("fold_rule", {}).get("acted"))
    warper.fold_rule = False
    out["settled_exact_ms"], out["settled_fold_rule_ms"] = statistics.median(exact_ms), statistics.median(rule_ms)
    out["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    return out


def print_solver_table(rows: list[dict]) -> None:
    head = (
        f"{'grid':>6} {'assemble':>9} {'factor':>8} {'rows':>5} | {'ref edit':>9} {'baseline':>9} {'ratio':>6} | "
        f"{'mov drag':>9} {'baseline':>9} {'ratio':>6} {'new v':>5} | {'mov jump':>9} | {'peak MB':>7}"
    )
    print("Solver (medians, ms; 10 flexible line pairs, beta = 1e-3)")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(
            f"{r['grid']:>6} {r['assembly_ms']:9.2f} {r['factor_ms']:8.2f} {r['rows']:5d} | "
            f"{r['reference_ms']:9.3f} {r['reference_baseline_ms']:9.1f} {r['reference_baseline_ms'] / r['reference_ms']:6.0f} | "
            f"{r['moving_ms']:9.3f} {r['moving_baseline_ms']:9.1f} {r['moving_baseline_ms'] / r['moving_ms']:6.0f} "
            f"{r['moving_new_vertices']:5.0f} | {r['jump_ms']:9.1f} | {r['peak_rss_mb']:7.0f}"
        )
    for r in rows:
        if "settled_fold_rule_ms" in r:
            print(f"{r['grid']:>6} settled solve of the bench's lines (exact: {r['folded_exact']} cells folded): exact "
                  f"{r['settled_exact_ms']:.1f} ms, with the fold rule {r['settled_fold_rule_ms']:.1f} ms "
                  f"({r['settled_fold_rule_ms'] / r['settled_exact_ms']:.1f}x; acted: {r['fold_rule_acted']})")
    print(
        "ref edit: one reference-side endpoint moved 2 px; mov drag: one moving-side endpoint moved 2 px;\n"
        "mov jump: moved up to 80 px at once; new v: vertices whose Green's function had to be solved;\n"
        "baseline: KKT built and solved from scratch with scipy.sparse.linalg.spsolve for the same edit."
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m asapcore.bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="30,60,120,200", help="cells along a side (vertices = cells + 1)")
    parser.add_argument("--edits", type=int, default=60)
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--no-render", action="store_true", help="skip the renderer benchmarks")
    args = parser.parse_args(argv)
    edits = 20 if args.quick else args.edits
    if args.one is not None:
        cells = args.one
        baseline = 3 if cells >= 120 else (5 if args.quick else 10)
        print(json.dumps(run_size(cells, edits, baseline)))
        return 0
    rows = []
    for cells in (int(c) for c in args.sizes.split(",")):
        cmd = [sys.executable, "-m", "asapcore.bench.solver", "--one", str(cells), "--edits", str(edits)]
        if args.quick:
            cmd.append("--quick")
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        rows.append(json.loads(res.stdout.strip().splitlines()[-1]))
        print(f"  measured {rows[-1]['grid']} vertices", file=sys.stderr)
    print_solver_table(rows)
    if not args.no_render:
        try:
            from .render import render_benchmarks
        except ImportError:
            pass
        else:
            print()
            print("Renderer")
            for name, value, unit, note in render_benchmarks():
                print(f"  {name:<44} {value:10.2f} {unit:<4} {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
