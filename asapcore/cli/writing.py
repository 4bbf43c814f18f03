"""The commands that write a picture or a mesh: ``warp``, ``composite``, ``export-mesh``.

Pictures go through the one export path (:mod:`asapcore.io.export`) that the app's File >
Export takes; every output passes the one output guard first.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np

from .common import CliError, check_output, load, load_args, solved

__all__ = ["cmd_warp", "cmd_composite", "cmd_export_mesh", "PROGRESS_PIXELS"]

#: outputs above this many pixels show a progress bar on an interactive terminal
PROGRESS_PIXELS = 4_000_000


def progress_bar(stream: TextIO, label: str) -> Callable[[float], None]:
    last = [-1]

    def report(fraction: float) -> None:
        pct = int(fraction * 100)
        if pct == last[0]:
            return
        last[0] = pct
        filled = pct // 4
        stream.write(f"\r{label} [{'#' * filled}{'.' * (25 - filled)}] {pct:3d}%")
        if fraction >= 1.0:
            stream.write("\n")
        stream.flush()

    return report



def warped(s, args, stream) -> tuple:
    """Solve the session and render its moving photo in the reference frame."""
    from ..io.photos import read_image
    from ..limits import photo_size
    from ..rendering.render import render

    warp = solved(s, args, stream)
    moving = read_image(s.moving_path)
    width, height = photo_size(s.reference_path, "reference")
    progress = None
    if stream.isatty() and width * height > PROGRESS_PIXELS:
        progress = progress_bar(stream, "rendering")
    quality = "preview" if getattr(args, "preview", False) else "exact"
    interpolation = getattr(args, "interpolation", "bilinear")
    image, mask = render(moving.pixels, warp, (height, width), quality=quality, interpolation=interpolation, progress=progress)
    return warp, moving, image, mask


def cmd_warp(args, out_stream, err_stream) -> int:
    from ..io.export import write_warped

    s = load(args.session, None, args.beta) if args.method == "homography" else None
    if s is None or s.mode != "perspective":
        # a rephoto session: every method of the registry, the homography among them
        s = load_args(args)
    if s.mode == "perspective":
        # the perspective mode's own answers (--method homography: its global correction)
        from ..perspective.cli import cmd_warp_perspective

        return cmd_warp_perspective(s, args, out_stream, err_stream, check_output)
    inputs = (s.reference_path, s.moving_path, args.session)
    check_output(Path(args.output), args.overwrite, inputs)  # before the render: fail fast
    warp, moving, image, mask = warped(s, args, err_stream)
    done = write_warped(args.output, image, mask, moving, transform=warp, transparent=not args.opaque,
                        quality=args.quality, overwrite=args.overwrite, protected=inputs)
    for note in done.notes:
        print(f"rephoto: {note}", file=err_stream)
    print(f"wrote {done.path} ({done.width} x {done.height}, {len(warp.folded_cells)} folded cells)", file=out_stream)
    return 0


def cmd_composite(args, out_stream, err_stream) -> int:
    from ..io.export import write_composite
    from ..io.photos import read_image

    s = load_args(args)
    inputs = (s.reference_path, s.moving_path, args.session)
    check_output(Path(args.output), args.overwrite, inputs)
    if not 0.0 <= args.opacity <= 1.0:
        raise CliError("--opacity must be between 0 and 1")
    warp, _, image, mask = warped(s, args, err_stream)
    reference = read_image(s.reference_path)
    done = write_composite(args.output, args.mode, reference, image, mask, transform=warp, opacity=args.opacity,
                           checker_size=args.checker_size, quality=args.quality, overwrite=args.overwrite,
                           protected=inputs)
    for note in done.notes:
        print(f"rephoto: {note}", file=err_stream)
    print(f"wrote {done.path} ({args.mode}, {done.width} x {done.height})", file=out_stream)
    return 0


def cmd_export_mesh(args, out_stream, err_stream) -> int:
    from ..io.photos import atomic_write
    from ..limits import photo_size
    from ..rendering.render import sample_map
    from ..transforms.degenerate import check_warp

    s = load_args(args)
    out = check_output(Path(args.output), args.overwrite, (s.reference_path, s.moving_path, args.session),
                        kinds=("mesh",))
    warp = solved(s, args, err_stream).grid_warp
    if warp is None:
        raise CliError(f"the method {s.method.name!r} has no quad mesh to export; use a grid method (aaap, asap, aaap-h ...)")
    check_warp(warp)
    g = warp.grid
    mesh = {
        "format": "rephoto-mesh",
        "version": 1,
        "coordinates": "pixels; x right, y down, origin at the top-left pixel's centre",
        "grid": {"nx": g.nx, "ny": g.ny, "cell_size": g.cell_size, "origin": list(g.origin)},
        "cells": "vertex (i, j) has index j * (nx + 1) + i; cell corners TL, TR, BR, BL",
        "source_vertices": g.vertices.tolist(),
        "deformed_vertices": warp.vertices.tolist(),
        "folded_cells": warp.folded_cells.tolist(),
        "energy": warp.energy,
    }
    if out.suffix.lower() == ".json":
        text = json.dumps(mesh, indent=1).encode("utf-8")
        atomic_write(out, lambda f: f.write(text))
        print(f"wrote {out} ({g.n_vertices} vertices)", file=out_stream)
        return 0
    width, height = photo_size(s.reference_path, "reference")
    mw, mh = photo_size(s.moving_path, "moving")
    map_x, map_y, mask = sample_map(warp, (height, width), "exact", image_shape=(mh, mw))
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)

    def write(f):
        np.savez_compressed(
            f,
            source_vertices=g.vertices,
            deformed_vertices=warp.vertices,
            cells=g.cells,
            grid=np.array([g.nx, g.ny, g.cell_size, g.origin[0], g.origin[1]]),
            # per reference pixel: where to sample the moving photo (cv2.remap maps), and the
            # displacement from the reference pixel to it; NaN where nothing covers the pixel
            map_x=np.where(mask, map_x, np.nan).astype(np.float32),
            map_y=np.where(mask, map_y, np.nan).astype(np.float32),
            displacement=np.stack([np.where(mask, map_x - xx, np.nan), np.where(mask, map_y - yy, np.nan)], -1).astype(np.float32),
            mask=mask,
        )

    atomic_write(out, write)
    print(f"wrote {out} ({g.n_vertices} vertices, {width} x {height} displacement map)", file=out_stream)
    return 0

