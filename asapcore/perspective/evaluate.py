"""Evaluation of perspective correction: AAAP, ASAP and the global homography on the same segments.

``python -m asapcore.perspective.evaluate [-o resources/figures] [--data ../shared/data]``

For every photo the quick action "both" picks its constraints (the detected, long,
vanishing-point-consistent near-vertical and near-horizontal segments, spread over the photo),
and the three methods solve from exactly those.  Measured:

- **held-out straightness**: other detected segments, *not* used as constraints, that should be
  vertical or horizontal (where the truth is known: those that are within 1 degree of it on the
  flat front view; elsewhere: those consistent with the constraints' vanishing points).  Their
  images' angle error (RMS, degrees, chord direction against the target) and bend (RMS distance
  of 9 mapped samples from their best straight line, px);
- **error to the truth** where a fronto-parallel homography is known: RMS distance (px) over a
  lattice of points between the correction and the truth, after the best scale and shift along
  each axis (which vertical and horizontal constraints cannot know);
- **crop kept**: the share of the photo's area that the largest full rectangle keeps (the
  rectangle mapped back onto the photo: a warp that only enlarges keeps no more);
- **shape distortion**: for every grid cell, how far its image is from a similarity of it (RMS
  corner residual of the best similarity fit, as a fraction of the cell's side), mean over cells;
  the truth's own figure is given as the distortion the exact correction needs.

Writes ``perspective-eval.md`` and ``perspective-eval.csv``.
"""
from __future__ import annotations

import argparse
import csv
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..io.session import Method
from ..mesh.grid import Grid
from ..rendering.framing import Framing
from ..solve.solver import Warper
from ..transforms.grid_warp import Warp
from . import correct as P
from .keystone import facade, keystone
from .linefind import _tilt, detect_segments, propose, vanishing_point
from .upright import HomographyTransform, apply_homography

__all__ = ["Case", "cases", "evaluate", "main"]

METHODS = ("aaap", "asap", "homography")
#: the checkout's own figures folder, whose tables this command keeps up to date
_CHECKOUT_FIGURES = Path(__file__).resolve().parents[2] / "resources" / "figures"


@dataclass
class Case:
    name: str
    photo: np.ndarray
    to_front: np.ndarray | None  # leaning pixels -> fronto-parallel pixels, when known


def _read(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise FileNotFoundError(path)
    return np.ascontiguousarray(img[:, :, ::-1])


def cases(data: Path) -> list[Case]:
    """The evaluation set; photos that are not found are skipped (with a note on stderr)."""
    out: list[Case] = []
    for name, rel in (("text.png", "skimage_bundled/text.png"), ("building.jpg", "opencv_samples/building.jpg")):
        p = data / rel
        if p.exists():
            out.append(Case(name, _read(p), None))
        else:
            print(f"perspective_eval: {p} not found, skipped", file=sys.stderr)
    dog = data / "hpatches_v_dogman"
    if (dog / "1.ppm").exists():
        for k in range(2, 7):
            H = np.loadtxt(dog / f"H_1_{k}")
            # view k -> view 1 (taken as the fronto-parallel one: the mural seen straight on)
            out.append(Case(f"v_dogman {k} (to 1)", _read(dog / f"{k}.ppm"), np.linalg.inv(H)))
        flat = _read(dog / "1.ppm")
        ks = keystone(flat, (600, 400), pitch=-12, roll=2, zoom=1.45)
        out.append(Case("v_dogman 1 keystoned (demo)", ks.photo, ks.to_front))
    fac = facade(1600, 1200)
    for label, kw in (("pitch -15", dict(pitch=-15)), ("pitch -10, roll 3", dict(pitch=-10, roll=3)),
                      ("pitch -8, yaw 12", dict(pitch=-8, yaw=12)), ("pitch +12", dict(pitch=12)),
                      # a wide lens: the homography's assumed focal length (the long side) is wrong here
                      ("pitch -15, wide lens", dict(pitch=-15, focal=480.0))):
        ks = keystone(fac, (800, 600), **kw)
        out.append(Case(f"facade {label}", ks.photo, ks.to_front))
    return out


def _target_tilt_truth(seg: np.ndarray, kind: str, to_front: np.ndarray) -> np.ndarray:
    a = apply_homography(to_front, seg[:, :2])
    b = apply_homography(to_front, seg[:, 2:])
    return np.abs(_tilt(np.c_[a, b], kind))


def held_out(case: Case, constraints, segments: np.ndarray) -> dict[str, np.ndarray]:
    """Segments that should be vertical / horizontal and are not (near) a constraint."""
    h, w = case.photo.shape[:2]
    long_side = max(w, h)
    length = np.hypot(segments[:, 2] - segments[:, 0], segments[:, 3] - segments[:, 1])
    used = np.array([[*c.moving[0], *c.moving[1]] for c in constraints]) if constraints else np.zeros((0, 4))
    out = {}
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    for kind in ("vertical", "horizontal"):
        tilt = _tilt(segments, kind)
        keep = (np.abs(tilt) <= 20) & (length >= 0.04 * long_side)
        seg = segments[keep]
        if len(seg) == 0:
            out[kind] = seg
            continue
        if case.to_front is not None:
            seg = seg[_target_tilt_truth(seg, kind, case.to_front) < 1.0]
        else:
            _, inl = vanishing_point(seg, centre, long_side, tol_deg=1.0)
            seg = seg[inl]
        if len(used) and len(seg):
            # leave out any segment on (or along) a constraint: midpoint within 4 px of its line
            mids = (seg[:, :2] + seg[:, 2:]) / 2
            a, b = used[:, :2], used[:, 2:]
            d = b - a
            n = np.hypot(d[:, 0], d[:, 1])
            far = np.ones(len(seg), bool)
            for k in range(len(used)):
                t = np.clip(((mids - a[k]) @ d[k]) / max(n[k] ** 2, 1e-12), 0, 1)
                dist = np.hypot(*(a[k] + t[:, None] * d[k] - mids).T)
                far &= dist > 4.0
            seg = seg[far]
        out[kind] = seg
    return out


def straightness(transform, held: dict[str, np.ndarray]) -> tuple[float, float, int]:
    """(RMS angle error in degrees, RMS bend in px, count) of the held-out segments' images."""
    errs, bends = [], []
    t = np.linspace(0, 1, 9)
    for kind, seg in held.items():
        for s in seg:
            pts = s[:2][None] * (1 - t[:, None]) + s[2:][None] * t[:, None]
            q = np.asarray(transform(pts))
            errs.append(float(_tilt(np.r_[q[0], q[-1]][None], kind)[0]))
            c = q - q.mean(axis=0)
            _, sv, _ = np.linalg.svd(c, full_matrices=False)
            bends.append(sv[-1] / math.sqrt(len(q)))
    if not errs:
        return float("nan"), float("nan"), 0
    return float(np.sqrt(np.mean(np.square(errs)))), float(np.sqrt(np.mean(np.square(bends)))), len(errs)


def truth_error(transform, to_front: np.ndarray, w: int, h: int) -> float:
    """RMS px to the truth after the best scale and shift along each axis (over the inner 80 %)."""
    xs, ys = np.meshgrid(np.linspace(0.1 * w, 0.9 * w, 13), np.linspace(0.1 * h, 0.9 * h, 11))
    pts = np.c_[xs.ravel(), ys.ravel()]
    a = np.asarray(transform(pts))
    b = apply_homography(to_front, pts)
    miss = []
    for k in range(2):
        A = np.c_[b[:, k], np.ones(len(b))]
        coef, *_ = np.linalg.lstsq(A, a[:, k], rcond=None)
        miss.append(A @ coef - a[:, k])
    return float(np.sqrt(np.mean(np.sum(np.square(miss), axis=0))))


def shape_distortion(vertices: np.ndarray, grid: Grid) -> float:
    """Mean over cells of the RMS corner residual of the best similarity fit, over the cell side."""
    src = grid.vertices[grid.cells]  # (c, 4, 2)
    dst = vertices[grid.cells]
    zs = src[..., 0] + 1j * src[..., 1]
    zd = dst[..., 0] + 1j * dst[..., 1]
    zs_c = zs - zs.mean(axis=1, keepdims=True)
    zd_c = zd - zd.mean(axis=1, keepdims=True)
    r = np.sum(np.conj(zs_c) * zd_c, axis=1) / np.sum(np.abs(zs_c) ** 2, axis=1)  # best rotation-scale
    res = zd_c - r[:, None] * zs_c
    scale = np.abs(r) * grid.cell_size
    return float(np.mean(np.sqrt(np.mean(np.abs(res) ** 2, axis=1)) / np.maximum(scale, 1e-12)))


def _content_kept(transform, crop, w: int, h: int) -> float:
    """Share of the photo's area whose pixels end up inside the crop (the crop mapped back)."""
    # the ring of the crop's outer pixel centres (its very edge may lie on the warped border)
    x0, y0, x1, y1 = crop.x0, crop.y0, crop.x1 - 1, crop.y1 - 1
    t = np.linspace(0, 1, 50, endpoint=False)[:, None]
    ring = np.concatenate([
        np.c_[x0 + (x1 - x0) * t, np.full_like(t, y0)], np.c_[np.full_like(t, x1), y0 + (y1 - y0) * t],
        np.c_[x1 - (x1 - x0) * t, np.full_like(t, y1)], np.c_[np.full_like(t, x0), y1 - (y1 - y0) * t]])
    back = np.asarray(transform.inverse(ring))
    back = back[np.all(np.isfinite(back), axis=1)]
    if len(back) < 3:
        return float("nan")
    x, y = back[:, 0], back[:, 1]
    area = 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    return float(area / (w * h))


def evaluate(case: Case, cells: int = 60) -> list[dict]:
    h, w = case.photo.shape[:2]
    segments = detect_segments(case.photo)
    suggestions = propose(segments=segments, size=(w, h))
    constraints = P.quick_lines(suggestions, "both", range(1, 10_000))
    held = held_out(case, constraints, segments)
    grid = Grid.for_image(w, h, cells=cells)
    rows = []
    before = straightness(lambda p: p, held)
    transform: HomographyTransform | Warp
    render_with: HomographyTransform | Warp
    for method in METHODS:
        t0 = time.perf_counter()
        if method == "homography":
            transform = P.solve_homography(constraints, w, h)
            vertices = transform(grid.vertices)
            render_with = transform
        else:
            m = Method.from_preset(method)
            warp = P.solve(constraints, Warper(grid, m.alpha, m.beta, border="free"), w, h)
            vertices = warp.vertices
            transform = render_with = warp
        ms = (time.perf_counter() - t0) * 1e3
        angle, bend, count = straightness(transform, held)
        crop = P.correct(case.photo, render_with, Framing("crop"), grid=grid, quality="preview").rect
        kept = _content_kept(transform, crop, w, h)
        row = {
            "photo": case.name,
            "size": f"{w}x{h}",
            "constraints": len(constraints),
            "held_out": count,
            "method": method,
            "angle_before_deg": before[0],
            "angle_deg": angle,
            "bend_before_px": before[1],
            "bend_px": bend,
            "truth_px": truth_error(transform, case.to_front, w, h) if case.to_front is not None else float("nan"),
            "crop_kept": kept,
            "distortion": shape_distortion(vertices, grid),
            "truth_distortion": float("nan"),
            "folded": int(len(getattr(transform, "folded_cells", ()))),
            "solve_ms": ms,
        }
        if case.to_front is not None:
            row["truth_distortion"] = shape_distortion(apply_homography(case.to_front, grid.vertices), grid)
        rows.append(row)
    return rows


def _fmt(v, digits=2) -> str:
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.{digits}f}"
    return str(v)


def write_table(rows: list[dict], out: Path, elapsed_s: float) -> None:
    with open(out / "perspective-eval.csv", "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=list(rows[0]))
        wr.writeheader()
        for r in rows:
            wr.writerow(r)
    lines = [
        "# Perspective correction: AAAP, ASAP and the global homography",
        "",
        "Made by `python -m asapcore.perspective.evaluate` (" + f"{elapsed_s:.0f} s" + "). Constraints: the quick action "
        "\"both\" on each photo; all three methods solve from the same ones (AAAP beta 1e-3, ASAP beta 3, both on "
        "60-cell grids with a free border; the homography is the camera rotation of `asapcore.perspective.upright`).",
        "",
        "Columns: held-out angle error (RMS degrees, before -> after) and bend (RMS px) of detected segments that "
        "are not constraints; error to the known fronto-parallel homography (RMS px after the best per-axis scale "
        "and shift; `-` where there is none); share of the photo's area the largest full crop keeps (the crop mapped back onto the photo); shape distortion "
        "(mean over cells of the distance to a similarity, fraction of the cell side; the truth's own figure in "
        "brackets); folded cells.",
        "",
        "| photo | constraints / held out | method | angle deg | bend px | to truth px | crop kept | distortion | folded |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        td = "" if math.isnan(r["truth_distortion"]) else f" ({r['truth_distortion']:.3f})"
        lines.append(
            f"| {r['photo']} | {r['constraints']} / {r['held_out']} | {r['method']} | "
            f"{_fmt(r['angle_before_deg'])} -> {_fmt(r['angle_deg'])} | {_fmt(r['bend_before_px'])} -> {_fmt(r['bend_px'])} | "
            f"{_fmt(r['truth_px'], 1)} | {r['crop_kept']:.2f} | {r['distortion']:.3f}{td} | {r['folded']} |"
        )
    lines += ["", _summary(rows), ""]
    (out / "perspective-eval.md").write_text("\n".join(lines))


def _summary(rows: list[dict]) -> str:
    by: dict[str, dict[str, dict]] = {}
    for r in rows:
        by.setdefault(r["photo"], {})[r["method"]] = r
    wins = {"angle": {m: 0 for m in METHODS}, "truth": {m: 0 for m in METHODS}, "crop": {m: 0 for m in METHODS},
            "distortion": {m: 0 for m in METHODS}}
    for _photo, ms in by.items():
        for key, col, better in (("angle", "angle_deg", min), ("truth", "truth_px", min), ("crop", "crop_kept", max),
                                 ("distortion", "distortion", min)):
            vals = {m: ms[m][col] for m in METHODS if m in ms and not math.isnan(ms[m][col])}
            if vals:
                wins[key][better(vals, key=vals.__getitem__)] += 1
    parts = []
    for key, label in (("angle", "lowest held-out angle error"), ("truth", "closest to the true homography"),
                       ("crop", "largest crop"), ("distortion", "least shape distortion")):
        parts.append(f"{label}: " + ", ".join(f"{m} {n}" for m, n in wins[key].items()))
    return "Wins per photo (" + f"{len(by)} photos" + ") - " + "; ".join(parts) + "."


def before_after(case: Case, path: Path) -> None:
    """Leaning photo with its constraints | AAAP, cropped | global homography, cropped (a PNG)."""
    import cv2

    h, w = case.photo.shape[:2]
    constraints = P.quick_lines(propose(case.photo), "both", range(1, 10_000))
    grid = Grid.for_image(w, h, cells=60)
    m = Method()
    aaap = P.solve(constraints, Warper(grid, m.alpha, m.beta), w, h)
    homog = P.solve_homography(constraints, w, h)
    left = np.ascontiguousarray(case.photo[:, :, :3]).copy()
    for c in constraints:
        colour = (40, 220, 90) if c.kind == "vertical" else (60, 160, 255)
        a, b = (tuple(int(round(v)) for v in p) for p in c.moving)
        cv2.line(left, a, b, colour, 2, cv2.LINE_AA)
    panels = [left] + [P.correct(case.photo, t, Framing("crop"), grid=grid).image[:, :, :3] for t in (aaap, homog)]
    labels = ["leaning photo + quick action", "AAAP, cropped", "global homography, cropped"]
    height = max(p.shape[0] for p in panels) + 30
    row = []
    for img, label in zip(panels, labels):
        pad = np.full((height, img.shape[1] + 10, 3), 255, np.uint8)
        pad[30:30 + img.shape[0], :img.shape[1]] = img
        cv2.putText(pad, label, (4, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
        row.append(pad)
    out = np.hstack(row)
    cv2.imwrite(str(path), np.ascontiguousarray(out[:, :, ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 9])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m asapcore.perspective.evaluate", description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default=str(_CHECKOUT_FIGURES), help="folder for perspective-eval.md / .csv / the figure")
    ap.add_argument("--overwrite", action="store_true", help="replace existing files (the checkout's own tables are always replaced)")
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[3] / "shared" / "data"),
                    help="the shared data folder (default ../shared/data beside the repository)")
    args = ap.parse_args(argv)
    from ..errors import RephotoError
    from ..io.outputs import check_output

    out_dir = Path(args.output)
    if not out_dir.is_dir():
        print(f"perspective_eval: the folder {out_dir} does not exist", file=sys.stderr)
        return 2
    own = out_dir.resolve() == _CHECKOUT_FIGURES.resolve()
    try:  # the shared output guard, before any work
        for name in ("perspective-eval.md", "perspective-eval.csv", "perspective-before-after.png"):
            check_output(out_dir / name, overwrite=args.overwrite or own, suffixes=(".md", ".csv", ".png"))
    except RephotoError as exc:
        print(f"perspective_eval: {exc}", file=sys.stderr)
        return 2
    t0 = time.perf_counter()
    rows = []
    all_cases = cases(Path(args.data))
    demo = next((c for c in all_cases if c.name.endswith("(demo)")), None)
    if demo is not None:  # HPatches (MIT): may be shipped
        before_after(demo, Path(args.output) / "perspective-before-after.png")
    for case in all_cases:
        rows += evaluate(case)
        r = rows[-3:]
        print(f"{case.name:<32} " + "  ".join(
            f"{x['method']}: {x['angle_before_deg']:.2f}->{x['angle_deg']:.2f} deg, truth {_fmt(x['truth_px'], 1)} px, "
            f"crop {x['crop_kept']:.2f}, dist {x['distortion']:.3f}" for x in r))
    write_table(rows, Path(args.output), time.perf_counter() - t0)
    print(f"wrote {Path(args.output) / 'perspective-eval.md'}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
