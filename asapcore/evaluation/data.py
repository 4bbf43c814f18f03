"""Image pairs with a ground-truth homography, read from the team's data folder.

Every pair is returned the same way round: ``H`` maps pixel ``(x, y, 1)`` of the *first*
image to the second (``x2 ~ H x1``, OpenCV's 0-based pixel centres).  The first image is the
one lines are detected in and the one that is warped (the moving photo); the second is the
reference frame.  HPatches and Oxford store ``1 -> k`` directly; the CMP models map B -> A
(MANIFEST.md), so for the pair A -> B the inverse of the model is used.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ..errors import RephotoError

__all__ = ["PlanarPair", "planar_pairs", "read_matrix", "apply_homography", "DataError", "CMP_NAMES"]

CMP_NAMES = ("adam", "WhiteBoard", "BostonLib", "Brussels", "BruggeSquare")


class DataError(RephotoError):
    """The data folder lacks a file or holds one that cannot be read."""


@dataclass(frozen=True)
class PlanarPair:
    """Two photos of a plane and the homography between them.

    Attributes
    ----------
    name : e.g. ``"graf 1->3"``.
    set : ``"hpatches"``, ``"oxford"`` or ``"cmp"``.
    first, second : paths of the two images.
    H : (3, 3) array mapping the first image's pixels to the second's.
    """

    name: str
    set: str
    first: Path
    second: Path
    H: np.ndarray

    def load(self) -> tuple[np.ndarray, tuple[int, int]]:
        """The first image in grey (uint8) and the second image's ``(width, height)``."""
        a = cv2.imread(str(self.first), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(self.second), cv2.IMREAD_GRAYSCALE)
        if a is None or b is None:
            raise DataError(f"cannot read the images of {self.name} ({self.first.name}, {self.second.name})")
        return a, (b.shape[1], b.shape[0])


def apply_homography(H: np.ndarray, points) -> np.ndarray:
    """``H`` applied to (n, 2) points (NaN where a point maps to infinity)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    q = np.c_[p, np.ones(len(p))] @ np.asarray(H, dtype=float).T
    with np.errstate(divide="ignore", invalid="ignore"):
        return q[:, :2] / q[:, 2:3]


def read_matrix(path: Path) -> np.ndarray:
    """A 3x3 matrix from plain text (nine numbers) or from the ``<data>`` of an OpenCV XML file.

    The Oxford XML files lack the ``<?xml?>`` prolog that ``cv2.FileStorage`` insists on, so
    the numbers are read from the text directly.
    """
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DataError(f"cannot read {path}: {exc.strerror or exc}") from None
    m = re.search(r"<data>(.*?)</data>", text, re.S)
    body = m.group(1) if m else text
    try:
        values = [float(v) for v in body.split()]
    except ValueError:
        raise DataError(f"{path} does not hold a 3x3 matrix of numbers") from None
    if len(values) != 9:
        raise DataError(f"{path} holds {len(values)} numbers, not the 9 of a 3x3 matrix")
    return np.array(values).reshape(3, 3)


def _first(folder: Path, *names: str) -> Path:
    for n in names:
        if (folder / n).exists():
            return folder / n
    raise DataError(f"none of {', '.join(names)} is in {folder}")


def planar_pairs(datadir, sets=("hpatches", "oxford", "cmp")) -> list[PlanarPair]:
    """Every ground-truth pair of the requested sets found under ``datadir``.

    Raises
    ------
    DataError
        When ``datadir`` holds none of the sets, or a set's folder is incomplete.
    """
    root = Path(datadir)
    if not root.is_dir():
        raise DataError(f"the data folder {root} does not exist")
    out: list[PlanarPair] = []
    if "hpatches" in sets and (root / "hpatches_v_dogman").is_dir():
        f = root / "hpatches_v_dogman"
        for k in range(2, 7):
            out.append(PlanarPair(f"dogman 1->{k}", "hpatches", f / "1.ppm", f / f"{k}.ppm", read_matrix(f / f"H_1_{k}")))
    if "oxford" in sets and (root / "oxford_graf").is_dir():
        f = root / "oxford_graf"
        for k in range(2, 7):
            h = _first(f, f"H1to{k}p", f"H1to{k}p.xml")
            out.append(PlanarPair(f"graf 1->{k}", "oxford", f / "img1.ppm", f / f"img{k}.ppm", read_matrix(h)))
    if "cmp" in sets and (root / "cmp_homogr_subset").is_dir():
        f = root / "cmp_homogr_subset"
        for name in CMP_NAMES:
            a = _first(f, f"{name}A.png", f"{name}A.jpg")
            b = _first(f, f"{name}B.png", f"{name}B.jpg")
            model = read_matrix(f / f"{name}_model.txt")  # B -> A
            H = np.linalg.inv(model)
            out.append(PlanarPair(f"{name} A->B", "cmp", a, b, H / H[2, 2]))
    if not out:
        raise DataError(f"{root} holds none of hpatches_v_dogman, oxford_graf, cmp_homogr_subset")
    return out
