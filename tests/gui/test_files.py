"""Files: new / save / reopen, unsaved-changes prompt, missing photos, broken sessions, export."""
from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, drag, key, line, open_new_session, wait_for_state
from journey_helpers import menu_action
from PIL import Image, ImageCms
from PySide6.QtCore import Qt

from app.model import core, edits
from app.qt.dialogs import ExportChoice
from asapcore import LinePair

pytestmark = pytest.mark.gui

CTRL = Qt.KeyboardModifier.ControlModifier


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]


def test_save_with_ctrl_s_and_reopen(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    assert window.model.dirty  # a new session is unsaved work
    target = str(tmp_path / "sessions" / "mural")
    os.makedirs(os.path.dirname(target))
    asked = []
    window.ask_path = lambda kind, caption, start="", flt="": asked.append(kind) or target
    drag(window.moving_view, line(moving_point((188, 142)), moving_point((228, 142))))
    key(window.moving_view, Qt.Key.Key_S, CTRL)
    assert asked == ["save"]
    path = target + ".rephoto.json"
    assert os.path.exists(path) and not window.model.dirty
    assert window.model.path == os.path.abspath(path)
    assert window.windowTitle().startswith("mural")
    saved = window.model.session
    # reopen in the same window: the same pairs, method and photos
    window.close_session()
    assert window.stack.currentWidget() is window.welcome
    assert window.welcome.recent.count() == 1
    assert window.open_session(path)
    wait_for_state(qtbot, window)
    again = window.model.session
    assert again.line_pairs == saved.line_pairs
    assert again.method == saved.method
    assert str(again.moving_path) == os.path.abspath(photos[1])
    assert not window.model.dirty
    assert window.undo_stack.count() == 0


def test_unsaved_changes_prompt_on_close(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    answers = []
    window.ask_unsaved = lambda: answers.append(1) or "cancel"
    window.close()
    assert answers and window.isVisible()  # cancelled: still open, nothing lost
    assert window.model.session is not None
    window.ask_unsaved = lambda: "save"
    window.ask_path = lambda *a, **k: str(tmp_path / "kept.rephoto.json")
    window.close()
    assert not window.isVisible()
    assert core.load_session(tmp_path / "kept.rephoto.json").line_pairs == tuple(_pairs())


def test_a_missing_photo_is_relinked_and_the_pairs_kept(qtbot, window, photos, tmp_path):
    ref, mov = photos
    session = edits.put_pair(core.Session.new(ref, mov), _pairs()[0])
    path = tmp_path / "moved.rephoto.json"
    core.save_session(session, path)
    hidden = str(tmp_path / "elsewhere.png")
    shutil.move(mov, hidden)
    offered = []
    window.ask_locate = lambda side, text: offered.append(side) or True
    window.ask_path = lambda *a, **k: hidden
    assert window.open_session(str(path))
    assert offered == ["moving"]
    wait_for_state(qtbot, window)
    assert str(window.model.session.moving_path) == hidden
    assert window.model.session.line_pairs == session.line_pairs
    assert window.model.dirty  # the new location is unsaved work
    assert window.errors == []


def test_a_broken_session_file_is_explained_and_nothing_changes(qtbot, window, photos, tmp_path):
    bad = tmp_path / "broken.rephoto.json"
    bad.write_text('{"format": "rephoto-session", "version": 1, "reference": ')
    assert not window.open_session(str(bad))
    assert window.errors and "not valid JSON" in window.errors[-1][1]
    assert window.stack.currentWidget() is window.welcome
    # with a session open, a failed open keeps it
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    before = window.model.session
    assert not window.open_session(str(tmp_path / "nothing.rephoto.json"))
    assert window.model.session is before


def test_an_unreadable_photo_is_explained(qtbot, window, photos, tmp_path):
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a photo at all")
    window.start_session(core.Session.new(photos[0], str(junk)), None)
    qtbot.waitUntil(lambda: bool(window.errors), timeout=SLOW_MS)
    title, text = window.errors[-1]
    assert "moving" in text and "Relink" in text
    assert window.model.session is not None


def _icc_profile() -> bytes:
    return ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()


def _run_export(qtbot, window, method, choice):
    job = method(choice)
    assert job is not None
    qtbot.waitUntil(lambda: window.export_relay.outcome is not None, timeout=60000)
    qtbot.waitUntil(job.isFinished, timeout=SLOW_MS)
    return window.export_relay.outcome


def test_export_warped_photo_full_resolution_keeps_icc_and_exif(qtbot, window, photos, tmp_path):
    ref, mov = photos
    icc = _icc_profile()
    exif = Image.Exif()
    exif[0x010F] = "Rephoto test camera"  # Make
    Image.open(mov).save(mov, icc_profile=icc, exif=exif.tobytes())
    open_new_session(qtbot, window, ref, mov, line_pairs=_pairs())
    out = str(tmp_path / "warped.png")
    outcome = _run_export(qtbot, window, window.export_warped, ExportChoice(out, "warped"))
    assert outcome == ("ok", out)
    photo = core.read_image(out)
    rw, rh = Image.open(ref).size
    assert (photo.width, photo.height) == (rw, rh)  # the reference frame, full resolution
    assert photo.icc_profile == icc
    assert photo.exif is not None and b"Rephoto test camera" in photo.exif
    # the warped photo lines up with the reference where the pairs hold (exact homography pairs)
    crop = (slice(70, 300), slice(70, 420))
    a = np.asarray(Image.open(ref).convert("L"), dtype=float)[crop]
    b = np.asarray(Image.open(out).convert("L"), dtype=float)[crop]
    m = np.asarray(Image.open(mov).convert("L"), dtype=float)[crop]  # unwarped, for comparison
    aligned, unaligned = np.corrcoef(a.ravel(), b.ravel())[0, 1], np.corrcoef(a.ravel(), m.ravel())[0, 1]
    assert aligned > 0.75 and aligned > unaligned + 0.2, (aligned, unaligned)
    # JPEG with a chosen quality
    jpg = str(tmp_path / "warped.jpg")
    assert _run_export(qtbot, window, window.export_warped, ExportChoice(jpg, "warped", quality=80)) == ("ok", jpg)
    assert Image.open(jpg).format == "JPEG"


def test_export_composites(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    rw, rh = Image.open(photos[0]).size
    side = str(tmp_path / "side.png")
    outcome = _run_export(qtbot, window, window.export_composite, ExportChoice(side, "side-by-side"))
    assert outcome[0] == "ok", outcome
    assert Image.open(side).size[1] == rh and Image.open(side).size[0] >= 2 * rw
    diff = str(tmp_path / "diff.tif")
    outcome = _run_export(qtbot, window, window.export_composite, ExportChoice(diff, "difference"))
    assert outcome[0] == "ok", (outcome, window.errors)
    d = np.asarray(Image.open(diff).convert("L"), dtype=float)
    assert d[80:300, 80:420].mean() < 40  # aligned: the difference is dark where both are
    blend = str(tmp_path / "blend.png")
    assert _run_export(qtbot, window, window.export_composite, ExportChoice(blend, "blend", opacity=0.5))[0] == "ok"


def test_export_refuses_to_overwrite_an_input_and_says_so(qtbot, window, photos):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    before = open(photos[1], "rb").read()
    window.ask_overwrite = lambda path: True  # even a confirmed overwrite may not touch a photo
    assert window.export_warped(ExportChoice(photos[1], "warped")) is None  # refused before any work
    assert window.errors and "session's photos" in window.errors[-1][1]
    assert open(photos[1], "rb").read() == before


def test_export_can_be_cancelled(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    out = str(tmp_path / "never.png")
    job = window.export_warped(ExportChoice(out, "warped"))
    job.cancel()  # what the progress dialog's Cancel button does
    qtbot.waitUntil(lambda: window.export_relay.outcome is not None, timeout=SLOW_MS)
    assert window.export_relay.outcome[0] in ("cancelled", "ok")
    if window.export_relay.outcome[0] == "cancelled":
        assert not os.path.exists(out)
    qtbot.waitUntil(job.isFinished, timeout=SLOW_MS)


def test_welcome_page_new_session_from_dropped_photos(qtbot, window, photos):
    assert window.stack.currentWidget() is window.welcome
    window.welcome.photosDropped.emit(list(photos))
    wait_for_state(qtbot, window)
    assert str(window.model.session.reference_path) == os.path.abspath(photos[0])
    assert str(window.model.session.moving_path) == os.path.abspath(photos[1])


def test_settings_remember_layout_folders_and_preferences(qtbot, window, photos, tmp_path, settings):
    """Each view option has one owner (app/model/view_state.py): the comparison goes with the
    session file, the person's habits (mesh display, ...) with the application's settings."""
    from app.qt.main_window import MainWindow

    open_new_session(qtbot, window, *photos)
    menu_action(window, "View", "Comparison", "Difference").trigger()
    menu_action(window, "View", "Deformed Mesh").trigger()
    assert window.options.mode == "difference" and window.options.show_mesh is True
    window.ask_path = lambda *a, **k: str(tmp_path / "s.rephoto.json")
    assert window.save()
    saved = json.loads((tmp_path / "s.rephoto.json").read_text())
    assert saved["view"]["mode"] == "difference" and "show_mesh" not in saved["view"]
    window.close()
    assert settings.value("prefs/mode") is None  # not a preference: it is the session's
    again = MainWindow(settings=settings)
    try:
        assert again.options.show_mesh is True  # a preference comes back in a new window
        assert again.options.mode == "blend"  # the comparison comes back with its session ...
        assert again.last_folder() == str(tmp_path)
        assert again.recent_sessions() == [str(tmp_path / "s.rephoto.json")]
        menu_action(again, "File", "Open Recent", "s.rephoto.json").trigger()
        assert again.options.mode == "difference"  # ... here
        assert again.mode_combo.currentText() == "difference"
    finally:
        again.shutdown()
        again.deleteLater()


def test_an_old_session_in_checkerboard_mode_opens_in_checker_mode(qtbot, window, photos, tmp_path):
    """"checker" is the one name of that comparison (CLI, composite, GUI); old files still load."""
    path = tmp_path / "old.rephoto.json"
    core.save_session(edits.set_view(core.Session.new(*photos), {"mode": "checkerboard", "checker_px": 24}), path)
    assert window.open_session(str(path))
    assert window.options.mode == "checker" and window.options.checker_px == 24
    assert window.mode_actions["checker"].isChecked()
    assert window.checker_spin.value() == 24


def test_a_photo_dropped_on_a_view_replaces_that_photo_undoably(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    copy = str(tmp_path / "modern_copy.png")
    shutil.copy(photos[1], copy)
    window.moving_view.filesDropped.emit([copy])
    wait_for_state(qtbot, window)
    assert str(window.model.session.moving_path) == copy
    assert window.model.photos["moving"].path == copy
    window.undo()
    assert str(window.model.session.moving_path) == os.path.abspath(photos[1])
    qtbot.waitUntil(lambda: window.model.photos["moving"] is not None
                    and window.model.photos["moving"].path == os.path.abspath(photos[1]), timeout=SLOW_MS)


def test_export_dialog_choices(qtbot, tmp_path):
    from app.qt.dialogs import ExportDialog

    dlg = ExportDialog(str(tmp_path / "out.png"), composite=False)
    qtbot.addWidget(dlg)
    dlg.format.setCurrentText("JPEG")
    dlg.quality.setValue(77)
    c = dlg.choice()
    assert c.path.endswith("out.jpg") and c.quality == 77 and c.what == "warped" and not c.transparent
    comp = ExportDialog(str(tmp_path / "c.tif"), composite=True)
    qtbot.addWidget(comp)
    assert comp.format.currentText() == "TIFF"
    comp.what.setCurrentText("difference")
    assert comp.choice().what == "difference"


@pytest.mark.parametrize("name, label, alpha", [("a.jpeg", "JPEG", False), ("a.JPG", "JPEG", False),
                                                ("a.tiff", "TIFF", True), ("a.png", "PNG", True)])
def test_the_export_dialog_knows_every_ending_of_the_cores_format_list(qtbot, tmp_path, name, label, alpha):
    """The proposed file's ending picks its format by the core's list (asapcore.io.formats), and the
    transparency box is offered exactly where the format holds an alpha channel."""
    from app.qt.dialogs import ExportDialog

    dlg = ExportDialog(str(tmp_path / name), composite=False)
    qtbot.addWidget(dlg)
    assert dlg.format.currentText() == label
    assert dlg.transparent.isEnabled() is alpha


def test_an_unexpected_error_saves_the_work_and_says_so(qtbot, window, photos, tmp_path, monkeypatch):
    import sys

    from app.model.recovery import RecoveryStore
    from app.qt import gui

    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    shown = []
    monkeypatch.setattr("PySide6.QtWidgets.QMessageBox.critical", lambda *a: shown.append(a[2]))
    monkeypatch.setattr(sys, "excepthook", sys.excepthook)
    gui._install_excepthook(window)
    try:
        raise RuntimeError("boom")
    except RuntimeError:
        sys.excepthook(*sys.exc_info())
    recovery = window.autosave.store.recovery_path  # the window's own file, offered back after a crash
    assert shown and "boom" in shown[0] and str(recovery) in shown[0]
    assert RecoveryStore.read(type("O", (), {"recovery": recovery})).line_pairs == tuple(_pairs())
