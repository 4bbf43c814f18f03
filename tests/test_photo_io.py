"""Tests of asapcore.io.photos against independent readers and writers (Pillow, tifffile, cv2, by hand)."""
from __future__ import annotations

import hashlib
import io
import json
import os
import stat
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile
from data_gen import images as gen
from PIL import Image, ImageOps

from asapcore.errors import RephotoError
from asapcore.io import decode as pdecode
from asapcore.io import photos as pio
from asapcore.io.photos import Photo, PhotoError, image_size, read_image, to_uint8, write_image

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason=f"shared test photos not found at {DATA}")

DTYPES = [np.uint8, np.uint16]
CHANNELS = [1, 3, 4]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def exif_of(data: bytes) -> Image.Exif:
    exif = Image.Exif()
    exif.load(data)
    return exif


# --- round trips ----------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".png", ".tif", ".tiff"])
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", CHANNELS)
def test_lossless_round_trip_is_exact(tmp_path, suffix, dtype, channels):
    pixels = gen.upright(7, 11, channels, dtype, seed=channels)
    target = tmp_path / f"out{suffix}"
    write_image(target, pixels)
    photo = read_image(target)
    assert photo.pixels.dtype == dtype
    assert photo.pixels.shape == pixels.shape
    np.testing.assert_array_equal(photo.pixels, pixels)
    assert photo.bit_depth == (8 if dtype == np.uint8 else 16)
    assert photo.channels == channels and photo.has_alpha == (channels == 4)
    assert (photo.width, photo.height) == (11, 7) == image_size(target)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", CHANNELS)
def test_written_png_is_rgb_for_an_independent_reader(tmp_path, dtype, channels):
    """cv2 reads BGR: the file must hold R first, so cv2 sees our channels reversed."""
    pixels = gen.upright(5, 6, channels, dtype)
    write_image(tmp_path / "x.png", pixels)
    theirs = cv2.imread(str(tmp_path / "x.png"), cv2.IMREAD_UNCHANGED)
    if channels > 1:
        theirs = theirs[..., [2, 1, 0, 3][:channels]]
    assert theirs.dtype == dtype
    np.testing.assert_array_equal(theirs, pixels)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", CHANNELS)
def test_written_tiff_matches_tifffile(tmp_path, dtype, channels):
    pixels = gen.upright(5, 6, channels, dtype)
    write_image(tmp_path / "x.tif", pixels)
    np.testing.assert_array_equal(tifffile.imread(tmp_path / "x.tif"), pixels)
    with tifffile.TiffFile(tmp_path / "x.tif") as tif:
        page = tif.pages.first
        assert page.tags[274].value == 1
        if channels == 4:
            assert tuple(page.extrasamples) == (2,)  # unassociated alpha, not premultiplied


@pytest.mark.parametrize("channels", [1, 3])
def test_jpeg_round_trip_is_close_and_quality_matters(tmp_path, channels):
    # smooth content, as photos are: JPEG at quality 95 stays within a few levels
    yy, xx = np.mgrid[0:48, 0:64]
    grey = (xx * 3 + yy * 2).astype(np.uint8)
    pixels = grey if channels == 1 else np.stack([grey, 255 - grey, (grey // 2 + 60)], axis=2)
    write_image(tmp_path / "hi.jpg", pixels, quality=95)
    write_image(tmp_path / "lo.jpeg", pixels, quality=20)
    hi = read_image(tmp_path / "hi.jpg").pixels
    assert hi.shape == pixels.shape and hi.dtype == np.uint8
    assert np.abs(hi.astype(int) - pixels).mean() < 1.5
    assert (tmp_path / "lo.jpeg").stat().st_size < (tmp_path / "hi.jpg").stat().st_size
    theirs = np.asarray(Image.open(tmp_path / "hi.jpg"))  # channel order seen by Pillow
    assert np.abs(theirs.astype(int) - pixels).mean() < 1.5


def test_grey_given_as_one_channel_is_written_as_grey(tmp_path):
    pixels = gen.upright(4, 5, 1, np.uint16)
    write_image(tmp_path / "g.png", pixels[..., None])
    out = read_image(tmp_path / "g.png").pixels
    assert out.shape == (4, 5)
    np.testing.assert_array_equal(out, pixels)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", [1, 3])
def test_ppm_and_pgm_are_read(tmp_path, dtype, channels):
    pixels = gen.upright(6, 9, channels, dtype)
    (tmp_path / "x.ppm").write_bytes(gen.pnm_bytes(pixels))
    photo = read_image(tmp_path / "x.ppm")
    np.testing.assert_array_equal(photo.pixels, pixels)
    assert image_size(tmp_path / "x.ppm") == (9, 6)


@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", CHANNELS)
def test_png_written_by_hand_is_read_in_rgb_order(tmp_path, dtype, channels):
    pixels = gen.upright(5, 7, channels, dtype)
    (tmp_path / "h.png").write_bytes(gen.png_bytes(pixels))
    np.testing.assert_array_equal(read_image(tmp_path / "h.png").pixels, pixels)


def test_grey_alpha_png_becomes_rgba_and_palette_png_rgb(tmp_path):
    grey = gen.upright(4, 6, 1)
    alpha = gen.upright(4, 6, 1, seed=3)
    (tmp_path / "la.png").write_bytes(gen.png_bytes(np.stack([grey, alpha], axis=2)))
    rgba = read_image(tmp_path / "la.png").pixels
    np.testing.assert_array_equal(rgba, np.stack([grey, grey, grey, alpha], axis=2))
    rgb = gen.upright(4, 6, 3)
    Image.fromarray(rgb).quantize(colors=256).save(tmp_path / "p.png")
    expected = np.asarray(Image.open(tmp_path / "p.png").convert("RGB"))
    np.testing.assert_array_equal(read_image(tmp_path / "p.png").pixels, expected)


# --- TIFF variants ------------------------------------------------------------------------------


def test_tiff_planar_separate_is_interleaved(tmp_path):
    pixels = gen.upright(5, 6, 3, np.uint16)
    tifffile.imwrite(tmp_path / "s.tif", np.moveaxis(pixels, 2, 0), photometric="rgb", planarconfig="separate")
    np.testing.assert_array_equal(read_image(tmp_path / "s.tif").pixels, pixels)


def test_tiff_min_is_white_and_bilevel_match_pillow(tmp_path):
    grey = gen.upright(5, 6, 1)
    tifffile.imwrite(tmp_path / "w.tif", grey, photometric="miniswhite")
    np.testing.assert_array_equal(read_image(tmp_path / "w.tif").pixels, 255 - grey)
    bits = gen.upright(5, 6, 1) > 128
    tifffile.imwrite(tmp_path / "b.tif", bits)
    expected = np.asarray(Image.open(tmp_path / "b.tif").convert("L"))
    np.testing.assert_array_equal(read_image(tmp_path / "b.tif").pixels, expected)


def test_tiff_palette_uses_its_colour_map(tmp_path):
    index = np.array([[0, 1, 2], [2, 1, 0]], dtype=np.uint8)
    cmap = np.zeros((3, 256), dtype=np.uint16)
    cmap[:, 0] = (65535, 0, 0)
    cmap[:, 1] = (0, 65535, 0)
    cmap[:, 2] = (0, 0, 257 * 100)
    tifffile.imwrite(tmp_path / "p.tif", index, photometric="palette", colormap=cmap)
    out = read_image(tmp_path / "p.tif").pixels
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out[0], [[255, 0, 0], [0, 255, 0], [0, 0, 100]])


def test_multipage_tiff_reads_the_first_image(tmp_path):
    first, second = gen.upright(4, 5, 3, seed=1), gen.upright(6, 7, 3, seed=2)
    with tifffile.TiffWriter(tmp_path / "m.tif") as tif:
        tif.write(first, photometric="rgb")
        tif.write(second, photometric="rgb")
    np.testing.assert_array_equal(read_image(tmp_path / "m.tif").pixels, first)


def test_float_tiff_is_refused_with_a_sentence(tmp_path):
    tifffile.imwrite(tmp_path / "f.tif", np.zeros((4, 4), np.float32))
    with pytest.raises(PhotoError, match=r"'f\.tif' uses 32-bit floating-point samples"):
        read_image(tmp_path / "f.tif")


@pytest.mark.parametrize("mode", ["L", "RGB", "RGBA"])
def test_lzw_tiff_8_bit_is_read_exactly(tmp_path, mode):
    """LZW needs imagecodecs in tifffile; the Pillow route must keep alpha unpremultiplied."""
    channels = {"L": 1, "RGB": 3, "RGBA": 4}[mode]
    pixels = gen.upright(6, 8, channels, seed=5)
    Image.fromarray(pixels).save(tmp_path / "l.tif", compression="tiff_lzw")
    with tifffile.TiffFile(tmp_path / "l.tif") as tif:
        assert tif.pages.first.compression == 5  # really LZW
    np.testing.assert_array_equal(read_image(tmp_path / "l.tif").pixels, pixels)


@pytest.mark.parametrize("channels", [3, 4])
def test_lzw_tiff_16_bit_colour_is_read_exactly(tmp_path, channels):
    pixels = gen.upright(6, 8, channels, np.uint16, seed=6)
    cv2.imwrite(str(tmp_path / "l16.tif"), pixels[..., [2, 1, 0, 3][:channels]])  # cv2 writes LZW
    with tifffile.TiffFile(tmp_path / "l16.tif") as tif:
        assert tif.pages.first.compression == 5
    photo = read_image(tmp_path / "l16.tif")
    assert photo.pixels.dtype == np.uint16
    np.testing.assert_array_equal(photo.pixels, pixels)


def test_lzw_tiff_16_bit_grey_is_read_exactly(tmp_path):
    pixels = gen.upright(6, 8, 1, np.uint16, seed=7)
    cv2.imwrite(str(tmp_path / "g16.tif"), pixels)
    np.testing.assert_array_equal(read_image(tmp_path / "g16.tif").pixels, pixels)


# --- orientation ------------------------------------------------------------------------------------


def test_stored_for_agrees_with_pillow_exif_transpose(tmp_path):
    """The test helper itself, checked against Pillow's reading of real EXIF orientations."""
    up = gen.upright(5, 8, 3)
    for o in gen.ORIENTATIONS:
        path = tmp_path / f"o{o}.png"
        Image.fromarray(gen.stored_for(up, o)).save(path, exif=gen.exif_bytes(o))
        np.testing.assert_array_equal(np.asarray(ImageOps.exif_transpose(Image.open(path))), up)


@pytest.mark.parametrize("orientation", gen.ORIENTATIONS)
def test_apply_orientation_matches_pillow(orientation):
    up = gen.upright(5, 8, 3)
    stored = gen.stored_for(up, orientation)
    np.testing.assert_array_equal(pio.apply_orientation(stored, orientation), up)
    assert pio.apply_orientation(stored, orientation).flags.c_contiguous


@pytest.mark.parametrize("orientation", gen.ORIENTATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", CHANNELS)
def test_png_orientation(tmp_path, orientation, dtype, channels):
    up = gen.upright(5, 8, channels, dtype, seed=orientation)
    path = tmp_path / "o.png"
    path.write_bytes(gen.png_bytes(gen.stored_for(up, orientation), exif=gen.exif_bytes(orientation)))
    photo = read_image(path)
    np.testing.assert_array_equal(photo.pixels, up)
    assert photo.orientation == orientation
    assert image_size(path) == (8, 5)


def test_png_exif_after_the_image_data_still_counts(tmp_path):
    up = gen.upright(5, 8, 3)
    path = tmp_path / "late.png"
    path.write_bytes(gen.png_bytes(gen.stored_for(up, 6), exif=gen.exif_bytes(6), exif_after_idat=True))
    np.testing.assert_array_equal(read_image(path).pixels, up)
    assert image_size(path) == (8, 5)


@pytest.mark.parametrize("orientation", gen.ORIENTATIONS)
@pytest.mark.parametrize("dtype", DTYPES)
@pytest.mark.parametrize("channels", CHANNELS)
def test_tiff_orientation(tmp_path, orientation, dtype, channels):
    up = gen.upright(5, 8, channels, dtype, seed=orientation)
    kwargs = {"photometric": "minisblack" if channels == 1 else "rgb"}
    if channels == 4:
        kwargs["extrasamples"] = ["unassalpha"]
    path = tmp_path / "o.tif"
    tifffile.imwrite(path, gen.stored_for(up, orientation), extratags=[(274, "H", 1, orientation, True)], **kwargs)
    photo = read_image(path)
    np.testing.assert_array_equal(photo.pixels, up)
    assert photo.orientation == orientation
    assert image_size(path) == (8, 5)


@pytest.mark.parametrize("orientation", gen.ORIENTATIONS)
@pytest.mark.parametrize("mode", ["RGB", "RGBA"])
def test_lzw_tiff_8_bit_orientation(tmp_path, orientation, mode):
    up = gen.upright(5, 8, len(mode), seed=orientation)
    Image.fromarray(gen.stored_for(up, orientation)).save(
        tmp_path / "o.tif", compression="tiff_lzw", tiffinfo={274: orientation}
    )
    np.testing.assert_array_equal(read_image(tmp_path / "o.tif").pixels, up)
    assert image_size(tmp_path / "o.tif") == (8, 5)


@pytest.mark.parametrize("orientation", gen.ORIENTATIONS)
@pytest.mark.parametrize("channels", [3, 4])
def test_lzw_tiff_16_bit_orientation(tmp_path, orientation, channels):
    """cv2 is the only exact LZW reader here and fails on 5-8 by itself."""
    up = gen.upright(5, 8, channels, np.uint16, seed=orientation)
    stored = gen.stored_for(up, orientation)
    cv2.imwrite(str(tmp_path / "c.tif"), stored[..., [2, 1, 0, 3][:channels]])
    strips, layout = gen.strips_of(tmp_path / "c.tif")
    data = gen.tiff_from_strips(
        stored.shape[1], stored.shape[0], strips, orientation=orientation,
        extra_samples=2 if channels == 4 else None, **layout,
    )
    (tmp_path / "o.tif").write_bytes(data)
    np.testing.assert_array_equal(read_image(tmp_path / "o.tif").pixels, up)
    assert image_size(tmp_path / "o.tif") == (8, 5)


@pytest.mark.parametrize("orientation", gen.ORIENTATIONS)
def test_jpeg_orientation(tmp_path, orientation):
    # 8x8 flat blocks at quality 100 survive JPEG almost exactly; any wrong turn would not
    blocks = gen.upright(4, 6, 1, seed=orientation)
    up = np.kron(blocks, np.ones((8, 8), dtype=np.uint8))
    stored = gen.stored_for(up, orientation)
    Image.fromarray(stored).save(tmp_path / "o.jpg", quality=100, exif=gen.exif_bytes(orientation))
    photo = read_image(tmp_path / "o.jpg")
    assert photo.pixels.shape == up.shape == (32, 48)
    assert np.abs(photo.pixels.astype(int) - up).max() <= 3
    assert image_size(tmp_path / "o.jpg") == (48, 32)
    assert photo.orientation == orientation


def test_an_oriented_photo_written_back_is_not_turned_twice(tmp_path):
    up = gen.upright(5, 8, 3, np.uint16)
    src = tmp_path / "src.png"
    src.write_bytes(gen.png_bytes(gen.stored_for(up, 6), exif=gen.exif_bytes(6)))
    photo = read_image(src)
    for suffix in (".png", ".tif"):
        out = tmp_path / f"copy{suffix}"
        write_image(out, photo.pixels, exif=photo.exif, icc_profile=photo.icc_profile)
        again = read_image(out)
        np.testing.assert_array_equal(again.pixels, up)
        assert again.orientation == 1


# --- metadata -------------------------------------------------------------------------------------


def test_icc_and_exif_are_read_from_png_jpeg_and_tiff(tmp_path):
    icc, exif = gen.icc_profile(), gen.exif_bytes(1)
    pixels = gen.upright(16, 16, 3)
    (tmp_path / "a.png").write_bytes(gen.png_bytes(pixels, exif=exif, icc=icc))
    Image.fromarray(pixels).save(tmp_path / "a.jpg", icc_profile=icc, exif=exif)
    tifffile.imwrite(tmp_path / "a.tif", pixels, photometric="rgb", iccprofile=icc,
                     extratags=[(271, "s", 0, "Hasselblad", True)])
    for name in ("a.png", "a.jpg"):
        photo = read_image(tmp_path / name)
        assert photo.icc_profile == icc, name
        assert photo.exif is not None and photo.exif.startswith(b"Exif\x00\x00")
        assert exif_of(photo.exif)[0x010F] == "Hasselblad"
    tiff = read_image(tmp_path / "a.tif")
    assert tiff.icc_profile == icc
    assert exif_of(tiff.exif)[0x010F] == "Hasselblad"


def test_large_icc_profile_split_over_jpeg_segments_is_reassembled(tmp_path):
    icc = gen.icc_profile() + bytes(range(256)) * 600  # > 64 KB: several APP2 segments
    Image.fromarray(gen.upright(8, 8, 3)).save(tmp_path / "big.jpg", icc_profile=icc)
    assert read_image(tmp_path / "big.jpg").icc_profile == icc


@pytest.mark.parametrize("suffix", [".jpg", ".png", ".tif"])
def test_icc_and_exif_survive_a_write(tmp_path, suffix):
    icc = gen.icc_profile()
    exif = gen.exif_bytes(6)  # the source said "turn"; the output is already upright
    pixels = gen.upright(20, 30, 3)
    out = tmp_path / f"out{suffix}"
    write_image(out, pixels, icc_profile=icc, exif=exif)

    # what an independent reader (Pillow) finds in the file
    with Image.open(out) as im:
        theirs = im.getexif()
        assert im.info.get("icc_profile") == icc
        assert theirs[0x0112] == 1
        assert theirs[0x010F] == "Hasselblad" and theirs[0x0110] == "503CW"
        sub = theirs.get_ifd(0x8769)
        assert sub[0x9003] == "1962:07:14 10:30:00"
        assert (sub[0xA002], sub[0xA003]) == (30, 20)  # pixel dimensions of the output
        gps = theirs.get_ifd(0x8825)
        assert gps[0x0001] == "N" and [float(v) for v in gps[0x0002]] == [48.0, 51.0, 29.0]

    # and what we read back
    photo = read_image(out)
    assert photo.icc_profile == icc
    assert exif_of(photo.exif)[0x0112] == 1
    assert photo.orientation == 1


def test_tiff_exif_is_readable_by_tifffile(tmp_path):
    write_image(tmp_path / "e.tif", gen.upright(6, 6, 3, np.uint16), exif=gen.exif_bytes(3))
    with tifffile.TiffFile(tmp_path / "e.tif") as tif:
        tags = tif.pages.first.tags
        assert tags["Make"].value == "Hasselblad"
        assert tags["Orientation"].value == 1
        assert tags["ExifTag"].value["DateTimeOriginal"] == "1962:07:14 10:30:00"
        np.testing.assert_array_equal(tif.pages.first.asarray(), gen.upright(6, 6, 3, np.uint16))


def test_no_metadata_means_none(tmp_path):
    write_image(tmp_path / "plain.png", gen.upright(4, 4, 3))
    photo = read_image(tmp_path / "plain.png")
    assert photo.icc_profile is None and photo.exif is None and photo.orientation == 1


def test_damaged_exif_to_write_is_refused_before_anything_is_written(tmp_path):
    with pytest.raises(PhotoError, match="EXIF"):
        write_image(tmp_path / "x.jpg", gen.upright(4, 4, 3), exif=b"Exif\x00\x00garbage")
    assert list(tmp_path.iterdir()) == []


def test_damaged_exif_in_a_photo_does_not_stop_reading(tmp_path):
    pixels = gen.upright(4, 6, 3)
    (tmp_path / "x.png").write_bytes(gen.png_bytes(pixels, exif=b"Exif\x00\x00not a tiff"))
    photo = read_image(tmp_path / "x.png")
    np.testing.assert_array_equal(photo.pixels, pixels)
    assert photo.orientation == 1


# --- size refusal ----------------------------------------------------------------------------------


def _forbid_decoding(monkeypatch):
    def boom(*args, **kwargs):
        raise AssertionError("a pixel decoder was called")

    monkeypatch.setattr(cv2, "imdecode", boom)
    monkeypatch.setattr(pdecode, "_decode_tiff", boom)


def test_huge_png_is_refused_before_decoding(tmp_path, monkeypatch):
    path = tmp_path / "huge.png"
    path.write_bytes(gen.png_header_only(20000, 20000))
    _forbid_decoding(monkeypatch)  # refused from the header: a decoder called fails the test (no timed bound)
    with pytest.raises(PhotoError, match=r"'huge\.png' is 20000 x 20000 pixels \(400 megapixels\)"):
        read_image(path)
    assert image_size(path) == (20000, 20000)


def test_huge_jpeg_is_refused_before_decoding(tmp_path, monkeypatch):
    path = tmp_path / "huge.jpg"
    path.write_bytes(gen.jpeg_header_only(30000, 10000))
    _forbid_decoding(monkeypatch)
    with pytest.raises(PhotoError, match=r"'huge\.jpg' is 30000 x 10000 pixels"):
        read_image(path)
    assert image_size(path) == (30000, 10000)


def test_huge_tiff_is_refused_before_decoding(tmp_path, monkeypatch):
    strip = __import__("zlib").compress(b"\x00" * 20000)  # a small, valid Deflate strip
    data = gen.tiff_from_strips(20000, 20000, [strip], 20000, bits=8, samples=1, compression=8)
    (tmp_path / "huge.tif").write_bytes(data)
    _forbid_decoding(monkeypatch)
    with pytest.raises(PhotoError, match=r"'huge\.tif' is 20000 x 20000 pixels"):
        read_image(tmp_path / "huge.tif")


def test_max_pixels_boundary(tmp_path):
    write_image(tmp_path / "a.png", gen.upright(100, 100, 1))
    assert read_image(tmp_path / "a.png", max_pixels=10_000).width == 100
    with pytest.raises(PhotoError, match="more than the 0 megapixels"):
        read_image(tmp_path / "a.png", max_pixels=9_999)


# --- refusals of broken input ------------------------------------------------------------------------


def _good_files(tmp_path: Path) -> dict[str, bytes]:
    pixels = gen.upright(40, 50, 3)
    buf = io.BytesIO()
    Image.fromarray(pixels).save(buf, "JPEG", quality=90)
    tif = io.BytesIO()
    tifffile.imwrite(tif, pixels, photometric="rgb")
    lzw = io.BytesIO()  # the Pillow route: 8-bit with alpha, LZW
    Image.fromarray(np.dstack([pixels, pixels[..., 0]])).save(lzw, "TIFF", compression="tiff_lzw", tiffinfo={274: 6})
    return {
        "x.jpg": buf.getvalue(),
        "x.png": gen.png_bytes(pixels, exif=gen.exif_bytes(6), icc=gen.icc_profile()),
        "x.tif": tif.getvalue(),
        "lzw.tif": lzw.getvalue(),
        "x.ppm": gen.pnm_bytes(pixels),
    }


@pytest.mark.parametrize("name", ["x.jpg", "x.png", "x.tif", "lzw.tif", "x.ppm"])
@pytest.mark.parametrize("fraction", [0.02, 0.3, 0.7, 0.98])
def test_truncated_files_are_refused(tmp_path, name, fraction):
    data = _good_files(tmp_path)[name]
    path = tmp_path / name
    path.write_bytes(data[: max(17, int(len(data) * fraction))])
    with pytest.raises(PhotoError) as info:
        read_image(path)
    assert f"'{name}'" in str(info.value)
    assert "\n" not in str(info.value)
    assert info.value.path == path


def test_truncated_png_is_found_from_the_header_alone(tmp_path, monkeypatch):
    data = _good_files(tmp_path)["x.png"]
    (tmp_path / "t.png").write_bytes(data[: len(data) // 2])
    _forbid_decoding(monkeypatch)
    with pytest.raises(PhotoError, match="truncated"):
        read_image(tmp_path / "t.png")
    with pytest.raises(PhotoError, match="truncated"):
        image_size(tmp_path / "t.png")


# Pillow rightly warns about the damaged tags it skips while reading a TIFF's EXIF.
@pytest.mark.filterwarnings(r"ignore::UserWarning:PIL\.TiffImagePlugin")
@pytest.mark.parametrize("name", ["x.jpg", "x.png", "x.tif", "lzw.tif", "x.ppm"])
def test_damaged_bytes_give_a_photo_error_or_a_photo_never_a_traceback(tmp_path, name):
    data = _good_files(tmp_path)[name]
    rng = np.random.default_rng(42)
    for trial in range(60):
        damaged = bytearray(data)
        reach = len(data) if trial % 2 else min(len(data), 400)  # headers live up front, tags at the end
        for k in rng.integers(0, reach, size=3):
            damaged[k] = int(rng.integers(0, 256))
        path = tmp_path / f"d{trial}_{name}"
        path.write_bytes(bytes(damaged))
        try:
            photo = read_image(path)
        except PhotoError as exc:
            assert f"'{path.name}'" in str(exc)
        else:
            assert photo.pixels.dtype in (np.uint8, np.uint16)


def test_png_with_a_bad_checksum_is_refused(tmp_path):
    data = bytearray(_good_files(tmp_path)["x.png"])
    data[len(data) // 2] ^= 0xFF  # inside IDAT
    (tmp_path / "crc.png").write_bytes(bytes(data))
    with pytest.raises(PhotoError, match=r"'crc\.png' is damaged"):
        read_image(tmp_path / "crc.png")


def test_missing_file(tmp_path):
    with pytest.raises(PhotoError, match=rf"Cannot find the photo 'gone\.jpg' in {tmp_path}"):
        read_image(tmp_path / "gone.jpg")
    with pytest.raises(PhotoError, match="gone.jpg"):
        image_size(tmp_path / "gone.jpg")


def test_folder_empty_file_and_non_image(tmp_path):
    (tmp_path / "dir.png").mkdir()
    with pytest.raises(PhotoError, match=r"'dir\.png' is a folder"):
        read_image(tmp_path / "dir.png")
    (tmp_path / "empty.jpg").write_bytes(b"")
    with pytest.raises(PhotoError, match=r"'empty\.jpg' is empty"):
        read_image(tmp_path / "empty.jpg")
    (tmp_path / "notes.png").write_text("these are not pixels\n")
    with pytest.raises(PhotoError, match=r"'notes\.png' is not a JPEG, PNG, TIFF or PPM photo"):
        read_image(tmp_path / "notes.png")


def test_photo_error_is_a_rephoto_error():
    assert issubclass(PhotoError, RephotoError)


# --- writing safety --------------------------------------------------------------------------------


def test_protected_original_is_refused_and_untouched(tmp_path):
    original = tmp_path / "vintage.png"
    write_image(original, gen.upright(5, 5, 3))
    before = sha(original)
    link = tmp_path / "link.png"
    link.symlink_to(original)
    hard = tmp_path / "hard.png"
    os.link(original, hard)
    sneaky = tmp_path / "sub" / ".." / "vintage.png"
    (tmp_path / "sub").mkdir()
    for target in (original, link, hard, sneaky):
        with pytest.raises(PhotoError, match="one of the original photos"):
            write_image(target, gen.upright(5, 5, 3, seed=9), protected=[original])
    assert sha(original) == before
    write_image(tmp_path / "new.png", gen.upright(5, 5, 3), protected=[original])  # others are fine


def test_read_only_file_is_not_replaced(tmp_path):
    original = tmp_path / "keep.tif"
    write_image(original, gen.upright(4, 4, 3))
    before = sha(original)
    os.chmod(original, 0o444)
    with pytest.raises(PhotoError, match=r"Cannot write 'keep\.tif': the file is read-only\."):
        write_image(original, gen.upright(4, 4, 3, seed=2))
    with pytest.raises(PermissionError):  # the guard of the writer itself, for every caller
        pio.atomic_write(original, lambda f: f.write(b"x"))
    assert sha(original) == before and leftovers(tmp_path) == []


def test_protected_relative_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write_image("orig.tif", gen.upright(4, 4, 1))
    with pytest.raises(PhotoError):
        write_image(tmp_path / "orig.tif", gen.upright(4, 4, 1), protected=["orig.tif"])


def test_failed_replace_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "out.png"
    write_image(target, gen.upright(5, 5, 3))
    before = sha(target)

    def fail(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(PhotoError, match=r"Cannot write 'out\.png': No space left on device\."):
        write_image(target, gen.upright(5, 5, 3, seed=4))
    assert sha(target) == before
    assert leftovers(tmp_path) == []


def test_encoder_failing_midway_leaves_the_old_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "out.tif"
    write_image(target, gen.upright(5, 5, 3))
    before = sha(target)
    real = tifffile.imwrite

    def half(f, data, **kwargs):
        real(f, data, **kwargs)
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(tifffile, "imwrite", half)
    with pytest.raises(PhotoError, match="Input/output error"):
        write_image(target, gen.upright(5, 5, 3, seed=4))
    assert sha(target) == before
    assert leftovers(tmp_path) == []


def test_new_files_follow_the_umask_and_old_files_keep_their_mode(tmp_path):
    old = os.umask(0o022)
    try:
        write_image(tmp_path / "new.png", gen.upright(3, 3, 1))
        assert stat.S_IMODE((tmp_path / "new.png").stat().st_mode) == 0o644
        (tmp_path / "private.png").write_bytes(b"")
        os.chmod(tmp_path / "private.png", 0o600)
        write_image(tmp_path / "private.png", gen.upright(3, 3, 1))
        assert stat.S_IMODE((tmp_path / "private.png").stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_writing_through_a_symlink_keeps_the_link(tmp_path):
    real = tmp_path / "real.png"
    write_image(real, gen.upright(3, 3, 1))
    link = tmp_path / "link.png"
    link.symlink_to(real)
    pixels = gen.upright(3, 3, 1, seed=8)
    write_image(link, pixels)
    assert link.is_symlink()
    np.testing.assert_array_equal(read_image(real).pixels, pixels)


@pytest.mark.parametrize(
    "name, pixels, message",
    [
        ("a.jpg", np.zeros((4, 4, 3), np.uint16), "JPEG holds only 8 bits per channel"),
        ("a.jpg", np.zeros((4, 4, 4), np.uint8), "JPEG cannot store transparency"),
        ("a.png", np.zeros((4, 4), np.float32), "pixels must be 8 or 16-bit, not float32"),
        ("a.png", np.zeros((4, 4, 2), np.uint8), r"not \(4, 4, 2\)"),
        ("a.png", np.zeros((0, 4), np.uint8), r"not \(0, 4\)"),
        ("a.bmp", np.zeros((4, 4), np.uint8), "use a name ending in .png, .jpg"),
        ("a", np.zeros((4, 4), np.uint8), "use a name ending in"),
    ],
)
def test_write_refusals(tmp_path, name, pixels, message):
    with pytest.raises(PhotoError, match=message):
        write_image(tmp_path / name, pixels)
    assert list(tmp_path.iterdir()) == []


def test_write_refuses_a_missing_folder_and_bad_quality(tmp_path):
    with pytest.raises(PhotoError, match="does not exist"):
        write_image(tmp_path / "nowhere" / "a.png", np.zeros((2, 2), np.uint8))
    with pytest.raises(PhotoError, match="quality"):
        write_image(tmp_path / "a.jpg", np.zeros((2, 2), np.uint8), quality=0)


def test_exif_too_large_for_jpeg_is_a_photo_error(tmp_path):
    exif = Image.Exif()
    exif[0x010E] = "x" * 70000
    with pytest.raises(PhotoError, match=r"Cannot write 'big\.jpg'"):
        write_image(tmp_path / "big.jpg", gen.upright(4, 4, 3), exif=exif.tobytes())
    assert leftovers(tmp_path) == [] and not (tmp_path / "big.jpg").exists()


# --- values -------------------------------------------------------------------------------------------


def test_to_uint8_rounds_v_over_257():
    v = np.array([0, 128, 129, 257, 32767, 32896, 65406, 65407, 65535], dtype=np.uint16)
    np.testing.assert_array_equal(to_uint8(v), [0, 0, 1, 1, 127, 128, 254, 255, 255])  # 65407/257 = 254.5
    widened = np.arange(256, dtype=np.uint16) * 257
    np.testing.assert_array_equal(to_uint8(widened), np.arange(256))


def test_photo_pixels_are_read_only_but_the_callers_array_is_not():
    mine = np.zeros((2, 3, 3), np.uint8)
    photo = Photo(mine, None, None, None, 8)
    with pytest.raises(ValueError):
        photo.pixels[0, 0, 0] = 1
    mine[0, 0, 0] = 7  # still mine to change
    assert photo.pixels[0, 0, 0] == 7
    with pytest.raises(ValueError, match="bit_depth"):
        Photo(mine, None, None, None, 16)
    with pytest.raises(ValueError, match="shape"):
        Photo(np.zeros((2, 3, 2), np.uint8))


# --- the shared photos -------------------------------------------------------------------------------


def _shared_images():
    """Every decoded image VERIFICATION.json lists, found by its name (folders were renamed)."""
    if not DATA.is_dir():
        return []
    facts = json.loads((DATA / "VERIFICATION.json").read_text())["files"]
    here = {p.name: p for p in DATA.rglob("*") if p.is_file()}
    return [(here.get(Path(name).name), name, fact) for name, fact in sorted(facts.items()) if "shape" in fact]


@needs_data
@pytest.mark.parametrize("path, name, fact", _shared_images() or [(None, "none", {})])
def test_shared_photos_read_like_pillow_reads_them(path, name, fact):
    if path is None:
        pytest.skip(f"{name} is listed in VERIFICATION.json but not present in {DATA}")
    photo = read_image(path)
    assert list(photo.pixels.shape) == fact["shape"]
    assert photo.pixels.dtype == np.dtype(fact["dtype"])
    assert image_size(path) == (fact["shape"][1], fact["shape"][0])
    with Image.open(path) as im:
        mode = {1: "L", 3: "RGB", 4: "RGBA"}[photo.channels]
        theirs = np.asarray(ImageOps.exif_transpose(im).convert(mode))
    diff = np.abs(theirs.astype(int) - photo.pixels)
    if path.suffix.lower() in (".png", ".ppm"):
        assert diff.max() == 0
    else:  # two JPEG decoders may round a few values differently
        assert diff.mean() < 0.5


@needs_data
def test_shared_phone_photo_keeps_its_exif_through_every_format(tmp_path):
    photo = read_image(DATA / "opencv_samples" / "leuvenA.jpg")
    source = exif_of(photo.exif)
    assert source[0x010F] == "Apple"
    for suffix in (".jpg", ".png", ".tif"):
        out = tmp_path / f"leuven{suffix}"
        write_image(out, photo.pixels, exif=photo.exif, icc_profile=photo.icc_profile,
                    protected=[DATA / "opencv_samples" / "leuvenA.jpg"])
        again = exif_of(read_image(out).exif)
        assert again[0x010F] == "Apple" and again[0x0110] == source[0x0110]
        assert again.get_ifd(0x8769).get(0x9003) == source.get_ifd(0x8769).get(0x9003)
