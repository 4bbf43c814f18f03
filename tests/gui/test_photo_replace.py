"""Replacing a photo (File > Relink, or a photo dropped on a view) solves with the new photo only.

The audit's fault: the relink is an edit of the session, the edit asks for a solve at once, and
the new photo was still being read, so the first solve paired the new session (its path) with the
old photo's pixels and size; the overlay of the wrong photo flashed up before the right one.
"""
from __future__ import annotations

import os

import cv2
import pytest
from conftest import moving_point
from gui_helpers import SLOW_MS, open_new_session, wait_for_state
from journey_helpers import menu_action
from test_drops import _mime, drop_on

from asapcore import LinePair

pytestmark = pytest.mark.gui


def _pairs():
    return [LinePair(moving=(moving_point(a), moving_point(b)), reference=(a, b), id=i)
            for i, (a, b) in enumerate([((40, 60), (440, 60)), ((60, 80), (60, 306)), ((20, 345), (460, 345))], 1)]


def _bigger_copy(src: str, dst: str) -> tuple[int, int]:
    """``src`` scaled by 1.25 into ``dst``: another photo of the place, of another size."""
    img = cv2.imread(src, cv2.IMREAD_COLOR)
    assert img is not None
    h, w = img.shape[:2]
    big = cv2.resize(img, (w * 5 // 4, h * 5 // 4), interpolation=cv2.INTER_AREA)
    cv2.imwrite(dst, big)
    return big.shape[1], big.shape[0]


def _record_requests(window) -> list[tuple[str, tuple[int, int]]]:
    """Every request handed to the solver from now on: (the session's moving path, the size of the
    moving photo it carries)."""
    seen: list[tuple[str, tuple[int, int]]] = []
    submit = window.live._submit

    def spy(request):
        seen.append((os.path.abspath(str(request.session.moving_path)), tuple(request.moving_size)))
        submit(request)

    window.live._submit = spy
    return seen


def _check_only_new_photo_solved(seen, old_path, old_size, new_path, new_size):
    assert seen, "the replaced photo was never solved"
    after = [(p, s) for p, s in seen if p == new_path]
    assert after, f"no solve of the new photo among {seen}"
    assert all(s == new_size for _, s in after), (
        f"a solve of the new session carried the old photo ({old_size}) instead of the new one "
        f"({new_size}): {seen}")
    assert all(p == old_path for p, s in seen if s == old_size), seen


def test_relinking_the_moving_photo_from_the_file_menu_never_solves_with_the_old_photo(
        qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    old = window.model.photos["moving"]
    old_path, old_size = os.path.abspath(photos[1]), (old.width, old.height)
    new_path = str(tmp_path / "modern_bigger.png")
    new_size = _bigger_copy(photos[1], new_path)
    window.ask_path = lambda kind, caption, start="", flt="": new_path
    seen = _record_requests(window)
    menu_action(window, "File", "Relink Moving Photo").trigger()
    qtbot.waitUntil(lambda: window.model.photos["moving"] is not None
                    and window.model.photos["moving"].path == new_path, timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    assert window.model.result.ok
    _check_only_new_photo_solved(seen, old_path, old_size, new_path, new_size)
    # the undo goes back to the old photo, again without a solve of the mixed state
    seen.clear()
    window.act_undo.trigger()
    qtbot.waitUntil(lambda: window.model.photos["moving"] is not None
                    and os.path.abspath(window.model.photos["moving"].path) == old_path, timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    assert seen and all(s == old_size for p, s in seen if p == old_path), seen
    assert all(p == new_path for p, s in seen if s == new_size), seen


def test_a_photo_dropped_on_the_moving_view_never_solves_with_the_old_photo(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    old = window.model.photos["moving"]
    old_path, old_size = os.path.abspath(photos[1]), (old.width, old.height)
    new_path = str(tmp_path / "modern_bigger.png")
    new_size = _bigger_copy(photos[1], new_path)
    seen = _record_requests(window)
    assert drop_on(window.moving_view.viewport(), _mime(paths=[new_path])) == (True, True)
    # the new photo is read on a thread and handed over through the event loop, which has not run
    # yet: the session names the new photo, the old one is still shown, and nothing may export
    # (or solve) that mixture
    assert window.model.photos["moving"].path == old.path
    assert os.path.abspath(str(window.model.session.moving_path)) == new_path
    assert not window.act_export.isEnabled() and not window.act_export_comp.isEnabled()
    qtbot.waitUntil(lambda: window.model.photos["moving"] is not None
                    and window.model.photos["moving"].path == new_path, timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    _check_only_new_photo_solved(seen, old_path, old_size, new_path, new_size)
    assert window.act_export.isEnabled()


def _scaled_copy(src: str, dst: str, factor: float) -> tuple[int, int]:
    img = cv2.imread(src, cv2.IMREAD_COLOR)
    assert img is not None
    h, w = img.shape[:2]
    out = cv2.resize(img, (round(w * factor), round(h * factor)), interpolation=cv2.INTER_AREA)
    cv2.imwrite(dst, out)
    return out.shape[1], out.shape[0]


def test_a_photo_replaced_by_the_same_picture_at_half_size_carries_its_pairs_along(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    before = window.model.session
    old = window.model.photos["moving"]
    half = str(tmp_path / "modern_half.png")
    new_size = _scaled_copy(photos[1], half, 0.5)
    asked = []
    window.ask_rescale = lambda side, o, n: asked.append((side, o, n)) or True
    window.ask_path = lambda kind, caption, start="", flt="": half
    seen = []
    submit = window.live._submit

    def spy(request):
        seen.append((str(request.session.moving_path), request.session.line_pairs[0].moving, request.moving_size))
        submit(request)

    window.live._submit = spy
    menu_action(window, "File", "Relink Moving Photo").trigger()
    qtbot.waitUntil(lambda: window.model.photos["moving"].path == half, timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    assert asked == [("moving", (old.width, old.height), new_size)]
    s = window.model.session
    for a, b in zip(before.line_pairs, s.line_pairs, strict=True):
        for p, q in zip(a.moving, b.moving, strict=True):  # the same picture point, in the new photo's pixels
            assert q[0] == pytest.approx((p[0] + 0.5) * new_size[0] / old.width - 0.5)
            assert q[1] == pytest.approx((p[1] + 0.5) * new_size[1] / old.height - 0.5)
        assert a.reference == b.reference
    assert window.model.result.ok and not window.model.result.error
    # every solve of the new photo had the moved pairs: no solve of the unmoved ones in between
    assert seen and all(m == s.line_pairs[0].moving and size == new_size for path, m, size in seen if path == half), seen
    # two steps, each undone alone, and undoing asks nothing
    assert window.act_undo.text().replace("&", "") == "Undo Scale the pairs to the new moving photo"
    window.act_undo.trigger()
    assert window.model.session.line_pairs == before.line_pairs and str(window.model.session.moving_path) == half
    window.act_undo.trigger()
    qtbot.waitUntil(lambda: os.path.abspath(window.model.photos["moving"].path) == os.path.abspath(photos[1]),
                    timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    assert window.model.session.line_pairs == before.line_pairs
    assert len(asked) == 1


def test_no_keeps_the_pairs_where_they_were_and_another_picture_is_not_asked_about(qtbot, window, photos, tmp_path):
    open_new_session(qtbot, window, *photos, line_pairs=_pairs())
    before = window.model.session
    asked = []
    window.ask_rescale = lambda side, o, n: asked.append(side) or False
    half = str(tmp_path / "modern_half.png")
    _scaled_copy(photos[1], half, 0.5)
    window.ask_path = lambda *a, **k: half
    menu_action(window, "File", "Relink Moving Photo").trigger()
    qtbot.waitUntil(lambda: window.model.photos["moving"].path == half, timeout=SLOW_MS)
    wait_for_state(qtbot, window)
    assert asked == ["moving"] and window.model.session.line_pairs == before.line_pairs
    # a picture of another shape (a crop) is not the same picture: a word in the status bar, no question
    img = cv2.imread(photos[1], cv2.IMREAD_COLOR)
    assert img is not None
    crop = str(tmp_path / "modern_crop.png")
    cv2.imwrite(crop, img[:, : img.shape[1] // 2])
    window.ask_path = lambda *a, **k: crop
    said = []
    window.statusBar().messageChanged.connect(said.append)
    menu_action(window, "File", "Relink Moving Photo").trigger()
    qtbot.waitUntil(lambda: window.model.photos["moving"].path == crop, timeout=SLOW_MS)
    assert asked == ["moving"]
    assert any("not the old one" in m for m in said), said
