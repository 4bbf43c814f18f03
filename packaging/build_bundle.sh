#!/usr/bin/env bash
# Build the one-folder bundle dist/rephoto/ with PyInstaller, then run its self-test.
#
#   packaging/build_bundle.sh            # uses .venv (scripts/setup.sh makes it)
#   PYTHON=/path/to/python DIST=out packaging/build_bundle.sh
#
# Measured here (Debian 12, 2 shared cores): 45 to 120 s and 490 MB; see packaging/README.md.
# Build on a machine with Qt's xcb libraries installed (scripts/setup.sh installs them): PyInstaller
# copies the ones it finds, and the bundle needs them on machines that lack them.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
DIST=${DIST:-dist}
BUNDLE="$DIST/rephoto"
WORK=$(mktemp -d "${TMPDIR:-/tmp}/rephoto-pyinstaller-XXXXXX")
trap 'rm -rf "$WORK"' EXIT

"$PY" -m pip install -q --disable-pip-version-check "pyinstaller>=6.10,<7"

start=$(date +%s)
"$PY" -m PyInstaller --noconfirm --log-level WARN --distpath "$DIST" --workpath "$WORK/build" \
    packaging/rephoto.spec
# the desktop integration files, laid out as under /usr/share, for packagers and for a per-user install
share="$BUNDLE/share"
mkdir -p "$share/applications" "$share/metainfo" "$share/mime/packages" "$share/icons/hicolor/scalable/apps"
cp packaging/org.rephoto.Rephoto.desktop "$share/applications/"
cp packaging/org.rephoto.Rephoto.metainfo.xml "$share/metainfo/"
cp packaging/org.rephoto.Rephoto.mime.xml "$share/mime/packages/"
cp -r packaging/icons/hicolor/. "$share/icons/hicolor/"
cp resources/icons/app.svg "$share/icons/hicolor/scalable/apps/org.rephoto.Rephoto.svg"
seconds=$(( $(date +%s) - start ))
size=$(du -sm "$BUNDLE" | cut -f1)
echo "build_bundle: built $BUNDLE in ${seconds} s, ${size} MB"

"$BUNDLE/rephoto" --version
QT_QPA_PLATFORM=offscreen "$BUNDLE/rephoto" --selftest | tee "$WORK/selftest.txt"
if ! grep -q "with CHOLMOD" "$WORK/selftest.txt"; then
    echo "build_bundle: the bundle solves without CHOLMOD (cholespy was not collected)" >&2
    exit 1
fi
echo "build_bundle: $BUNDLE passed its self-test (${seconds} s, ${size} MB)"
