"""The Qt-free command line: ``rephoto <command> ...``.

Every command exits 0 on success and 2 with a one-line message on bad input; none imports Qt
(the GUI commands are dispatched by :mod:`app.launcher` before this module is reached).
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np

from .errors import RephotoError

__all__ = ["main", "build_parser"]

#: outputs above this many pixels show a progress bar on an interactive terminal
PROGRESS_PIXELS = 4_000_000


class CliError(RephotoError):
    """A bad argument: printed as one line, exit status 2."""


def _progress_bar(stream: TextIO, label: str) -> Callable[[float], None]:
    last = [-1]

    def report(fraction: float) -> None:
        pct = int(fraction * 100)
        if pct == last[0]:
            return
        last[0] = pct
        filled = pct // 4
        stream.write(f"\r{label} [{'#' * filled}{'.' * (25 - filled)}] {pct:3d}%")
        if fraction >= 1.0:
            stream.write("\n")
        stream.flush()

    return report


def _load_args(args):
    """The session of ``args.session`` with the method options applied."""
    return _load(args.session, args.method, args.beta, getattr(args, "param", None), getattr(args, "precision", None))


def _method_options(s, method, params, precision):
    """``--method`` (any registered method), ``--param KEY=VALUE`` and ``--precision``."""
    from . import methods
    from .methods.for_session import method_with

    values = {}
    for item in params or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise CliError(f"--param expects KEY=VALUE, got {item!r}")
        values[key.strip()] = value.strip()
    if precision is not None:
        values["precision"] = precision
    name = method if method is not None else (s.method.name if s.method.name in methods.names() else "aaap")
    try:
        checked = {k: methods.spec(name).param(k).check(v) for k, v in values.items()}
    except KeyError as exc:
        known = ", ".join(p.name for p in methods.spec(name).params) or "none"
        raise CliError(f"method {name!r} has no parameter {exc.args[0]!r}; its parameters: {known}") from None
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return dataclasses.replace(s, method=method_with(s.method, name, **checked))


def _load(path: str, method: str | None = None, beta: float | None = None, params=None, precision=None):
    from . import methods
    from .io import session as sessions

    s = sessions.load(path)
    for _role, photo in s.missing.items():
        if os.path.lexists(photo):  # there, but a folder, a FIFO, a device, a dangling link
            from .limits import check_regular_file

            check_regular_file(photo)
    if s.missing:
        names = ", ".join(f"the {role} photo {p}" for role, p in s.missing.items())
        raise CliError(f"cannot find {names} (open the session in the app to relink it)")
    if method is not None and method not in methods.names() and method != "mean-value":
        raise CliError(f"unknown method {method!r}; known: {', '.join(methods.names())}, mean-value")
    if (method is not None and method in methods.names()) or params or precision is not None:
        s = _method_options(s, method, params, precision)
        method = None
    if method is not None:
        s = dataclasses.replace(
            s,
            method=sessions.Method.from_preset(
                method, cells=s.method.cells, samples_per_cell=s.method.samples_per_cell, border=s.method.border
            ),
        )
    if beta is not None:
        s = dataclasses.replace(s, method=dataclasses.replace(s.method, beta=beta))
    return s


def _check_output(out: Path, overwrite: bool, inputs, kinds=("image",)) -> Path:
    """The shared output guard (:mod:`asapcore.io.outputs`): inputs are the job's photos and session."""
    from .io.outputs import check_output

    return check_output(out, overwrite=overwrite, protected=inputs, kinds=kinds)


def _refuse_empty(warp, mask) -> None:
    """A collapsed warp or an empty render is not a result: say so instead of writing it."""
    from .transforms.degenerate import DegenerateWarp, check_warp
    from .transforms.grid_warp import Warp

    grid = warp if isinstance(warp, Warp) else getattr(warp, "grid_warp", None)  # a method's transform
    if grid is not None:
        check_warp(grid, mask)
    elif mask is not None and not mask.any():
        raise DegenerateWarp("the warped photo covers no pixel of the reference frame")


def _solve(s):
    """The session's transform from the method registry (the quad grid's Warp behind the presets)."""
    from .methods.for_session import solve_session

    try:
        return solve_session(s)
    except ValueError as exc:  # a method parameter out of range, from the registry
        raise CliError(str(exc)) from None


def _solved(s, args, err_stream, warper=None):
    """Solve the session; contradicting pairs get a one-line warning, or exit 2 with --strict."""
    warp = s.solve(warper) if warper is not None else _solve(s)  # the registry: any method
    if warp.conflicts:
        worst = sorted(warp.conflicts, key=lambda i: -warp.conflicts[i])
        names = ", ".join(f"{i} ({warp.conflicts[i]:.2g} px)" for i in worst)
        line = f"pairs {names} contradict each other; they are met in the least-squares sense"
        if getattr(args, "strict", False):
            raise CliError(f"{line} (--strict: nothing written)")
        print(f"rephoto: warning: {line}", file=err_stream)
    return warp


def _warped(s, args, stream) -> tuple:
    """Solve the session and render its moving photo in the reference frame."""
    from .io.photos import read_image
    from .limits import photo_size
    from .rendering.render import render

    warp = _solved(s, args, stream)
    moving = read_image(s.moving_path)
    width, height = photo_size(s.reference_path, "reference")
    progress = None
    if stream.isatty() and width * height > PROGRESS_PIXELS:
        progress = _progress_bar(stream, "rendering")
    quality = "preview" if getattr(args, "preview", False) else "exact"
    interpolation = getattr(args, "interpolation", "bilinear")
    image, mask = render(moving.pixels, warp, (height, width), quality=quality, interpolation=interpolation, progress=progress)
    return warp, moving, image, mask


def cmd_warp(args, out_stream, err_stream) -> int:
    from .io.export import write_warped

    s = _load(args.session, None, args.beta) if args.method == "homography" else None
    if s is None or s.mode != "perspective":
        # a rephoto session: every method of the registry, the homography among them
        s = _load_args(args)
    if s.mode == "perspective":
        # the perspective mode's own answers (--method homography: its global correction)
        from .perspective.cli import cmd_warp_perspective

        return cmd_warp_perspective(s, args, out_stream, err_stream, _check_output)
    inputs = (s.reference_path, s.moving_path, args.session)
    _check_output(Path(args.output), args.overwrite, inputs)  # before the render: fail fast
    warp, moving, image, mask = _warped(s, args, err_stream)
    done = write_warped(args.output, image, mask, moving, transform=warp, transparent=not args.opaque,
                        quality=args.quality, overwrite=args.overwrite, protected=inputs)
    for note in done.notes:
        print(f"rephoto: {note}", file=err_stream)
    print(f"wrote {done.path} ({done.width} x {done.height}, {len(warp.folded_cells)} folded cells)", file=out_stream)
    return 0


def cmd_composite(args, out_stream, err_stream) -> int:
    from .io.export import write_composite
    from .io.photos import read_image

    s = _load_args(args)
    inputs = (s.reference_path, s.moving_path, args.session)
    _check_output(Path(args.output), args.overwrite, inputs)
    if not 0.0 <= args.opacity <= 1.0:
        raise CliError("--opacity must be between 0 and 1")
    warp, _, image, mask = _warped(s, args, err_stream)
    reference = read_image(s.reference_path)
    done = write_composite(args.output, args.mode, reference, image, mask, transform=warp, opacity=args.opacity,
                           checker_size=args.checker_size, quality=args.quality, overwrite=args.overwrite,
                           protected=inputs)
    for note in done.notes:
        print(f"rephoto: {note}", file=err_stream)
    print(f"wrote {done.path} ({args.mode}, {done.width} x {done.height})", file=out_stream)
    return 0


def _read_points(source: TextIO, name: str) -> np.ndarray:
    pts = []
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
    s = _load_args(args)
    if args.points in (None, "-"):
        pts = _read_points(in_stream, "standard input")
    else:
        try:
            with open(args.points, newline="", encoding="utf-8") as f:
                pts = _read_points(f, args.points)
        except OSError as exc:
            raise CliError(f"cannot read {args.points}: {exc.strerror or exc}") from None
    warp = _solved(s, args, err_stream)
    mapped = warp.inverse(pts) if args.inverse else warp(pts)
    for x, y in mapped:
        out_stream.write("nan,nan\n" if not np.isfinite(x) else f"{x:.4f},{y:.4f}\n")
    return 0


def cmd_info(args, out_stream, err_stream) -> int:
    s = _load_args(args)
    s.check_limits()
    from .mesh.energy import PRESETS

    if not (s.method.name in PRESETS or s.method.name == "mean-value") or s.method.params:
        return _info_of_transform(s, args, out_stream)
    t0 = time.perf_counter()
    warper = s.warper()
    build_ms = (time.perf_counter() - t0) * 1e3
    warp = _solved(s, args, err_stream, warper)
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
    from .methods.for_session import registry_call

    name, params = registry_call(s.method)
    t = _solve(s)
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


def cmd_export_mesh(args, out_stream, err_stream) -> int:
    from .io.photos import atomic_write
    from .limits import photo_size
    from .rendering.render import sample_map

    s = _load_args(args)
    out = _check_output(Path(args.output), args.overwrite, (s.reference_path, s.moving_path, args.session),
                        kinds=("mesh",))
    warp = _solved(s, args, err_stream).grid_warp
    if warp is None:
        raise CliError(f"the method {s.method.name!r} has no quad mesh to export; use a grid method (aaap, asap, aaap-h ...)")
    _refuse_empty(warp, None)
    g = warp.grid
    mesh = {
        "format": "rephoto-mesh",
        "version": 1,
        "coordinates": "pixels; x right, y down, origin at the top-left pixel's centre",
        "grid": {"nx": g.nx, "ny": g.ny, "cell_size": g.cell_size, "origin": list(g.origin)},
        "cells": "vertex (i, j) has index j * (nx + 1) + i; cell corners TL, TR, BR, BL",
        "source_vertices": g.vertices.tolist(),
        "deformed_vertices": warp.vertices.tolist(),
        "folded_cells": warp.folded_cells.tolist(),
        "energy": warp.energy,
    }
    if out.suffix.lower() == ".json":
        text = json.dumps(mesh, indent=1).encode("utf-8")
        atomic_write(out, lambda f: f.write(text))
        print(f"wrote {out} ({g.n_vertices} vertices)", file=out_stream)
        return 0
    width, height = photo_size(s.reference_path, "reference")
    mw, mh = photo_size(s.moving_path, "moving")
    map_x, map_y, mask = sample_map(warp, (height, width), "exact", image_shape=(mh, mw))
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)

    def write(f):
        np.savez_compressed(
            f,
            source_vertices=g.vertices,
            deformed_vertices=warp.vertices,
            cells=g.cells,
            grid=np.array([g.nx, g.ny, g.cell_size, g.origin[0], g.origin[1]]),
            # per reference pixel: where to sample the moving photo (cv2.remap maps), and the
            # displacement from the reference pixel to it; NaN where nothing covers the pixel
            map_x=np.where(mask, map_x, np.nan).astype(np.float32),
            map_y=np.where(mask, map_y, np.nan).astype(np.float32),
            displacement=np.stack([np.where(mask, map_x - xx, np.nan), np.where(mask, map_y - yy, np.nan)], -1).astype(np.float32),
            mask=mask,
        )

    atomic_write(out, write)
    print(f"wrote {out} ({g.n_vertices} vertices, {width} x {height} displacement map)", file=out_stream)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rephoto",
        description="Re-photography with AAAP warping. Without a command (or with 'gui'), opens the app.",
    )
    from . import __version__

    parser.add_argument("--version", action="version", version=f"rephoto {__version__}")
    # handled by app.launcher before this parser runs (it needs Qt); listed so that the help shows it
    parser.add_argument("--selftest", action="store_true",
                        help="check that this installation is whole (Qt, icons, demo session, export), then exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    # handled by app.launcher before this parser runs; listed so that the help shows it
    sub.add_parser("gui", help="open the desktop application: rephoto gui [SESSION] [--screenshot OUT.png]",
                   add_help=False)

    def with_session(p):
        p.add_argument("session", help="a .rephoto.json session file")
        from . import methods

        p.add_argument("--method", metavar="NAME",
                       help=f"method instead of the session's: {', '.join(methods.names())} (or the mean-value energy)")
        p.add_argument("--beta", type=float, help="beta instead of the session's")
        p.add_argument("--param", action="append", metavar="KEY=VALUE",
                       help="a parameter of the method, e.g. --param mesh=equilateral (repeatable; "
                            "'rephoto methods' lists them)")
        p.add_argument("--precision", metavar="PX",
                       help="line precision in px for the grid methods ('exact' or a number: soft lines)")
        p.add_argument("--strict", action="store_true",
                       help="exit 2 when pairs contradict each other instead of warning and writing the result")
        return p

    def with_output(p, default_quality=95):
        from .io.formats import WRITE_SUFFIXES

        p.add_argument("-o", "--output", required=True, help=f"output file ({', '.join(WRITE_SUFFIXES)})")
        p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
        p.add_argument("--quality", type=int, default=default_quality, help="JPEG quality 1-100 (default 95)")
        p.add_argument("--preview", action="store_true", help="fast preview sampling instead of the exact render")
        p.add_argument("--interpolation", choices=("bilinear", "bicubic"), default="bilinear")
        return p

    wp = with_output(with_session(sub.add_parser("warp", help="render the warped moving photo in the reference frame")))
    wp.add_argument("--opaque", action="store_true",
                    help="PNG/TIFF: no alpha channel, black where the warped photo does not reach "
                         "(default: transparent there)")
    comp = with_output(with_session(sub.add_parser("composite", help="a comparison picture of the two photos")))
    comp.add_argument("--mode", choices=("blend", "side-by-side", "difference", "checker"), default="blend")
    comp.add_argument("--opacity", type=float, default=0.5, help="blend: weight of the warped photo (0-1)")
    comp.add_argument("--checker-size", type=int, default=64, help="checker: square size in px")
    mp = with_session(sub.add_parser("map", help="map x,y points from the moving photo to the reference frame"))
    mp.add_argument("points", nargs="?", help="CSV file of x,y lines (default: standard input)")
    mp.add_argument("--inverse", action="store_true", help="map from the reference frame back to the moving photo")
    with_session(sub.add_parser("info", help="constraints, residuals, energy, folded cells, timing"))
    em = with_session(sub.add_parser("export-mesh", help="the deformed grid (.json) and a displacement map (.npz)"))
    em.add_argument("-o", "--output", required=True, help="mesh.json or mesh.npz")
    em.add_argument("--overwrite", action="store_true")
    from .perspective.cli import add_new_parser

    add_new_parser(sub)
    ev = sub.add_parser("evaluate", help="every method against ground-truth pairs and parallax scenes")
    ev.add_argument("datadir", help="the data folder (hpatches_v_dogman, oxford_graf, cmp_homogr_subset)")
    ev.add_argument("--quick", action="store_true", help="two pairs, one small scene, 4 and 8 lines (seconds)")
    ev.add_argument("--output-dir", help="where evaluation.csv/.md go (default: the checkout's resources/figures)")
    ev.add_argument("--seed", type=int, default=0, help="other held-out points and noise draws (files get a -seedN suffix)")
    ev.add_argument("--overwrite", action="store_true", help="replace existing tables in --output-dir")
    ex = sub.add_parser("experiments", help="the paper's figures and numbers as PNGs and results.md")
    ex.add_argument("outdir", help="folder to write into (created if missing)")
    ex.add_argument("--quick", action="store_true", help="smaller grids and renders (seconds)")
    ex.add_argument("--overwrite", action="store_true", help="replace figures already in OUTDIR")
    demo = sub.add_parser("demo", help="render the paper's Fig. 6 experiment to a PNG")
    demo.add_argument("-o", "--output", default="fig6.png")
    demo.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    sub.add_parser("methods", help="the warping methods and their parameters")
    return parser


def cmd_methods(out_stream) -> int:
    from . import methods

    for s in methods.specs():
        out_stream.write(f"{s.name:<15} {s.summary}\n")
        for p in s.params:
            choices = f" ({'|'.join(map(str, p.choices))})" if p.choices else ""
            out_stream.write(f"    {p.name}={'exact' if p.kind == 'precision' and p.default is None else p.default}"
                             f"{choices}  {p.help}\n")
    return 0


def main(argv: list[str] | None = None, out_stream: TextIO | None = None, err_stream: TextIO | None = None,
         in_stream: TextIO | None = None) -> int:
    out_stream = out_stream or sys.stdout
    err_stream = err_stream or sys.stderr
    in_stream = in_stream or sys.stdin
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its one-line usage error
        return 0 if exc.code == 0 else 2
    try:
        if args.selftest:
            raise CliError("--selftest needs the desktop application: run it as 'rephoto --selftest'")
        if args.command == "warp":
            return cmd_warp(args, out_stream, err_stream)
        if args.command == "composite":
            return cmd_composite(args, out_stream, err_stream)
        if args.command == "map":
            return cmd_map(args, out_stream, err_stream, in_stream)
        if args.command == "info":
            return cmd_info(args, out_stream, err_stream)
        if args.command == "export-mesh":
            return cmd_export_mesh(args, out_stream, err_stream)
        if args.command == "methods":
            return cmd_methods(out_stream)
        if args.command == "new":
            from .perspective.cli import cmd_new

            return cmd_new(args, out_stream, err_stream)
        if args.command == "evaluate":
            from .evaluation import run as evaluation

            return evaluation.main(args, out_stream, err_stream)
        if args.command == "experiments":
            from .experiments import run as experiments

            return experiments.main(args, out_stream, err_stream)
        if args.command == "demo":
            from .experiments import demo

            return demo.main(["-o", args.output] + (["--overwrite"] if args.overwrite else []), out_stream, err_stream)
        if args.command == "gui":
            raise CliError("the desktop application starts with the rephoto command: rephoto gui [SESSION]")
        parser.print_help(out_stream)
        return 0
    except RephotoError as exc:
        print(f"rephoto: {exc}", file=err_stream)
        return 2
    except BrokenPipeError:  # `rephoto info ... | head`: the reader left, nothing to report
        return 0
    except (ValueError, OSError) as exc:
        # bad values the parsers let through (a negative checker size, a full disk, ...)
        print(f"rephoto: {exc}", file=err_stream)
        return 2
    except KeyboardInterrupt:
        print("rephoto: interrupted", file=err_stream)
        return 130
    except MemoryError:
        print("rephoto: not enough memory for this; use fewer cells, fewer lines or smaller photos", file=err_stream)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
