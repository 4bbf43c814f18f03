"""Headers read by Pillow's lazy open (asapcore.io.headers): the size and metadata it gives, and
hostile headers refused in one line, read in a child process capped at 2 GiB of address space."""
from __future__ import annotations

import io
import json
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from data_gen import images as gen
from PIL import Image

from asapcore.experiments import fuzz
from asapcore.io import headers
from asapcore.io.photos import image_size, read_image

ROOT = Path(__file__).resolve().parents[1]


def _jpeg_segment(marker: int, payload: bytes) -> bytes:
    return bytes([0xFF, marker]) + struct.pack(">H", len(payload) + 2) + payload


def _sof(width: int, height: int) -> bytes:
    return _jpeg_segment(0xC0, struct.pack(">BHHB", 8, height, width, 3) + bytes([1, 0x11, 0, 2, 0x11, 1, 3, 0x11, 1]))


def test_pillow_gives_size_icc_and_exif_of_every_format(tmp_path):
    icc, exif = gen.icc_profile(), gen.exif_bytes(6)
    pixels = gen.upright(12, 20, 3)
    Image.fromarray(pixels).save(tmp_path / "a.jpg", icc_profile=icc, exif=exif)
    (tmp_path / "a.png").write_bytes(gen.png_bytes(pixels, icc=icc, exif=exif))
    (tmp_path / "late.png").write_bytes(gen.png_bytes(pixels, exif=exif, exif_after_idat=True))
    (tmp_path / "a.ppm").write_bytes(gen.pnm_bytes(pixels))
    for name in ("a.jpg", "a.png"):
        h = headers.read_header(tmp_path / name)
        assert (h.width, h.height, h.orientation) == (20, 12, 6) and h.upright_size == (12, 20)
        assert h.icc_profile == icc and h.exif is not None and h.exif.startswith(b"Exif\0\0")
        assert Image.Exif().load(h.exif) is None  # parses
    late = headers.read_header(tmp_path / "late.png")  # beyond what the lazy open reaches
    assert late.orientation == 6 and late.exif is not None
    pnm = headers.read_header(tmp_path / "a.ppm")
    assert (pnm.width, pnm.height, pnm.icc_profile, pnm.exif) == (20, 12, None, None)


def test_a_big_icc_profile_is_kept(tmp_path):
    """Pillow's own cap on an iCCP chunk is 1 MB; camera and printer profiles can be larger."""
    icc = gen.icc_profile() + bytes(range(256)) * 8000  # 2 MB
    pixels = gen.upright(6, 8, 3)
    (tmp_path / "big.png").write_bytes(gen.png_bytes(pixels, icc=icc))
    assert read_image(tmp_path / "big.png").icc_profile == icc


HOSTILE = {
    # an iCCP chunk of 1 MB that inflates to 1 GB of zeros
    "iccp_bomb.png": lambda: (gen.png_bytes(gen.upright(4, 4, 3))[:33]
                              + gen.png_chunk(b"iCCP", b"x\0\0" + zlib.compress(bytes(1 << 30), 9))
                              + gen.png_bytes(gen.upright(4, 4, 3))[33:]),
    # a JPEG header declaring 65500 x 65500 (4.3 gigapixels)
    "huge.jpg": lambda: b"\xff\xd8" + _sof(65500, 65500) + b"\xff\xd9",
    # 60,000 ICC segments of 1 KB each before the frame header
    "many_app2.jpg": lambda: b"\xff\xd8" + b"".join(
        _jpeg_segment(0xE2, b"ICC_PROFILE\0" + bytes([k % 255 + 1, 255]) + bytes(1000)) for k in range(60000))
        + _sof(8, 8) + b"\xff\xd9",
    # a binary PPM declaring 14000 x 14000 with 10 bytes of samples
    "short.ppm": lambda: b"P6\n14000 14000\n255\n" + bytes(10),
    "maxval.ppm": lambda: b"P6\n4 4\n70000\n" + bytes(96),
    # a PNG whose IHDR checksum is wrong
    "crc.png": lambda: gen.png_bytes(gen.upright(4, 4, 3))[:29] + b"\0\0\0\0" + gen.png_bytes(gen.upright(4, 4, 3))[33:],
    # a JPEG cut inside its header
    "cut.jpg": lambda: b"\xff\xd8" + _jpeg_segment(0xE1, b"Exif\0\0" + bytes(3000))[:900],
}

_CHILD = """
import json, sys, time
from asapcore.experiments.fuzz import _cap_memory
_cap_memory()
from asapcore.io.photos import PhotoError, image_size, read_image
out = {}
for path in sys.argv[1:]:
    for call in (image_size, read_image):
        t0 = time.perf_counter()
        try:
            call(path)
            result = "read"
        except PhotoError as exc:
            result = str(exc)
        except MemoryError:
            result = "MemoryError"
        out[path + ":" + call.__name__] = [result, time.perf_counter() - t0]
print(json.dumps(out))
"""


def test_hostile_headers_are_refused_in_one_line_under_a_memory_cap(tmp_path):
    paths = []
    for name, make in HOSTILE.items():
        path = tmp_path / name
        path.write_bytes(make())
        paths.append(str(path))
    done = subprocess.run([sys.executable, "-c", _CHILD, *paths], capture_output=True, text=True, timeout=300,
                          cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stderr == ""
    results = json.loads(done.stdout)
    for key, (message, _seconds) in results.items():
        name = Path(key.split(":")[0]).name
        if key.endswith(("huge.jpg:image_size", "many_app2.jpg:image_size")):
            # a valid header, and a size is all it asks for: the pixel limit is the caller's (limits.photo_size)
            assert message == "read"
            continue
        assert message not in ("read", "MemoryError"), key
        assert f"'{name}'" in message and "\n" not in message, (key, message)
    assert "65500 x 65500" in results[f"{tmp_path / 'huge.jpg'}:read_image"][0]
    assert "truncated" in results[f"{tmp_path / 'short.ppm'}:image_size"][0]
    assert "inflates to more than 64 MB" in results[f"{tmp_path / 'iccp_bomb.png'}:image_size"][0]
    assert "checksum" in results[f"{tmp_path / 'crc.png'}:image_size"][0]
    assert fuzz.MEMORY_CAP <= 2 << 30  # the cap the fuzz workers run under


def test_the_header_walk_never_decodes(tmp_path, monkeypatch):
    """image_size on a 196-megapixel PNG declared in 100 bytes: the header alone, at once."""
    import cv2

    (tmp_path / "b.png").write_bytes(fuzz.header_bomb(14000, 14000))
    buf = io.BytesIO()
    Image.fromarray(np.zeros((30, 40, 3), np.uint8)).save(buf, "JPEG")
    (tmp_path / "a.jpg").write_bytes(buf.getvalue())
    from PIL import ImageFile

    monkeypatch.setattr(cv2, "imdecode", lambda *a: pytest.fail("decoded"))
    monkeypatch.setattr(ImageFile.ImageFile, "load", lambda *a: pytest.fail("Pillow decoded"))
    assert image_size(tmp_path / "b.png") == (14000, 14000)
    assert image_size(tmp_path / "a.jpg") == (40, 30)
