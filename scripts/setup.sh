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
PY=${PYTHON:-python3}
# Debian's python3 makes no virtual environment without python3-venv (ensurepip), and a minimal
# image may have no python3 at all
venv_ok() { [ -x .venv/bin/python ] && .venv/bin/python -m pip --version >/dev/null 2>&1; }
if ! venv_ok && ! "$PY" -c "import ensurepip, venv" >/dev/null 2>&1; then
  QT_LIBS="$QT_LIBS python3 python3-venv"
fi
if command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = "0" ]; then
  missing=""
  for p in $QT_LIBS; do
    # "install ok installed" only: dpkg -s also succeeds for a removed package's left-over config
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing="$missing $p"
  done
  if [ -n "$missing" ]; then
    echo "setup: installing$missing" >&2
    # not fatal: the offscreen tests need only the first few, which Debian images usually have;
    # the xcb ones are for a real window
    # a fresh machine's own apt run (apt-daily at boot) may hold the lock: wait for it
    if ! { DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 update -qq >/dev/null && \
           DEBIAN_FRONTEND=noninteractive apt-get -o DPkg::Lock::Timeout=300 install -y -qq \
             --no-install-recommends $missing >/dev/null; }; then
      echo "setup: warning: could not install$missing; a real window may not open" >&2
    fi
  fi
fi

if ! venv_ok; then  # none yet, or a half-made one (venv failed at ensurepip): make it afresh
  rm -rf .venv
  "$PY" -m venv .venv
fi
.venv/bin/python -m pip install -q --disable-pip-version-check --upgrade pip >/dev/null
.venv/bin/python -m pip install -q --disable-pip-version-check -e '.[test]'
