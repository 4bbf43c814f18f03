"""The ``rephoto`` command: Qt-free sub-commands go to :mod:`asapcore.cli`, the rest opens the app.

``rephoto`` and ``rephoto SESSION.rephoto.json`` open the window; ``rephoto gui [SESSION]
[--screenshot OUT.png]`` too.  Any other first word is a core sub-command (``warp``,
``composite``, ``map``, ``info``, ...), handled without importing Qt.  ``rephoto --selftest``
checks that the installation is whole (:mod:`app.qt.selftest`).
"""
from __future__ import annotations

import os
import sys


def wants_gui(argv: list[str]) -> bool:
    """True when ``argv`` (without the program name) asks for the desktop application."""
    if not argv:
        return True
    first = argv[0]
    if first == "gui":
        return True
    return not first.startswith("-") and (first.endswith(".json") or os.path.isfile(first))


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["--selftest"] or argv[:2] == ["gui", "--selftest"]:
        from .qt.selftest import main as selftest_main  # Qt, but only after checking its platform plugin

        return selftest_main(argv[2:] if argv[0] == "gui" else argv[1:])
    if wants_gui(argv):
        try:
            from .qt.gui import main as gui_main  # Qt is imported only here

            return gui_main(argv[1:] if argv and argv[0] == "gui" else argv)
        except KeyboardInterrupt:  # Ctrl+C before the window's own handler is in place
            print("rephoto: interrupted", file=sys.stderr)
            return 130
    from asapcore import cli

    return cli.main(argv)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
