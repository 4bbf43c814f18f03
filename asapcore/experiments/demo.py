"""``python -m asapcore.experiments.demo [-o fig6.png]``: the paper's Fig. 6 as a picture and a table.

A checkerboard square warped onto a trapezoid with linear or flexible side constraints,
beta = 1e-4 (AAAP) and beta = 3 (ASAP); the thin red lines are the true homography's grid,
so every departure from the perspective warp is visible.
"""
from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from ..io.outputs import OutputError, check_output
from ..io.photos import PhotoError, write_image
from ..mesh.grid import Grid
from ..rendering.render import render
from ..transforms.grid_warp import Warp
from .fig6 import CELL_PX, CELLS, FIG6_CASES, SIDE, apply_homography, fig6_setup, run_fig6

PAD = 20
CHECK = 80  # px per checkerboard square: 8 x 8 squares over the 640 px square


def checkerboard(size: int = int(SIDE), square: int = CHECK) -> np.ndarray:
    yy, xx = np.mgrid[0:size, 0:size]
    board = ((xx // square + yy // square) % 2).astype(np.uint8)
    img = np.where(board[..., None] == 1, np.array([40, 40, 40], np.uint8), np.array([235, 225, 200], np.uint8))
    return np.ascontiguousarray(img)


def _render(texture: np.ndarray, warp: Warp, shape: tuple[int, int], offset: float) -> np.ndarray:
    """The exact render, shifted by ``offset`` px so the figure has a white margin."""
    shifted = Warp.from_vertices(warp.grid, warp.vertices + offset)
    image, mask = render(texture, shifted, shape)
    return np.where(mask[..., None], image, 255).astype(np.uint8)


def _draw_truth(img: np.ndarray, H: np.ndarray, offset: float) -> None:
    grid, _, _ = fig6_setup()
    pts = apply_homography(H, grid.vertices).reshape(CELLS + 1, CELLS + 1, 2) + offset
    for lines in (pts[::4], pts.transpose(1, 0, 2)[::4]):
        for line in lines:
            cv2.polylines(img, [np.round(line * 4).astype(np.int32)], False, (200, 30, 30), 1, cv2.LINE_AA, shift=2)


def render_figure() -> tuple[np.ndarray, list]:
    grid, H, _ = fig6_setup()
    tex = checkerboard()
    size = int(SIDE) + 2 * PAD
    panels, results = [], []
    # the truth drawn through the same renderer: a fine mesh following the homography exactly
    fine = Grid(CELLS * 8, CELLS * 8, CELL_PX / 8, origin=(0.0, 0.0))
    truth = _render(tex, Warp.from_vertices(fine, apply_homography(H, fine.vertices)), (size, size), PAD)
    _draw_truth(truth, H, PAD)
    for kind, beta in FIG6_CASES:
        r = run_fig6(kind, beta)
        results.append(r)
        img = _render(tex, r.warp, (size, size), PAD)
        _draw_truth(img, H, PAD)
        label = f"{kind}, beta={beta:g}: RMS {r.rms_to_homography:.1f} px, bend {r.max_bend:.2f} px"
        cv2.putText(img, label, (PAD, size - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        panels.append(img)
    cv2.putText(truth, "homography (truth)", (PAD, size - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    src = np.full_like(truth, 255)
    src[PAD : PAD + int(SIDE), PAD : PAD + int(SIDE)] = tex
    cv2.putText(src, "source square (32 x 32 cells)", (PAD, size - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    top = np.concatenate([src, panels[0], panels[1]], axis=1)
    bottom = np.concatenate([truth, panels[2], panels[3]], axis=1)
    return np.concatenate([top, bottom], axis=0), results


def main(argv: list[str] | None = None, out_stream=None, err_stream=None) -> int:
    out_stream = out_stream or sys.stdout
    err_stream = err_stream or sys.stderr
    parser = argparse.ArgumentParser(prog="python -m asapcore.experiments.demo", description=__doc__.split("\n\n")[0])
    parser.add_argument("-o", "--output", default="fig6.png", help="PNG to write (default fig6.png)")
    parser.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    args = parser.parse_args(argv)
    try:
        out = check_output(args.output, overwrite=args.overwrite, kinds=("image",))
    except OutputError as exc:
        print(f"rephoto: {exc}", file=err_stream)
        return 2
    figure, results = render_figure()
    try:
        write_image(out, figure)
    except PhotoError as exc:
        print(f"rephoto: {exc}", file=err_stream)
        return 2
    print(f"{'boundary':<10} {'beta':>7} {'RMS to H px':>12} {'max to H px':>12} {'RMS to bilinear px':>19} {'max bend px':>12}",
          file=out_stream)
    for r in results:
        print(
            f"{r.kind:<10} {r.beta:7.0e} {r.rms_to_homography:12.2f} {r.max_to_homography:12.2f} "
            f"{r.rms_to_bilinear:19.3f} {r.max_bend:12.3f}", file=out_stream
        )
    print(f"wrote {out}", file=out_stream)
    return 0


if __name__ == "__main__":
    sys.exit(main())
