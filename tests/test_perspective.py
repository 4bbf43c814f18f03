"""Perspective correction of one photo: checked against a keystone made by a known homography."""
from __future__ import annotations

import json

import numpy as np
import pytest

from app.model import edits
from asapcore import Grid, LinePair, Warper
from asapcore.io.session import FORMAT_VERSION, SessionError, load, save
from asapcore.perspective import correct as P
from asapcore.perspective.keystone import facade, facade_lines, keystone
from asapcore.perspective.linefind import propose
from asapcore.perspective.upright import apply_homography, upright_homography
from asapcore.rendering.framing import Framing, PixelRect, largest_rectangle, output_rect

W, H = 800, 600


@pytest.fixture(scope="module")
def leaning():
    """A facade photographed by a camera tilted up by 15 degrees: verticals converge upwards."""
    return keystone(facade(1600, 1200), (W, H), pitch=-15)


def true_segments(ks, kind):
    """The facade's own vertical (or horizontal) edges as they appear in the leaning photo."""
    vert, horiz = facade_lines(1600, 1200)
    seg = vert if kind == "vertical" else horiz
    a = apply_homography(ks.to_photo, seg[:, :2])
    b = apply_homography(ks.to_photo, seg[:, 2:])
    out = np.c_[a, b]
    inside = (out[:, 0::2].min(1) > 2) & (out[:, 0::2].max(1) < W - 3) & (out[:, 1::2].min(1) > 2) & (out[:, 1::2].max(1) < H - 3)
    return out[inside]


def angles_deg(transform, seg, kind):
    p = transform(seg[:, :2])
    q = transform(seg[:, 2:])
    d = q - p
    if kind == "vertical":
        return np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    return np.degrees(np.arctan2(-d[:, 1], d[:, 0]))


# --- largest rectangle: exact against brute force ------------------------------------------------


def brute_force(mask, aspect=None):
    rows, cols = mask.shape
    s = np.zeros((rows + 1, cols + 1), int)
    s[1:, 1:] = np.cumsum(np.cumsum(mask, 0), 1)
    best = 0
    for y0 in range(rows):
        for y1 in range(y0 + 1, rows + 1):
            widths = range(1, cols + 1) if aspect is None else [int(np.floor(aspect * (y1 - y0) + 0.5))]
            for w in widths:
                if w < 1 or w > cols:
                    continue
                for x0 in range(cols - w + 1):
                    x1 = x0 + w
                    if s[y1, x1] - s[y0, x1] - s[y1, x0] + s[y0, x0] == w * (y1 - y0):
                        best = max(best, w * (y1 - y0))
    return best


@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize("aspect", [None, 1.0, 1.5, 0.7])
def test_largest_rectangle_is_the_largest(seed, aspect):
    rng = np.random.default_rng(seed)
    if seed % 2:
        mask = rng.random((9, 11)) > 0.25
    else:  # a warped-frame-like blob: a random convex quadrilateral, rasterised
        import cv2

        pts = np.array([[rng.integers(0, 4), rng.integers(0, 4)], [rng.integers(8, 12), rng.integers(0, 4)],
                        [rng.integers(8, 12), rng.integers(6, 10)], [rng.integers(0, 4), rng.integers(6, 10)]], np.int32)
        m = np.zeros((10, 12), np.uint8)
        cv2.fillPoly(m, [pts], 1)
        mask = m.astype(bool)
    rect = largest_rectangle(mask, aspect)
    best = brute_force(mask, aspect)
    if best == 0:
        assert rect is None
        return
    assert rect.area == best
    assert mask[rect.y0:rect.y1, rect.x0:rect.x1].all()
    if aspect is not None:
        assert rect.width == int(np.floor(aspect * rect.height + 0.5))


def test_largest_rectangle_of_nothing_is_none():
    assert largest_rectangle(np.zeros((4, 5), bool)) is None
    assert largest_rectangle(np.ones((4, 5), bool)) == PixelRect(0, 0, 5, 4)


# --- the correction against the known homography ---------------------------------------------------


def test_quick_action_makes_the_true_verticals_vertical(leaning):
    suggestions = propose(leaning.photo)
    lines = P.quick_lines(suggestions, "verticals", range(1, 100))
    assert len(lines) >= 5 and all(ln.kind == "vertical" for ln in lines)
    warp = P.solve(lines, Warper(Grid.for_image(W, H, cells=60), 1.0, 1e-3), W, H)
    held_out = true_segments(leaning, "vertical")
    before = np.abs(angles_deg(lambda p: p, held_out, "vertical"))
    after = np.abs(angles_deg(warp, held_out, "vertical"))
    assert before.max() > 5  # the photo really leans
    # held-out edges far from every constraint (the frame's top corners) keep up to ~2 degrees
    assert after.max() < 2.5 and np.sqrt(np.mean(after**2)) < 1.0
    assert np.sqrt(np.mean(after**2)) < 0.25 * np.sqrt(np.mean(before**2))
    assert len(warp.folded_cells) == 0
    area = np.prod(np.subtract(warp.bounds()[2:], warp.bounds()[:2]))
    assert 0.5 < area / (W * H) < 2  # no collapse (the engine holds the scale)


def test_constrained_verticals_are_exactly_vertical(leaning):
    segs = true_segments(leaning, "vertical")[::5]
    lines = [LinePair(((s[0], s[1]), (s[2], s[3])), kind="vertical", id=k) for k, s in enumerate(segs)]
    warp = P.solve(lines, Warper(Grid.for_image(W, H, cells=60), 1.0, 1e-3), W, H)
    assert np.abs(angles_deg(warp, segs, "vertical")).max() < 0.01
    assert set(warp.residuals) == set(range(len(segs)))


def test_the_homography_recovers_the_camera_tilt(leaning):
    segs = true_segments(leaning, "vertical")
    lines = [LinePair(((s[0], s[1]), (s[2], s[3])), kind="vertical", id=k) for k, s in enumerate(segs)]
    Hm = upright_homography(lines, W, H)
    assert Hm.angles[0] == pytest.approx(15.0, abs=0.05)
    assert np.abs(angles_deg(Hm, segs, "vertical")).max() < 0.01
    # equals the truth up to scale and shift along each axis: compare on a lattice of points
    pts = np.stack(np.meshgrid(np.linspace(0, W - 1, 9), np.linspace(0, H - 1, 7)), -1).reshape(-1, 2)
    a, b = Hm(pts), apply_homography(leaning.to_front, pts)
    for k in range(2):
        A = np.c_[b[:, k], np.ones(len(b))]
        coef, *_ = np.linalg.lstsq(A, a[:, k], rcond=None)
        assert np.abs(A @ coef - a[:, k]).max() < 0.05


def test_aaap_follows_the_true_homography_closely(leaning):
    segs_v = true_segments(leaning, "vertical")
    segs_h = true_segments(leaning, "horizontal")
    lines = [LinePair(((s[0], s[1]), (s[2], s[3])), kind="vertical", id=f"v{k}") for k, s in enumerate(segs_v[::3])]
    lines += [LinePair(((s[0], s[1]), (s[2], s[3])), kind="horizontal", id=f"h{k}") for k, s in enumerate(segs_h[::3])]
    warp = P.solve(lines, Warper(Grid.for_image(W, H, cells=60), 1.0, 1e-4), W, H)
    pts = np.stack(np.meshgrid(np.linspace(50, W - 50, 9), np.linspace(50, H - 50, 7)), -1).reshape(-1, 2)
    a, b = warp(pts), apply_homography(leaning.to_front, pts)
    miss = []
    for k in range(2):
        A = np.c_[b[:, k], np.ones(len(b))]
        coef, *_ = np.linalg.lstsq(A, a[:, k], rcond=None)
        miss.append(A @ coef - a[:, k])
    rms = float(np.sqrt(np.mean(np.square(miss))))
    assert rms < 0.01 * max(W, H)  # within 1 % of the photo of the perspective truth


def test_crop_has_no_empty_pixel_and_is_maximal(leaning):
    lines = P.quick_lines(propose(leaning.photo), "both", range(1, 100))
    grid = Grid.for_image(W, H, cells=60)
    warp = P.solve(lines, Warper(grid, 1.0, 1e-3), W, H)
    fit = P.correct(leaning.photo, warp, Framing("fit"))
    crop = P.correct(leaning.photo, warp, Framing("crop"))
    assert crop.mask.all()
    # brute force on the fit render's own mask, at a coarse step of the possible edges
    rect = crop.rect
    m = fit.mask
    ox, oy = fit.rect.x0, fit.rect.y0
    assert m[rect.y0 - oy:rect.y1 - oy, rect.x0 - ox:rect.x1 - ox].all()
    for side in range(4):  # no side can move out by one pixel and stay full
        x0, y0, x1, y1 = rect.x0 - ox, rect.y0 - oy, rect.x1 - ox, rect.y1 - oy
        grown = [(x0 - 1, y0, x1, y1), (x0, y0 - 1, x1, y1), (x0, y0, x1 + 1, y1), (x0, y0, x1, y1 + 1)][side]
        gx0, gy0, gx1, gy1 = grown
        if gx0 < 0 or gy0 < 0 or gx1 > m.shape[1] or gy1 > m.shape[0]:
            continue
        assert not m[gy0:gy1, gx0:gx1].all()
    # and no rectangle in the mask is larger (exact sweep checked against brute force above)
    assert largest_rectangle(m).area == rect.area
    kept = P.correct(leaning.photo, warp, Framing("crop", keep_aspect=True))
    assert kept.mask.all() and abs(kept.rect.width / kept.rect.height - W / H) < 0.01
    assert kept.rect.area <= rect.area
    assert P.correct(leaning.photo, warp, Framing("keep")).rect == PixelRect(0, 0, W, H)


def test_live_crop_has_no_empty_pixel_and_is_near_the_largest(leaning):
    lines = P.quick_lines(propose(leaning.photo), "verticals", range(1, 100))
    warp = P.solve(lines, Warper(Grid.for_image(W, H, cells=60), 1.0, 1e-3), W, H)
    fit = P.correct(leaning.photo, warp, Framing("fit"))
    exact = P.correct(leaning.photo, warp, Framing("crop")).rect
    for scale in (0.25, 0.5, 1.0):
        live = output_rect(warp, W, H, Framing("crop"), step=warp.grid.cell_size, scale=scale)
        ox, oy = fit.rect.x0, fit.rect.y0
        assert fit.mask[live.y0 - oy:live.y1 - oy, live.x0 - ox:live.x1 - ox].all()  # as the renderer sees it
        assert live.area > 0.9 * exact.area


def test_converging_verticals_with_a_free_border_do_not_collapse(leaning):
    """The engine's no-collapse rule, as this mode relies on it: with and without a person's pin."""
    segs = true_segments(leaning, "vertical")[::6]
    lines = [LinePair(((s[0], s[1]), (s[2], s[3])), kind="vertical", id=k) for k, s in enumerate(segs)]
    grid = Grid.for_image(W, H, cells=40)
    for extra in ([], [P.pinned_point((200.0, 400.0), "pin")]):
        warp = P.solve(lines + extra, Warper(grid, 1.0, 1e-3), W, H)
        x0, y0, x1, y1 = warp.bounds()
        assert 0.5 < (x1 - x0) * (y1 - y0) / (W * H) < 2
        assert len(warp.folded_cells) == 0
        assert np.abs(angles_deg(warp, segs, "vertical")).max() < 0.01
        if extra:
            np.testing.assert_allclose(warp(np.array([[200.0, 400.0]])), [[200.0, 400.0]], atol=1e-5)


def test_dragged_line_and_pinned_point_do_what_they_say():
    grid = Grid.for_image(W, H, cells=40)
    line = P.dragged_line(((100, 100), (100, 400)), 1)
    assert line.reference == line.moving and line.kind == "flexible"
    moved = LinePair(line.moving, ((120, 100), (120, 400)), kind="flexible", id=1)
    pin = P.pinned_point((600, 300), 2)
    warp = P.solve([moved, pin], Warper(grid, 1.0, 1e-3), W, H)
    np.testing.assert_allclose(warp(np.array([[100.0, 100.0], [100, 400], [600, 300]])),
                               [[120, 100], [120, 400], [600, 300]], atol=1e-5)


# --- session, CLI ------------------------------------------------------------------------------------


def test_perspective_session_round_trip(tmp_path, leaning):
    import cv2

    photo = tmp_path / "leaning.png"
    cv2.imwrite(str(photo), leaning.photo[:, :, ::-1])
    s = P.new_session(photo)
    s = edits.put_pair(s, LinePair(((10, 10), (12, 300)), kind="vertical", id=1))
    s = edits.put_pair(s, P.pinned_point((5, 5), 2))
    from dataclasses import replace

    s = replace(s, framing=Framing("crop", keep_aspect=True))
    save(s, tmp_path / "p.rephoto.json")
    data = json.loads((tmp_path / "p.rephoto.json").read_text())
    assert data["version"] == FORMAT_VERSION == 2 and data["mode"] == "perspective"
    assert data["reference"] == data["moving"] == {"path": "leaning.png"}
    assert data["framing"] == {"mode": "crop", "keep_aspect": True}
    back = load(tmp_path / "p.rephoto.json")
    assert back == s and back.mode == "perspective" and back.reference_path == back.moving_path
    # relinking the one photo moves both roles
    other = tmp_path / "moved.png"
    other.write_bytes(photo.read_bytes())
    assert edits.relink(s, "moving", other).reference_path == other


def test_version_1_files_are_rephoto_sessions(tmp_path):
    data = {"format": "rephoto-session", "version": 1, "reference": {"path": "a.png"}, "moving": {"path": "b.png"}}
    (tmp_path / "old.rephoto").write_text(json.dumps(data))
    s = load(tmp_path / "old.rephoto")
    assert s.mode == "rephoto" and s.reference_path.name == "a.png" and s.moving_path.name == "b.png"


def test_bad_mode_and_framing_are_named(tmp_path):
    base = {"format": "rephoto-session", "version": 2, "moving": {"path": "b.png"}}
    (tmp_path / "a.rephoto").write_text(json.dumps({**base, "mode": "panorama"}))
    with pytest.raises(SessionError, match="mode: expected one of rephoto, perspective"):
        load(tmp_path / "a.rephoto")
    (tmp_path / "b.rephoto").write_text(json.dumps({**base, "mode": "perspective", "framing": {"mode": "zoom"}}))
    with pytest.raises(SessionError, match="framing.mode"):
        load(tmp_path / "b.rephoto")
    (tmp_path / "c.rephoto").write_text(json.dumps({**base, "mode": "perspective"}))
    s = load(tmp_path / "c.rephoto")  # a perspective file may name its photo once
    assert s.reference_path == s.moving_path and s.framing == Framing()


def test_cli_new_and_warp_a_perspective_session(tmp_path, leaning):
    import cv2

    from asapcore.cli import main
    from asapcore.io.photos import read_image

    photo = tmp_path / "leaning.png"
    cv2.imwrite(str(photo), leaning.photo[:, :, ::-1])
    session = tmp_path / "p.rephoto.json"
    assert main(["new", "--perspective", str(photo), "-o", str(session), "--quick", "verticals"]) == 0
    s = load(session)
    assert s.mode == "perspective" and len(s.line_pairs) >= 5
    assert main(["new", "--perspective", str(photo), "-o", str(session)]) == 2  # never overwrites
    out = tmp_path / "fixed.png"
    assert main(["warp", str(session), "-o", str(out)]) == 0
    img = read_image(out).pixels
    assert img.shape[2] == 4 and (img[:, :, 3] == 255).all()  # cropped: not one empty pixel
    assert img.shape[0] < H and img.shape[1] < W
    out_h = tmp_path / "fixed-h.png"
    assert main(["warp", str(session), "-o", str(out_h), "--method", "homography"]) == 0
    assert (read_image(out_h).pixels[:, :, 3] == 255).all()
    assert main(["warp", str(session), "-o", str(photo), "--overwrite"]) == 2  # the photo is protected


# --- hostile input (child processes under a memory cap) ---------------------------------------------


def _capped_cli(args, cwd):
    import resource
    import subprocess
    import sys

    def cap():
        resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))

    return subprocess.run([sys.executable, "-m", "asapcore.cli", *args], cwd=cwd, capture_output=True, text=True,
                          preexec_fn=cap, timeout=300)


def _huge_png(path, width=60_000, height=50_000):
    """A valid PNG header declaring a 3-gigapixel photo, with almost no data."""
    import struct
    import zlib

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 100)) + chunk(b"IEND", b""))


def test_hostile_photos_get_one_line_and_leave_files_alone(tmp_path):
    import pathlib

    repo = pathlib.Path(__file__).resolve().parents[1]
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG\r\n\x1a\n not really")
    huge = tmp_path / "huge.png"
    _huge_png(huge)
    for photo in (broken, huge):
        out = tmp_path / f"{photo.stem}.rephoto.json"
        r = _capped_cli(["new", "--perspective", str(photo), "-o", str(out)], repo)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
        assert not out.exists()
        # a session written by hand that points at it: warp refuses in one line, writes nothing
        out.write_text(json.dumps({"format": "rephoto-session", "version": 2, "mode": "perspective",
                                   "moving": {"path": photo.name},
                                   "lines": [{"id": 1, "kind": "vertical", "moving": [[1, 1], [2, 50]]}]}))
        before = out.read_bytes()
        r = _capped_cli(["warp", str(out), "-o", str(tmp_path / f"{photo.stem}-fixed.png")], repo)
        assert r.returncode == 2 and r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr
        assert not (tmp_path / f"{photo.stem}-fixed.png").exists() and out.read_bytes() == before


# --- proposals and the homography's interface ---------------------------------------------------------


def test_proposals_keep_one_vanishing_point_and_spread():
    w, h = 800, 600
    vp = np.array([400.0, -3000.0])  # verticals converging far above the photo
    segs = []
    for x in np.linspace(60, 740, 9):
        bottom = np.array([x, 560.0])
        top = bottom + (vp - bottom) * (400 / np.hypot(*(vp - bottom)))
        segs.append([*top, *bottom])
    lamp = [300.0, 100.0, 330.0, 500.0]  # near-vertical (4.3 deg) but not through the point
    twin = [segs[4][0] + 3, segs[4][1], segs[4][2] + 3, segs[4][3]]  # 3 px beside a chosen one
    found = propose(segments=np.array(segs + [lamp, twin]), size=(w, h), kinds=("vertical",))
    got = [np.r_[s.segment[0], s.segment[1]] for s in found]
    assert not any(np.allclose(g, lamp) for g in got)  # off the vanishing point: left out
    assert len(got) == 9  # the nine verticals, and not the near-twin of one of them
    assert all(s.kind == "vertical" and s.segment[0][1] < s.segment[1][1] for s in found)  # top to bottom


def test_homography_transform_interface():
    lines = [LinePair(((100, 100), (120, 500)), kind="vertical", id="a"),
             LinePair(((700, 100), (680, 500)), kind="vertical", id="b"),
             LinePair(((100, 300), (700, 310)), kind="angle", angle=0.0, id="c")]
    Hm = upright_homography(lines, W, H)
    pts = np.array([[10.0, 20.0], [400, 300], [790, 590]])
    np.testing.assert_allclose(Hm.inverse(Hm(pts)), pts, atol=1e-9)
    np.testing.assert_allclose(Hm(np.array([[(W - 1) / 2, (H - 1) / 2]])), [[(W - 1) / 2, (H - 1) / 2]], atol=1e-9)
    assert set(Hm.residuals) == {"a", "b", "c"} and max(Hm.residuals.values()) < 0.05 and dict(Hm.conflicts) == {}
    grid = Grid.for_image(W, H, cells=20)
    np.testing.assert_allclose(Hm.as_warp(grid).vertices, Hm(grid.vertices))
    assert np.allclose(upright_homography([], W, H).matrix, np.eye(3))


def test_evaluation_command_goes_through_the_output_guard(tmp_path):
    from asapcore.perspective import evaluate as perspective_eval

    (tmp_path / "perspective-eval.md").write_text("mine")
    assert perspective_eval.main(["-o", str(tmp_path), "--data", str(tmp_path / "nothing")]) == 2
    assert (tmp_path / "perspective-eval.md").read_text() == "mine"
    assert perspective_eval.main(["-o", str(tmp_path / "missing")]) == 2


def test_evaluation_rows_on_a_synthetic_facade(leaning):
    from asapcore.perspective.evaluate import Case, evaluate

    rows = {r["method"]: r for r in evaluate(Case("facade", leaning.photo, leaning.to_front))}
    assert set(rows) == {"aaap", "asap", "homography"}
    assert rows["homography"]["truth_px"] < 0.5  # a pure camera tilt is the homography's own model
    for r in rows.values():
        assert r["angle_deg"] < r["angle_before_deg"] and r["held_out"] > 20 and r["folded"] == 0
        assert 0.5 < r["crop_kept"] <= 1.0
    assert rows["aaap"]["distortion"] < rows["homography"]["distortion"]
