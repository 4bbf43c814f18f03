"""The Qt-free command line: ``rephoto <command> ...``.

Every command exits 0 on success and 2 with a one-line message on bad input; none imports Qt
(the GUI commands are dispatched by :mod:`app.launcher` before this module is reached).

The commands live in ``common`` (loading, the guard, solving), ``writing`` (warp, composite,
export-mesh) and ``reading`` (map, info, methods); this module holds the parser and ``main``.
"""
from __future__ import annotations

import argparse
import sys
from typing import TextIO

from ..errors import RephotoError
from .common import CliError
from .reading import cmd_info, cmd_map, cmd_methods
from .writing import cmd_composite, cmd_export_mesh, cmd_warp

__all__ = ["main", "build_parser", "CliError"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rephoto",
        description="Re-photography with AAAP warping. Without a command (or with 'gui'), opens the app.",
    )
    from .. import __version__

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
        from .. import methods

        p.add_argument("--method", metavar="NAME",
                       help=f"method instead of the session's: {', '.join(methods.names())}")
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
        from ..io.formats import WRITE_SUFFIXES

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
    from ..perspective.cli import add_new_parser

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
            from ..perspective.cli import cmd_new

            return cmd_new(args, out_stream, err_stream)
        if args.command == "evaluate":
            from ..evaluation import run as evaluation

            return evaluation.main(args, out_stream, err_stream)
        if args.command == "experiments":
            from ..experiments import run as experiments

            return experiments.main(args, out_stream, err_stream)
        if args.command == "demo":
            from ..experiments import demo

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
