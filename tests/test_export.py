"""The one export path (asapcore.io.export): bit depth, alpha, metadata, guard, through the CLI too."""
from __future__ import annotations

import io

import numpy as np
import pytest
from data_gen.sessions import MOVING_MAKE, REFERENCE_MAKE, make_session
from PIL import Image

from asapcore import cli
from asapcore.io.export import REDUCED_NOTE, pixels_for, to_8_bit, write_composite, write_warped
from asapcore.io.outputs import OutputError
from asapcore.io.photos import Photo, read_image, write_image
from asapcore.transforms.degenerate import DegenerateWarp

MAKE = 0x010F


def run(*argv):
    out, err = io.StringIO(), io.StringIO()
    code = cli.main([str(a) for a in argv], out, err)
    return code, out.getvalue(), err.getvalue()


def make_of(exif: bytes | None) -> str | None:
    if not exif:
        return None
    e = Image.Exif()
    e.load(exif)
    return e.get(MAKE)


def orientation_of(exif: bytes) -> int:
    e = Image.Exif()
    e.load(exif)
    return int(e.get(0x0112, 1))


# --- the rules, on arrays ------------------------------------------------------------------------


def test_16_to_8_bit_is_rounding_to_the_nearest_level_for_every_value():
    v = np.arange(65536, dtype=np.uint16)
    truth = np.floor(v.astype(float) / 257.0 + 0.5)  # round(v / 257); no value lies on a half
    assert np.array_equal(to_8_bit(v), truth.astype(np.uint8))
    assert np.array_equal(to_8_bit(np.arange(256, dtype=np.uint16) * 257), np.arange(256))  # widened 8-bit
    assert not np.array_equal(to_8_bit(v), (v // 257).astype(np.uint8))  # not the old truncation
    px, notes = pixels_for("jpeg", v.reshape(256, 256))
    assert px.dtype == np.uint8 and np.array_equal(px.ravel(), truth) and notes == (REDUCED_NOTE,)
    for fmt in ("png", "tiff"):  # 16 bits kept where the format holds them
        px, notes = pixels_for(fmt, v.reshape(256, 256))
        assert px.dtype == np.uint16 and np.array_equal(px.ravel(), v) and notes == ()


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_alpha_is_zero_outside_the_warped_photo_and_opaque_inside(dtype):
    top = np.iinfo(dtype).max
    rgb = np.random.default_rng(0).integers(0, top, (5, 7, 3), endpoint=True).astype(dtype)
    mask = np.zeros((5, 7), bool)
    mask[1:4, 2:6] = True
    for fmt in ("png", "tiff"):
        px, _ = pixels_for(fmt, rgb, mask, transparent=True)
        assert px.shape == (5, 7, 4) and px.dtype == dtype
        assert np.array_equal(px[..., :3], rgb)
        assert np.array_equal(px[..., 3], np.where(mask, top, 0))
        grey, _ = pixels_for(fmt, rgb[..., 0], mask, transparent=True)  # grey becomes RGBA
        assert np.array_equal(grey[..., :3], np.repeat(rgb[..., :1], 3, axis=2))
        assert np.array_equal(grey[..., 3], np.where(mask, top, 0))
        own = np.concatenate([rgb, np.full((5, 7, 1), top // 3, dtype)], axis=2)  # the photo's own alpha inside
        px, _ = pixels_for(fmt, own, mask, transparent=True)
        assert np.array_equal(px[..., 3], np.where(mask, top // 3, 0))
        px, _ = pixels_for(fmt, own, mask, transparent=False)
        assert px.shape == (5, 7, 3) and np.array_equal(px, rgb)
    px, _ = pixels_for("jpeg", rgb, mask, transparent=True)  # JPEG holds no alpha
    assert px.shape == (5, 7, 3) and px.dtype == np.uint8


def test_nothing_is_written_for_an_empty_render_or_a_guarded_path(tmp_path):
    photo = Photo(np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(DegenerateWarp):
        write_warped(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), bool), photo)
    original = tmp_path / "orig.png"
    write_image(original, np.full((4, 4, 3), 7, np.uint8))
    before = original.read_bytes()
    with pytest.raises(OutputError, match="exists"):
        write_warped(original, np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), bool), photo)
    with pytest.raises(OutputError, match="session's photos"):
        write_composite(original, "blend", photo, np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), bool),
                        overwrite=True, protected=(original,))
    with pytest.raises(OutputError, match="name ending"):
        write_warped(tmp_path / "a.bmp", np.zeros((4, 4, 3), np.uint8), np.ones((4, 4), bool), photo)
    assert original.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["orig.png"]


# --- through the command line ---------------------------------------------------------------------


@pytest.fixture()
def job(tmp_path):
    return make_session(tmp_path)


def test_cli_warp_keeps_16_bits_and_the_moving_photos_metadata(job, tmp_path):
    moving = read_image(tmp_path / "modern.tif")
    outs = {}
    for name in ("w.png", "w.tif", "w.jpg"):
        code, _, err = run("warp", job, "-o", tmp_path / name)
        assert code == 0, err
        outs[name] = read_image(tmp_path / name)
    assert REDUCED_NOTE in err  # said for the JPEG
    for name, photo in outs.items():
        assert photo.icc_profile == moving.icc_profile, name
        assert make_of(photo.exif) == MOVING_MAKE and orientation_of(photo.exif) == 1, name
    png, tif, jpg = outs["w.png"].pixels, outs["w.tif"].pixels, outs["w.jpg"].pixels
    assert png.dtype == tif.dtype == np.uint16 and np.array_equal(png, tif)
    assert png.shape[2] == 4 and 0 < (png[..., 3] == 0).mean() < 0.5  # transparent where uncovered
    assert set(np.unique(png[..., 3])) == {0, 65535}
    # the JPEG is the rounded 16-bit render: the same as writing round(v / 257) ourselves
    by_hand = tmp_path / "by_hand.jpg"
    write_image(by_hand, to_8_bit(np.where(png[..., 3:] > 0, png[..., :3], 0)), quality=95)
    assert jpg.shape == (*png.shape[:2], 3) and np.array_equal(jpg, read_image(by_hand).pixels)
    rounded, truncated = to_8_bit(png[..., :3]), (png[..., :3] // 257).astype(np.uint8)
    assert not np.array_equal(rounded, truncated)  # the two rules differ on this render


def test_cli_warp_opaque_has_no_alpha_and_black_outside(job, tmp_path):
    code, _, err = run("warp", job, "-o", tmp_path / "t.png")
    assert code == 0, err
    code, _, err = run("warp", job, "-o", tmp_path / "o.png", "--opaque")
    assert code == 0, err
    t, o = read_image(tmp_path / "t.png").pixels, read_image(tmp_path / "o.png").pixels
    assert o.shape == t.shape[:2] + (3,)
    inside = t[..., 3] > 0
    assert np.array_equal(o[inside], t[..., :3][inside]) and not o[~inside].any()


@pytest.mark.parametrize("suffix", [".png", ".tif", ".jpg"])
def test_cli_composites_carry_the_reference_photos_metadata(job, tmp_path, suffix):
    reference = read_image(tmp_path / "vintage.png")
    out = tmp_path / f"c{suffix}"
    code, _, err = run("composite", job, "-o", out, "--mode", "checker", "--checker-size", "16")
    assert code == 0, err
    photo = read_image(out)
    assert photo.icc_profile == reference.icc_profile
    assert make_of(photo.exif) == REFERENCE_MAKE and make_of(reference.exif) == REFERENCE_MAKE
    # the 16-bit moving photo makes a 16-bit composite where the format holds it
    assert photo.pixels.dtype == (np.uint8 if suffix == ".jpg" else np.uint16)
    assert photo.pixels.shape == (*reference.pixels.shape[:2], 3)
    if suffix != ".jpg":  # the reference's squares are its own pixels, widened exactly
        assert np.array_equal(photo.pixels[:16, :16], reference.pixels[:16, :16].astype(np.uint16) * 257)
