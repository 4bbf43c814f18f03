"""A small two-photo session whose photos carry distinct ICC profiles and EXIF, for export tests.

The reference (vintage) photo is an 8-bit RGB PNG, the moving (modern) photo a 16-bit RGB TIFF:
so an export shows which photo's metadata it carries, and whether 16 bits were kept or reduced.
Written with tifffile/Pillow/OpenCV, not with the code under test.
"""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import tifffile
from PIL import Image

from . import images as gen

#: moving = A @ reference (x, y, 1): a slight scale, turn and shift
AFFINE = np.array([[1.04, 0.03, 9.0], [-0.02, 1.03, 5.0]])

REFERENCE_MAKE, MOVING_MAKE = "Voigtlaender", "Fujifilm"


def texture(width: int, height: int, seed: int = 1) -> np.ndarray:
    """An RGB float picture in [0, 1] with edges and gradients (something to warp)."""
    y, x = np.mgrid[0:height, 0:width].astype(float)
    img = np.stack([0.2 + 0.6 * x / width, 0.3 + 0.5 * y / height, 0.5 + 0.3 * np.sin(x / 9.0) * np.cos(y / 7.0)], -1)
    rng = np.random.default_rng(seed)
    for _ in range(12):
        x0, y0 = rng.integers(0, width - 30), rng.integers(0, height - 30)
        img[y0:y0 + rng.integers(10, 30), x0:x0 + rng.integers(10, 30)] = rng.uniform(0.05, 0.95, 3)
    return np.clip(img, 0, 1)


def _exif(make: str) -> bytes:
    exif = Image.Exif()
    exif.load(gen.exif_bytes(1, make=make))
    return exif.tobytes()


def reference_icc() -> bytes:
    """An RGB profile told apart from the moving photo's: the same sRGB with another creator
    field and no profile ID (valid to libpng and lcms, unlike a Lab profile in an RGB PNG)."""
    icc = gen.icc_profile()
    return icc[:80] + b"rpht" + bytes(16) + icc[100:]


def _moved(point) -> tuple[float, float]:
    x, y = AFFINE @ np.array([point[0], point[1], 1.0])
    return float(x), float(y)


def make_session(folder: Path, width: int = 240, height: int = 180) -> Path:
    """Write ``vintage.png``, ``modern.tif`` and ``job.rephoto.json`` into ``folder``; return the session."""
    from asapcore import LinePair
    from asapcore.io import session as sessions

    folder = Path(folder)
    ref = (texture(width, height) * 255).round().astype(np.uint8)
    ref_path = folder / "vintage.png"
    Image.fromarray(ref).save(ref_path, icc_profile=reference_icc(), exif=_exif(REFERENCE_MAKE))
    # the moving photo: the reference texture seen through AFFINE, at 16 bits
    big = cv2.warpAffine(texture(width, height).astype(np.float32), AFFINE, (width + 20, height + 12),
                         flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    mov = (np.clip(big, 0, 1) * 65535).round().astype(np.uint16)
    mov_path = folder / "modern.tif"
    icc = gen.icc_profile()
    tifffile.imwrite(mov_path, mov, photometric="rgb", iccprofile=icc, metadata=None,
                     extratags=[(0x010F, "s", 0, MOVING_MAKE, True)])
    segments = [((20.0, 20.0), (200.0, 24.0)), ((30.0, 150.0), (210.0, 140.0)),
                ((25.0, 30.0), (35.0, 160.0)), ((215.0, 20.0), (205.0, 150.0))]
    pairs = tuple(LinePair(moving=(_moved(a), _moved(b)), reference=(a, b), id=k + 1)
                  for k, (a, b) in enumerate(segments))
    s = sessions.Session(ref_path, mov_path, line_pairs=pairs)
    path = folder / "job.rephoto.json"
    sessions.save(s, path)
    return path
