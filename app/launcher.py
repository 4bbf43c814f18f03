"""The ``rephoto`` command: Qt-free sub-commands go to :mod:`asapcore.cli`, the rest opens the app."""
from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from asapcore import cli

    return cli.main(argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
