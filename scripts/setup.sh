#!/usr/bin/env bash
# Set up a fresh Debian machine for Rephoto: the system libraries Qt needs, a virtual
# environment in .venv, and the project installed in it (editable, with test extras).
# Safe to run again: it skips what is already there.
set -euo pipefail
cd "$(dirname "$0")/.."

# Qt's offscreen and xcb platforms load these at run time; a fresh machine may lack them.
QT_LIBS="libegl1 libgl1 libglib2.0-0 libxkbcommon0 libfontconfig1 libdbus-1-3 libxkbcommon-x11-0
libxcb-icccm4 libxcb-keysyms1 libxcb-cursor0 libxcb-image0 libxcb-randr0 libxcb-render-util0
libxcb-shape0 libxcb-xkb1 libxcb-xinerama0"
# the validators the packaging tests run on packaging/ (desktop entry, AppStream metainfo)
QT_LIBS="$QT_LIBS desktop-file-utils appstream"
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = "0" ]; then
  missing=""
  for p in $QT_LIBS; do
    dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"
  done
  if [ -n "$missing" ]; then
    echo "setup: installing$missing" >&2
    # not fatal: the offscreen tests need only the first few, which Debian images usually have;
    # the xcb ones are for a real window
    if ! { apt-get update -qq >/dev/null && \
           DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing >/dev/null; }; then
      echo "setup: warning: could not install$missing; a real window may not open" >&2
    fi
  fi
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'
