"""Files dropped from a file manager, as Qt delivers them: a drag-enter then a drop event on the
widget under the cursor (the photo views take them on their viewport)."""
from __future__ import annotations

import os
import shutil

import pytest
from gui_helpers import SLOW_MS, open_new_session, wait_for_state
from PySide6.QtCore import QMimeData, QPointF, Qt, QUrl
from PySide6.QtGui import QDragEnterEvent, QDropEvent
from PySide6.QtWidgets import QApplication, QWidget

pytestmark = pytest.mark.gui

COPY = Qt.DropAction.CopyAction
NO_BUTTONS = Qt.MouseButton.NoButton
NO_MODS = Qt.KeyboardModifier.NoModifier


def _mime(paths=(), urls=(), text=None) -> QMimeData:
    data = QMimeData()
    if paths or urls:
        data.setUrls([QUrl.fromLocalFile(p) for p in paths] + [QUrl(u) for u in urls])
    if text is not None:
        data.setText(text)
    return data


def drop_on(target: QWidget, data: QMimeData) -> tuple[bool, bool]:
    """Deliver a drag-enter and, if accepted, a drop of ``data`` at ``target``'s centre; whether
    each was accepted."""
    centre = QPointF(target.rect().center())
    enter = QDragEnterEvent(centre, COPY, data, NO_BUTTONS, NO_MODS)
    enter.setAccepted(False)
    QApplication.sendEvent(target, enter)
    if not enter.isAccepted():
        return False, False
    drop = QDropEvent(centre, COPY, data, NO_BUTTONS, NO_MODS)
    drop.setAccepted(False)
    QApplication.sendEvent(target, drop)
    return True, drop.isAccepted()


def test_photos_dropped_on_the_welcome_page_open_a_session_vintage_first(qtbot, window, photos):
    assert window.stack.currentWidget() is window.welcome
    assert drop_on(window.welcome, _mime(paths=photos)) == (True, True)
    wait_for_state(qtbot, window)
    assert str(window.model.session.reference_path) == os.path.abspath(photos[0])
    assert str(window.model.session.moving_path) == os.path.abspath(photos[1])


def test_a_photo_dropped_on_the_moving_view_replaces_it_and_text_changes_nothing(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos)
    view = window.moving_view
    dropped = []
    view.filesDropped.connect(dropped.append)
    before = window.model.session
    drop_on(view.viewport(), _mime(text="not a file"))  # the scene may take the drag: nothing is opened
    assert dropped == [] and window.model.session is before
    copy = str(tmp_path / "modern_copy.png")
    shutil.copy(photos[1], copy)
    assert drop_on(view.viewport(), _mime(paths=[copy])) == (True, True)
    assert dropped == [[copy]]
    qtbot.waitUntil(lambda: str(window.model.session.moving_path) == copy, timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    assert window.model.photos["moving"].path == copy
    assert str(window.model.session.reference_path) == os.path.abspath(photos[0])


def test_a_photo_dropped_on_a_path_field_of_the_new_session_dialog_fills_it(qtbot, photos):
    from app.qt.dialogs import NewSessionDialog

    dlg = NewSessionDialog(lambda: os.path.dirname(photos[0]))
    qtbot.addWidget(dlg)
    ok = dlg.buttons.button(dlg.buttons.StandardButton.Ok)
    assert not ok.isEnabled()
    # a web address first: only local files count, the first of them fills the field
    assert drop_on(dlg.reference, _mime(paths=[photos[0], photos[1]], urls=["https://example.org/a.png"])) == (True, True)
    assert drop_on(dlg.moving, _mime(paths=[photos[1]])) == (True, True)
    assert dlg.paths() == (photos[0], photos[1])
    assert ok.isEnabled()
    # a drop with no local file leaves the field as it was
    assert drop_on(dlg.moving, _mime(urls=["https://example.org/b.png"])) == (True, False)
    assert dlg.paths() == (photos[0], photos[1])
