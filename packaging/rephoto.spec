# PyInstaller spec: a one-folder bundle holding the GUI and the CLI as one `rephoto` executable.
# Build with packaging/build_bundle.sh (or: pyinstaller --noconfirm packaging/rephoto.spec from the repo root).
import sys
from pathlib import Path

from PyInstaller.utils.hooks import collect_submodules, copy_metadata

ROOT = Path(SPECPATH).resolve().parent
sys.path.insert(0, str(ROOT))  # so that collect_submodules sees the repository's app/ and asapcore/

# Python modules the app never imports but that hooks or optional imports would drag in.
EXCLUDES = [
    "tkinter", "_tkinter", "matplotlib", "IPython", "pytest", "pytestqt", "importlinter", "grimp",
    "setuptools", "pkg_resources", "pip", "wheel", "PyInstaller", "pydoc_data", "unittest.mock",
    # PySide6 modules beyond the widgets stack (PySide6-Essentials ships them; the app uses none)
    "PySide6.QtQml", "PySide6.QtQuick", "PySide6.QtQuickWidgets", "PySide6.QtQuickControls2",
    "PySide6.QtQuickTest", "PySide6.QtNetwork", "PySide6.QtSql", "PySide6.QtXml", "PySide6.QtPrintSupport",
    "PySide6.QtDesigner", "PySide6.QtHelp", "PySide6.QtUiTools", "PySide6.QtConcurrent", "PySide6.QtDBus",
    "PySide6.QtTest", "PySide6.QtStateMachine", "PySide6.QtSvgWidgets",
    # scipy parts the solver and renderer do not use
    "scipy.io.matlab", "scipy.datasets", "scipy.odr", "scipy._lib.array_api_compat.torch",
    "scipy._lib.array_api_compat.dask", "scipy._lib.array_api_compat.cupy",
]

# Qt plugins: only what a desktop photo app uses.  The hooks collect every plugin of a kind, and then
# every library those plugins need (GTK for the gtk3 theme, QtNetwork and Kerberos for VNC, EGL/KMS
# for eglfs), so the filter works where the plugins are chosen, before their libraries are analysed.
KEEP_PLUGINS = {
    "platforms": {"libqxcb", "libqwayland", "libqoffscreen", "libqminimal"},
    "platformthemes": {"libqxdgdesktopportal"},
    "imageformats": {"libqsvg", "libqjpeg", "libqico"},
    "egldeviceintegrations": set(),
}
try:
    from PyInstaller.utils.hooks.qt import QtLibraryInfo

    _collect_plugins = QtLibraryInfo.collect_plugins

    def _chosen_plugins(self, plugin_type):
        found = _collect_plugins(self, plugin_type)
        keep = KEEP_PLUGINS.get(plugin_type)
        if keep is None:
            return found
        return [(src, dst) for src, dst in found if Path(src).name.split(".")[0] in keep]

    QtLibraryInfo.collect_plugins = _chosen_plugins
except (ImportError, AttributeError):  # another PyInstaller: a bigger bundle, still a working one
    print("rephoto.spec: cannot filter Qt plugins with this PyInstaller; the bundle keeps them all")

# the bundled libraries' metadata and licence texts (their .dist-info folders), which their licences
# ask a redistributor to pass on
LICENCES = [m for d in ("PySide6_Essentials", "shiboken6", "numpy", "scipy", "opencv-contrib-python-headless",
                        "cholespy", "Pillow", "tifffile", "threadpoolctl") for m in copy_metadata(d)]

a = Analysis(
    [str(ROOT / "packaging" / "rephoto_main.py")],
    pathex=[str(ROOT)],
    # the resources at the place app/assets.py looks for them through importlib.resources
    datas=[(str(ROOT / "resources"), "app/resources")] + LICENCES,
    # imports by name that the analysis cannot see: asapcore loads some modules on first use, and
    # cholespy its extension (without which the solver quietly falls back to the slower SuperLU)
    hiddenimports=(collect_submodules("asapcore") + collect_submodules("app")
                   + ["PySide6.QtSvg", "cholespy._cholespy_core"]),
    excludes=EXCLUDES,
    noarchive=False,
)
# Qt's own translations: the app is in English only
a.datas = [d for d in a.datas if not d[0].replace("\\", "/").startswith("PySide6/Qt/translations/")]
pyz = PYZ(a.pure)
exe = EXE(pyz, a.scripts, [], exclude_binaries=True, name="rephoto", console=True, strip=False, upx=False)
coll = COLLECT(exe, a.binaries, a.datas, strip=False, upx=False, name="rephoto")
