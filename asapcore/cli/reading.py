"""The commands that only read a session: ``map``, ``info``, ``methods``."""
from __future__ import annotations

import csv
import time
from typing import TextIO

import numpy as np

from .common import CliError, load_args, solve, solved

__all__ = ["cmd_map", "cmd_info", "cmd_methods"]


def _read_points(source: TextIO, name: str) -> np.ndarray:
    pts: list[tuple[float, float]] = []
    for k, row in enumerate(csv.reader(source), start=1):
        cells = [c.strip() for c in row if c.strip() != ""]
        if not cells or cells[0].startswith("#"):
            continue
        if len(cells) != 2:
            raise CliError(f"{name}, line {k}: expected two numbers x,y, got {','.join(row)!r}")
        try:
            x, y = float(cells[0]), float(cells[1])
        except ValueError:
            if not pts and k == 1:  # a header line such as "x,y"
                continue
            raise CliError(f"{name}, line {k}: expected two numbers x,y, got {','.join(row)!r}") from None
        if not (np.isfinite(x) and np.isfinite(y)):
            raise CliError(f"{name}, line {k}: coordinates must be finite")
        pts.append((x, y))
    return np.array(pts, dtype=float).reshape(-1, 2)


def cmd_map(args, out_stream, err_stream, in_stream) -> int:
    s = load_args(args)
    if args.points in (None, "-"):
        pts = _read_points(in_stream, "standard input")
    else:
        try:
            with open(args.points, newline="", encoding="utf-8") as f:
                pts = _read_points(f, args.points)
        except OSError as exc:
            raise CliError(f"cannot read {args.points}: {exc.strerror or exc}") from None
    warp = solved(s, args, err_stream)
    mapped = warp.inverse(pts) if args.inverse else warp(pts)
    for x, y in mapped:
        out_stream.write("nan,nan\n" if not np.isfinite(x) else f"{x:.4f},{y:.4f}\n")
    return 0


def cmd_info(args, out_stream, err_stream) -> int:
    s = load_args(args)
    s.check_limits()
    from ..mesh.energy import PRESET_NAMES

    if s.method.name not in PRESET_NAMES or s.method.params:
        return _info_of_transform(s, args, out_stream)
    t0 = time.perf_counter()
    warper = s.warper()
    build_ms = (time.perf_counter() - t0) * 1e3
    warp = solved(s, args, err_stream, warper)
    m = s.method
    w = out_stream.write
    w(f"session    {args.session}\n")
    w(f"reference  {s.reference_path}\n")
    w(f"moving     {s.moving_path}\n")
    w(f"method     {m.name} (alpha {m.alpha:g}, beta {m.beta:g}), {m.cells} cells, "
      f"{m.samples_per_cell:g} samples/cell, {m.border} border\n")
    g = warper.grid
    w(f"grid       {g.nx} x {g.ny} cells of {g.cell_size:.2f} px ({g.n_vertices} vertices)\n")
    w(f"timing     factor {warper.assembly_ms + warper.factor_ms:.1f} ms, solve {warp.solve_time_ms:.1f} ms "
      f"(warper built in {build_ms:.1f} ms)\n")
    w(f"energy     {warp.energy:.6g}\n")
    _write_pairs_report(w, s, warp)
    return 0


def _write_pairs_report(w, s, t) -> None:
    """Folds, the per-pair table, the largest residual and the conflicts of transform ``t``."""
    folded = len(t.folded_cells)
    w(f"folded     {folded} cell{'s' if folded != 1 else ''}{'  <- the warp folds over' if folded else ''}\n")
    w(f"constraints ({len(s.enabled_pairs())} enabled of {len(s.pairs)}):\n")
    w(f"  {'id':>6}  {'kind':<10} {'enabled':<7} {'residual px':>12}\n")
    for p in s.pairs:
        kind = getattr(p, "kind", "point")
        res = t.residuals.get(p.id)
        w(f"  {str(p.id):>6}  {kind:<10} {'yes' if p.enabled else 'no':<7} "
          f"{'-' if res is None else f'{res:.2e}':>12}\n")
    w(f"largest residual {t.max_residual:.2e} px\n")
    if t.conflicts:
        w("conflicts  " + ", ".join(f"{i}: {v:.3g} px" for i, v in t.conflicts.items()) + "\n")


def _info_of_transform(s, args, out_stream) -> int:
    """``info`` for a method of the registry other than a plain grid preset."""
    from ..methods.for_session import registry_call

    name, params = registry_call(s.method)
    t = solve(s)
    w = out_stream.write
    w(f"session    {args.session}\n")
    w(f"reference  {s.reference_path}\n")
    w(f"moving     {s.moving_path}\n")
    shown = ", ".join(f"{k} {v}" for k, v in params.items()) or "defaults"
    w(f"method     {name} ({shown})\n")
    w(f"timing     solve {t.solve_time_ms:.1f} ms\n")
    for key, value in t.info.items():
        if isinstance(value, float):
            w(f"info       {key} {value:.4g}\n")
        elif isinstance(value, (int, str, bool)):
            w(f"info       {key} {value}\n")
    _write_pairs_report(w, s, t)
    return 0



def cmd_methods(out_stream) -> int:
    from .. import methods

    for s in methods.specs():
        out_stream.write(f"{s.name:<15} {s.summary}\n")
        for p in s.params:
            choices = f" ({'|'.join(map(str, p.choices))})" if p.choices else ""
            default = p.default if p.default is not None else ("exact" if p.kind == "precision" else "the preset's")
            out_stream.write(f"    {p.name}={default}"
                             f"{choices}  {p.help}\n")
    return 0

