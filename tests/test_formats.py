"""The one list of formats (asapcore.io.formats): every ending offered really opens or writes."""
from __future__ import annotations

import io

import cv2
import numpy as np
import pytest
from PIL import Image

from asapcore import cli
from asapcore.io import formats, outputs
from asapcore.io import photos as photo_io
from asapcore.io.photos import read_image, write_image

PIXELS = np.random.default_rng(4).integers(0, 256, (9, 13, 3), endpoint=False).astype(np.uint8)


def _write_independently(path, suffix):
    """A photo with that ending written by Pillow or OpenCV (not by the code under test);
    returns the pixels a correct reader must give."""
    if suffix in (".jpg", ".jpeg"):
        Image.fromarray(PIXELS).save(path, format="JPEG", quality=100, subsampling=0)
        return None  # lossy: compared loosely
    if suffix == ".pgm":
        cv2.imwrite(str(path), PIXELS[..., 0])
        return PIXELS[..., 0]
    if suffix == ".pbm":
        bits = PIXELS[..., 0] > 127
        Image.fromarray(bits).save(path, format="PPM")  # mode "1" is written as P4
        return np.where(bits, 255, 0).astype(np.uint8)
    if suffix in (".ppm", ".pnm"):
        Image.fromarray(PIXELS).save(path, format="PPM")
        return PIXELS
    fmt = {".png": "PNG", ".tif": "TIFF", ".tiff": "TIFF"}[suffix]
    Image.fromarray(PIXELS).save(path, format=fmt)
    return PIXELS


@pytest.mark.parametrize("suffix", formats.READ_SUFFIXES)
def test_every_offered_photo_ending_opens(tmp_path, suffix):
    path = tmp_path / f"photo{suffix}"
    truth = _write_independently(path, suffix)
    photo = read_image(path)
    assert photo.pixels.shape[:2] == PIXELS.shape[:2]
    if truth is None:
        assert np.abs(photo.pixels.astype(int) - PIXELS).mean() < 8
    else:
        assert np.array_equal(photo.pixels, truth)
    assert photo_io.image_size(path) == (13, 9)


@pytest.mark.parametrize("suffix", tuple(formats.WRITE_SUFFIXES))
def test_every_offered_output_ending_writes_and_reads_back(tmp_path, suffix):
    path = tmp_path / f"out{suffix}"
    write_image(path, PIXELS)
    back = read_image(path).pixels
    assert formats.write_format(path) == formats.WRITE_SUFFIXES[suffix]
    if formats.holds_alpha(formats.write_format(path)):  # the lossless ones
        assert np.array_equal(back, PIXELS)
    else:
        assert np.abs(back.astype(int) - PIXELS).mean() < 8
    code = cli.main(["warp", "missing.rephoto.json", "-o", str(tmp_path / f"cli{suffix}")], io.StringIO(), io.StringIO())
    assert code == 2  # refused for the missing session, not for the ending


def test_the_guard_the_writer_and_the_cli_read_the_same_list(tmp_path):
    assert outputs.KINDS["image"] == tuple(formats.WRITE_SUFFIXES)
    assert set(photo_io.WRITE_SUFFIXES) == set(formats.WRITE_SUFFIXES)
    assert photo_io.READ_FORMATS == formats.READ_FORMATS
    help_text = io.StringIO()
    cli.build_parser()._subparsers._group_actions[0].choices["warp"].print_help(help_text)
    assert ", ".join(formats.WRITE_SUFFIXES) in " ".join(help_text.getvalue().split())
    for suffix in (".bmp", ".webp", ".gif"):  # not offered, and refused in words
        with pytest.raises(outputs.OutputError, match="name ending in"):
            outputs.check_output(tmp_path / f"x{suffix}")
        with pytest.raises(photo_io.PhotoError, match="use a name ending in"):
            write_image(tmp_path / f"x{suffix}", PIXELS)
    assert formats.name_filter("read") == "Photos (" + " ".join("*" + s for s in formats.READ_SUFFIXES) + ")"
