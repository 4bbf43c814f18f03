"""Renderer benchmarks: exact and preview renders of a 1 MP output, and a 24 MP export.

``render_benchmarks()`` returns rows ``(name, value, unit, note)`` for ``python -m
asapcore.bench.solver``; ``python -m asapcore.bench.render`` prints them alone.

Times are the best of several runs (the machine may be shared; the median is in the note).
The 24 MP export runs in a child process so that its peak resident set size (``VmHWM``, reset
with ``/proc/self/clear_refs`` once the input photo is made) is its own; it includes the
interpreter, the libraries and the 72 MB input photo.  The note also gives the peak of numpy
allocations seen by ``tracemalloc`` during the render (OpenCV's internal buffers are not
counted there; RSS counts everything).
"""
from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np

from ..mesh.grid import Grid
from ..solve.constraints import LinePair
from ..solve.solver import Warper
from ..transforms.grid_warp import Warp

__all__ = ["render_benchmarks", "realistic_warp", "textured_image"]

#: 1 MP output (1152 x 868 = 1.0 million pixels) and the 24 MP export
ONE_MP = (868, 1152)
EXPORT = (4000, 6000)


def _field(points: np.ndarray, width: float, height: float, amount: float) -> np.ndarray:
    """A smooth displacement (n, 2): a slight perspective tilt, a rotation and a bulge."""
    x = points[:, 0] / width - 0.5
    y = points[:, 1] / height - 0.5
    dx = amount * (0.6 * x * y + 0.4 * np.sin(2.0 * y) + 0.2)
    dy = amount * (-0.5 * x * x + 0.3 * x + 0.25 * np.cos(3.0 * x) - 0.1)
    return np.stack([dx, dy], axis=1)


def realistic_warp(width: int, height: int, cells: int = 60, amount: float | None = None, seed: int = 0) -> Warp:
    """An AAAP warp like a re-photography session: six line pairs moved by a smooth field.

    Parameters
    ----------
    width, height : the moving photo's size.
    cells : grid cells along the long side.
    amount : displacement scale in pixels (default 4 % of the width: 46 px at 1152 px).
    seed : varies the lines.
    """
    rng = np.random.default_rng(seed)
    amount = 0.04 * width if amount is None else amount
    grid = Grid.for_image(width, height, cells=cells)
    warper = Warper(grid, alpha=1.0, beta=1e-3)
    pairs = []
    for k in range(6):
        a = rng.uniform([0.1 * width, 0.1 * height], [0.9 * width, 0.9 * height])
        angle = rng.uniform(0, np.pi)
        length = rng.uniform(0.2, 0.35) * max(width, height)
        b = np.clip(a + length * np.array([np.cos(angle), np.sin(angle)]), [0.05 * width, 0.05 * height],
                    [0.95 * width, 0.95 * height])
        ends = np.stack([a, b])
        ref = ends + _field(ends, width, height, amount)
        pairs.append(LinePair(moving=(tuple(a), tuple(b)), reference=(tuple(ref[0]), tuple(ref[1])), id=k))
    return warper.solve(pairs)


def textured_image(height: int, width: int, channels: int = 3, dtype=np.uint8, seed: int = 0) -> np.ndarray:
    """A textured test picture (h, w[, c]): smooth gradients plus fine noise."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    top = 255.0 if dtype == np.uint8 else 65535.0
    planes = []
    for c in range(channels):
        base = 0.5 + 0.25 * np.sin(xx / (37.0 + 11 * c)) * np.cos(yy / (23.0 + 7 * c))
        planes.append(base + 0.1 * rng.random((height, width), dtype=np.float32))
    img = np.clip(np.stack(planes, axis=-1), 0, 1) * top
    img = img.astype(dtype)
    return img[..., 0] if channels == 1 else img


def _best_of(fn, repeat: int) -> tuple[float, float]:
    """Best and median wall time (ms) of ``repeat`` calls after one warm-up."""
    fn()
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t0) * 1e3)
    return float(np.min(times)), float(np.median(times))


def preview_error(warp: Warp, out_shape, scale: float = 1.0) -> tuple[float, float, float]:
    """Sampling-position error of the preview against the exact map.

    Returns
    -------
    p999, max : 99.9th percentile and maximum distance (moving-photo pixels) over the pixels
        both maps cover.
    mask_mismatch : fraction of output pixels where the two masks differ.
    """
    from ..rendering.render import sample_map

    ex, ey, em = sample_map(warp, out_shape, "exact", scale)
    px, py, pm = sample_map(warp, out_shape, "preview", scale)
    both = em & pm
    err = np.hypot(ex - px, ey - py)[both]
    return float(np.percentile(err, 99.9)), float(err.max()), float(np.mean(em != pm))


def _export_child() -> None:
    """Run in a child process: time a 24 MP exact export and print JSON on stdout."""
    import tracemalloc

    from ..rendering.render import render

    def rss_mb(field: str) -> float:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field):
                    return int(line.split()[1]) / 1024.0
        return float("nan")

    h, w = EXPORT
    image = textured_image(h, w, 3, np.uint8)
    warp = realistic_warp(w, h)
    base = rss_mb("VmRSS:")
    # forget the peak of making the test image: VmHWM restarts from the current RSS
    with open("/proc/self/clear_refs", "w") as fh:
        fh.write("5")
    tracemalloc.start()
    calls: list[float] = []
    t0 = time.perf_counter()
    out, mask = render(image, warp, (h, w), quality="exact", progress=calls.append)
    elapsed = time.perf_counter() - t0
    _, numpy_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(json.dumps({
        "seconds": elapsed, "peak_rss_mb": rss_mb("VmHWM:"), "baseline_rss_mb": base,
        "numpy_peak_mb": numpy_peak / 2**20, "progress_calls": len(calls), "covered": float(mask.mean()),
    }))


def render_benchmarks(quick: bool = False) -> list[tuple[str, float, str, str]]:
    """Rows ``(name, value, unit, note)`` measured on this machine."""
    from ..rendering.render import render, render_with_info

    repeat = 5 if quick else 15
    h, w = ONE_MP
    warp = realistic_warp(w, h)
    rgb8 = textured_image(h, w, 3, np.uint8)
    rgba16 = textured_image(h, w, 4, np.uint16)
    bgra8 = textured_image(h, w, 4, np.uint8)  # what the GUI's preview passes
    rows = []
    info = render_with_info(rgb8, warp, (h, w)).info
    shape = f"{w}x{h} out"
    for name, img, quality, interp in [
        ("render.exact_1mp_rgb8_bilinear", rgb8, "exact", "bilinear"),
        ("render.exact_1mp_rgb8_bicubic", rgb8, "exact", "bicubic"),
        ("render.exact_1mp_rgba16_bilinear", rgba16, "exact", "bilinear"),
        ("render.preview_1mp_rgb8_bilinear", rgb8, "preview", "bilinear"),
        ("render.preview_1mp_bgra8_bilinear", bgra8, "preview", "bilinear"),
    ]:
        best, median = _best_of(lambda img=img, quality=quality, interp=interp: render(
            img, warp, (h, w), quality=quality, interpolation=interp), repeat)
        target = {"exact": " (target <= 40 ms)", "preview": " (target <= 8 ms)"}[quality] if interp == "bilinear" and img is not rgba16 else ""
        rows.append((name + "_ms", best, "ms", f"best of {repeat}, median {median:.1f}; {shape}{target}"))
    p999, worst, mismatch = preview_error(warp, (h, w))
    rows.append(("render.preview_position_error_p99.9", p999, "px",
                 f"max {worst:.3f} px, masks differ on {100 * mismatch:.4f} % of pixels (target <= 0.25 px)"))
    p999, worst, _ = preview_error(warp, (h // 4, w // 4), 0.25)
    rows.append(("render.preview_position_error_p99.9_scale0.25", p999 * 0.25, "px",
                 f"in output px ({p999:.3f} moving-photo px), max {worst * 0.25:.3f} output px"))
    rows.append(("render.folded_cells_1mp_warp", float(info.folded_cells), "", f"{info.overlap_pixels} overlapping px"))
    if not quick:
        res = subprocess.run([sys.executable, "-c", "from asapcore.bench.render import _export_child; _export_child()"],
                             capture_output=True, text=True, check=True)
        export = json.loads(res.stdout.strip().splitlines()[-1])
        eh, ew = EXPORT
        rows.append(("render.export_24mp_exact_rgb8", export["seconds"], "s",
                     f"{ew}x{eh} from a {ew}x{eh} photo, {export['progress_calls']} bands (target <= 3 s)"))
        rows.append(("render.export_24mp_peak_rss", export["peak_rss_mb"], "MB",
                     f"whole child process, input image {export['baseline_rss_mb']:.0f} MB RSS before; numpy "
                     f"allocations peak {export['numpy_peak_mb']:.0f} MB (target <= 1536 MB)"))
    return rows


def main() -> int:
    quick = "--quick" in sys.argv
    for name, value, unit, note in render_benchmarks(quick):
        print(f"  {name:<44} {value:10.3f} {unit:<4} {note}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
