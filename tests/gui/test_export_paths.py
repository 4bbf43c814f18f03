"""File > Export and ``rephoto warp`` / ``rephoto composite`` are one path (issue 9): the same
session gives the same pixels and the same metadata, whichever way it is exported.

The session's photos carry distinct ICC profiles and EXIF, and the moving one is 16-bit, so a
difference in bit depth, rounding, alpha or metadata between the two paths shows here."""
from __future__ import annotations

import io
import os

import numpy as np
import pytest
from data_gen.sessions import MOVING_MAKE, REFERENCE_MAKE, make_session
from gui_helpers import SLOW_MS, wait_for_state
from journey_helpers import fill_file_dialog, menu_action, on_next_modal, press_button
from PIL import Image
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QCheckBox, QComboBox, QDoubleSpinBox, QLineEdit, QPushButton

from asapcore import cli
from asapcore.io.photos import read_image

pytestmark = pytest.mark.gui


def _make(exif):
    e = Image.Exif()
    e.load(exif)
    return e.get(0x010F)


def _open_from_the_menu(qtbot, win, path):
    state = on_next_modal(lambda dlg: fill_file_dialog(dlg, path))
    menu_action(win, "File", "Open Session").trigger()
    qtbot.waitUntil(lambda: state["seen"] is not None, timeout=SLOW_MS)
    if state["error"]:
        raise state["error"]
    qtbot.waitUntil(lambda: win.model.ready and win.model.path == os.path.abspath(path), timeout=SLOW_MS)
    wait_for_state(qtbot, win)  # its warp on screen: the export actions are enabled
    assert win.act_export.isEnabled()


def _export_from_the_menu(qtbot, win, entry, out, fmt, kind=None):
    """File > ``entry``: the format, kind and file name chosen in the dialog's widgets, then Export."""

    def fill(dlg):
        combos = dlg.findChildren(QComboBox)
        [c for c in combos if c.findText("JPEG") >= 0][0].setCurrentText(fmt)
        if kind is not None:
            [c for c in combos if c.findText("checker") >= 0][0].setCurrentText(kind)
            dlg.findChild(QDoubleSpinBox).setValue(0.5)
        box = dlg.findChild(QCheckBox)
        assert kind is not None or fmt == "JPEG" or box.isChecked()  # transparent outside by default
        edit = [e for e in dlg.findChildren(QLineEdit) if e.isVisible() and e.text().endswith(os.path.splitext(out)[1])]
        edit[0].setText(out)
        press_button(dlg, "Export")

    win.export_relay = None  # the export about to start makes a new relay: only its outcome counts
    state = on_next_modal(fill)
    menu_action(win, "File", entry).trigger()
    qtbot.waitUntil(lambda: state["seen"] is not None, timeout=SLOW_MS)
    if state["error"]:
        raise state["error"]
    qtbot.waitUntil(lambda: win.export_relay is not None and win.export_relay.outcome is not None, timeout=60000)
    return win.export_relay.outcome


def _same(gui_path, cli_path):
    g, c = read_image(gui_path), read_image(cli_path)
    assert g.pixels.dtype == c.pixels.dtype and g.pixels.shape == c.pixels.shape
    assert np.array_equal(g.pixels, c.pixels), f"{gui_path}: {np.abs(g.pixels.astype(int) - c.pixels).max()} levels apart"
    assert g.icc_profile == c.icc_profile and g.icc_profile is not None
    assert g.exif == c.exif and g.exif is not None
    return g


@pytest.mark.parametrize("fmt, suffix", [("PNG", ".png"), ("TIFF", ".tif"), ("JPEG", ".jpg")])
def test_the_menu_and_the_command_line_export_the_same_file(qtbot, window, tmp_path, fmt, suffix):
    session = str(make_session(tmp_path))
    moving, reference = read_image(tmp_path / "modern.tif"), read_image(tmp_path / "vintage.png")
    _open_from_the_menu(qtbot, window, session)

    warped_gui, warped_cli = str(tmp_path / f"gui_warped{suffix}"), str(tmp_path / f"cli_warped{suffix}")
    assert _export_from_the_menu(qtbot, window, "Export Warped Photo", warped_gui, fmt) == ("ok", warped_gui), \
        window.errors
    err = io.StringIO()
    assert cli.main(["warp", session, "-o", warped_cli], io.StringIO(), err) == 0, err.getvalue()
    photo = _same(warped_gui, warped_cli)
    assert photo.icc_profile == moving.icc_profile and _make(photo.exif) == MOVING_MAKE
    if fmt == "JPEG":
        assert photo.pixels.dtype == np.uint8 and photo.pixels.shape[2] == 3
    else:  # 16 bits kept, transparent where the warped photo does not reach
        assert photo.pixels.dtype == np.uint16 and photo.pixels.shape[2] == 4
        assert 0 < (photo.pixels[..., 3] == 0).mean() < 0.5

    comp_gui, comp_cli = str(tmp_path / f"gui_checker{suffix}"), str(tmp_path / f"cli_checker{suffix}")
    assert _export_from_the_menu(qtbot, window, "Export Composite", comp_gui, fmt, "checker") == ("ok", comp_gui), \
        window.errors
    assert cli.main(["composite", session, "-o", comp_cli, "--mode", "checker"], io.StringIO(), err) == 0, \
        err.getvalue()
    photo = _same(comp_gui, comp_cli)
    assert photo.icc_profile == reference.icc_profile and _make(photo.exif) == REFERENCE_MAKE
    assert photo.pixels.dtype == (np.uint8 if fmt == "JPEG" else np.uint16)
    assert not window.errors


def _filters_of_a_browse(qtbot, win, entry, find_browse):
    """Open File > ``entry``, click the Browse button ``find_browse(dialog)`` finds, and return the
    name filters and the chosen one of the file dialog it opens (both dialogs are then closed)."""
    seen = {}

    def outer(dlg):
        seen["outer"] = dlg

        def inner_handler(fd):
            assert fd.objectName() == "file_dialog"
            seen["filters"] = list(fd.nameFilters())
            fd.reject()

        seen["inner"] = on_next_modal(inner_handler, besides=dlg)
        QTimer.singleShot(0, find_browse(dlg).click)  # the nested, modal file dialog

        def close_when_done():
            if "filters" in seen:
                dlg.reject()
            else:
                QTimer.singleShot(25, close_when_done)

        QTimer.singleShot(25, close_when_done)

    state = on_next_modal(outer)
    menu_action(win, "File", entry).trigger()
    qtbot.waitUntil(lambda: state["seen"] is not None and "filters" in seen, timeout=SLOW_MS)
    for s in (state, seen["inner"]):
        if s["error"]:
            raise s["error"]
    return seen


def _suffixes(filters):
    return {w[1:] for f in filters for w in f[f.find("(") + 1 : f.rfind(")")].split() if w != "*"}


def test_the_dialogs_offer_exactly_the_formats_the_core_reads_and_writes(qtbot, window, tmp_path):
    from asapcore.io.formats import READ_SUFFIXES, WRITE_FORMATS, WRITE_SUFFIXES

    def browse(dlg):
        return [b for b in dlg.findChildren(QPushButton) if "Browse" in b.text() and b.isVisible()][0]

    seen = _filters_of_a_browse(qtbot, window, "New Session", browse)
    offered = _suffixes(seen["filters"][:1])  # the photo filter (the next one is "All files")
    assert offered == set(READ_SUFFIXES) and ".bmp" not in offered and ".webp" not in offered
    assert seen["filters"][1:] == ["All files (*)"]
    for suffix in offered:  # and each opens: a photo of that ending, written by Pillow
        path = tmp_path / f"p{suffix}"
        Image.fromarray(np.full((6, 8, 3), 90, np.uint8)).convert("1" if suffix == ".pbm" else "RGB").save(
            path, format={".jpg": "JPEG", ".jpeg": "JPEG", ".png": "PNG", ".tif": "TIFF", ".tiff": "TIFF"}.get(suffix, "PPM"))
        assert read_image(path).pixels.shape[:2] == (6, 8), suffix

    session = str(make_session(tmp_path))
    _open_from_the_menu(qtbot, window, session)
    seen = _filters_of_a_browse(qtbot, window, "Export Warped Photo", browse)
    combo = [c for c in seen["outer"].findChildren(QComboBox) if c.findText("JPEG") >= 0][0]
    labels = [combo.itemText(k) for k in range(combo.count())]
    assert labels == [f.label for f in WRITE_FORMATS]
    assert seen["filters"] == ["PNG (*.png)"]  # the format chosen (PNG first), with every ending it has
    assert _suffixes(seen["filters"]) <= set(WRITE_SUFFIXES)
