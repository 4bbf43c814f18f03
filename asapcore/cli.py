"""The Qt-free command line: ``rephoto <command> ...``."""
from __future__ import annotations

import argparse
import sys

from .errors import RephotoError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="rephoto", description="Re-photography with AAAP warping.")
    sub = parser.add_subparsers(dest="command")
    demo = sub.add_parser("demo", help="render the paper's Fig. 6 experiment to a PNG")
    demo.add_argument("-o", "--output", default="fig6.png")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "demo":
            from . import demo

            return demo.main([ "-o", args.output])
        parser.print_help()
        return 0
    except RephotoError as exc:
        print(f"rephoto: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
