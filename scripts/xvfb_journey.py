#!/usr/bin/env python3
"""Drive the real app under Xvfb with real X input (xdotool) and save screenshots of each step.

    .venv/bin/python scripts/xvfb_journey.py [--display :82] [--out shots/] [--reference THEN.png --moving NOW.png]

The journey: the welcome panel -> Ctrl+N, both photo paths typed into the New Session dialog ->
six line pairs drawn in the modern photo with the mouse, each proposed vintage endpoint found on
the screen (by its colour) and dragged onto its place -> a middle-button pan and a wheel zoom ->
the normalised-difference mode -> Ctrl+S through the file dialog -> Ctrl+E export -> Ctrl+Q.
Everything goes through the X server as a person's input would; screenshots are what the X server
shows (``import -window root``), so a view that did not repaint shows up as such.

Needs Xvfb, xdotool and ImageMagick (see /work/shared/ENVIRONMENT.md).  Without photos given it
uses the generated facade of the GUI tests.  Writes nothing outside ``--out`` and a scratch folder.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TypedDict

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PALETTE = ["#e6194b", "#3cb44b", "#4363d8", "#f58231", "#911eb4", "#42d4f4"]
BACKGROUND = (46, 46, 48)  # the photo views' background

#: gate_then.png (vintage) / gate_now.png (modern): the pillars' edges and tops, read off the photos
GATE_PAIRS = [
    (((136, 152), (133, 328)), ((172, 58), (168, 356))),
    (((180, 152), (180, 328)), ((258, 62), (262, 356))),
    (((565, 172), (565, 338)), ((533, 152), (530, 342))),
    (((608, 172), (608, 338)), ((590, 152), (596, 342))),
    # across the pillars at mid-height, kept clear of the edges' endpoints and bodies
    (((150, 240), (168, 240)), ((186, 210), (246, 210))),
    (((577, 255), (597, 255)), ((545, 250), (580, 250))),
]


def run(*cmd, env=None, check=True, capture=False):
    out = subprocess.run(list(map(str, cmd)), env=env, check=check, text=True,
                         stdout=subprocess.PIPE if capture else None, stderr=subprocess.PIPE if capture else None)
    return out.stdout if capture else None


class Screen:
    def __init__(self, display: str, out: Path):
        self.env = dict(os.environ, DISPLAY=display)
        self.out = out
        self.n = 0

    def xdo(self, *args):
        run("xdotool", *args, env=self.env)

    def shot(self, name: str) -> np.ndarray:
        self.n += 1
        path = self.out / f"{self.n:02d}_{name}.png"
        run("import", "-window", "root", path, env=self.env)
        print(f"screenshot {path}")
        from PIL import Image

        return np.asarray(Image.open(path).convert("RGB"))

    def drag(self, a, b, button=1, steps=12, mods=()):
        ax, ay = a
        bx, by = b
        for m in mods:
            self.xdo("keydown", m)
        self.xdo("mousemove", int(round(ax)), int(round(ay)))
        time.sleep(0.05)
        self.xdo("mousedown", button)
        for k in range(1, steps + 1):
            t = k / steps
            self.xdo("mousemove", int(round(ax + (bx - ax) * t)), int(round(ay + (by - ay) * t)))
            time.sleep(0.02)
        time.sleep(0.1)
        self.xdo("mouseup", button)
        for m in mods:
            self.xdo("keyup", m)
        time.sleep(0.4)

    def key(self, *keys):
        self.xdo("key", "--clearmodifiers", *keys)
        time.sleep(0.3)

    def type(self, text):
        self.xdo("type", "--delay", "5", text)


def photo_rects(img: np.ndarray, photo_sizes):
    """Screen rectangles (x0, y0, x1, y1) of the reference and moving photos, found in a screenshot:
    each view is a run of the background colour; the photo is the non-background block inside it."""
    bg = np.all(np.abs(img.astype(int) - BACKGROUND) <= 3, axis=2)
    h, w = bg.shape
    best = None
    for y in range(60, h // 2, 10):  # a row crossing both views above the photos
        runs, x = [], 0
        row = bg[y]
        while x < w:
            if row[x]:
                x0 = x
                while x < w and row[x]:
                    x += 1
                if x - x0 > 150:
                    runs.append((x0, x))
            x += 1
        if len(runs) >= 2:
            best = (y, runs[:2])
            break
    if best is None:
        raise RuntimeError("could not find the two photo views on the screen")
    y_row, runs = best
    rects = []
    for (x0, x1), (_pw, _ph) in zip(runs, photo_sizes):
        xc = (x0 + x1) // 2
        col = bg[:, xc]
        y = y_row
        while y < h and col[y]:
            y += 1
        top = y
        while y < h and not col[y]:
            y += 1
        bottom = y
        mid = (top + bottom) // 2
        row = bg[mid, x0:x1]
        xs = np.flatnonzero(~row)
        left, right = x0 + xs[0], x0 + xs[-1] + 1
        rects.append((left, top, right, bottom))
    return rects


def to_screen(rect, size, p):
    x0, y0, x1, y1 = rect
    s = (x1 - x0) / size[0]
    return (x0 + (p[0] + 0.5) * s, y0 + (p[1] + 0.5) * s)


def find_handles(img: np.ndarray, rect, colour: str):
    """Screen centres of the endpoint handles drawn in ``colour`` inside ``rect`` (the discs survive
    an erosion that removes the 2 px lines and the label's strokes)."""
    import cv2

    rgb = np.array([int(colour[i:i + 2], 16) for i in (1, 3, 5)])
    x0, y0, x1, y1 = (int(v) for v in rect)
    pad = 12
    x0, y0 = max(0, x0 - pad), max(0, y0 - pad)
    crop = img[y0:y1 + pad, x0:x1 + pad].astype(int)
    mask = (np.abs(crop - rgb).max(axis=2) <= 40).astype(np.uint8)
    mask = cv2.erode(mask, np.ones((5, 5), np.uint8))
    n, labels, stats, cents = cv2.connectedComponentsWithStats(mask)
    blobs = sorted(range(1, n), key=lambda k: -stats[k, cv2.CC_STAT_AREA])[:2]
    return [(x0 + cents[k][0], y0 + cents[k][1]) for k in blobs]


class Checks(TypedDict, total=False):
    """What the journey measured on the screen and on disk (report.json's ``checks``)."""

    photo_rects: list[list[int]]
    zoom_changed_screen: float
    pan_changed_screen: float
    saved: bool
    exported: bool
    pairs_saved: int


class Report(TypedDict, total=False):
    screenshots: list[str]
    checks: Checks
    app_exit: int | None
    app_stderr_tail: str


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--display", default=":82")
    ap.add_argument("--out", default=str(ROOT / "shots"))
    ap.add_argument("--reference", help="vintage photo (default: the internal gate pair, else a generated facade)")
    ap.add_argument("--moving", help="modern photo")
    args = ap.parse_args(argv)
    for tool in ("Xvfb", "xdotool", "import"):
        if shutil.which(tool) is None:
            print(f"xvfb_journey: {tool} is missing (apt-get install xvfb xdotool imagemagick)", file=sys.stderr)
            return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    work = Path(tempfile.mkdtemp(prefix="rephoto-journey-"))
    internal = ROOT.parent / "shared" / "data" / "rephoto_pairs_internal"
    pairs = GATE_PAIRS
    if args.reference and args.moving:
        ref_src, mov_src = Path(args.reference), Path(args.moving)
    elif (internal / "gate_then.png").exists():
        ref_src, mov_src = internal / "gate_then.png", internal / "gate_now.png"
    else:
        sys.path.insert(0, str(ROOT / "tests" / "gui"))
        import cv2
        from conftest import H_MOVING, facade, moving_point

        ref = facade()
        mov = cv2.warpPerspective(ref, H_MOVING, (500, 370), borderMode=cv2.BORDER_REPLICATE)
        ref_src, mov_src = work / "src_vintage.png", work / "src_modern.png"
        cv2.imwrite(str(ref_src), ref[:, :, ::-1])
        cv2.imwrite(str(mov_src), mov[:, :, ::-1])
        segs = [((60, 62), (420, 62)), ((40, 100), (40, 300)), ((60, 345), (420, 345)), ((440, 90), (440, 310)),
                ((124, 80), (124, 300)), ((188, 204), (352, 204))]
        pairs = [((moving_point(a), moving_point(b)), (a, b)) for a, b in segs]
    ref_path, mov_path = work / ("vintage" + ref_src.suffix), work / ("modern" + mov_src.suffix)
    shutil.copy(ref_src, ref_path)
    shutil.copy(mov_src, mov_path)
    from PIL import Image

    sizes = [Image.open(ref_path).size, Image.open(mov_path).size]

    xvfb = subprocess.Popen(["Xvfb", args.display, "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
                            stderr=subprocess.DEVNULL)
    app = None
    scr = Screen(args.display, out)
    checks: Checks = {}
    report: Report = {"screenshots": [], "checks": checks}
    try:
        time.sleep(1.5)
        env = dict(scr.env, QT_QPA_PLATFORM="xcb", XDG_CONFIG_HOME=str(work / "config"),
                   XDG_DATA_HOME=str(work / "data"), HOME=str(work))
        app = subprocess.Popen([str(ROOT / ".venv" / "bin" / "python"), "-m", "app.launcher"], cwd=ROOT, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        win = run("xdotool", "search", "--sync", "--onlyvisible", "--name", "Rephoto", env=scr.env,
                  capture=True).split()[0]
        time.sleep(2.0)
        run("xdotool", "windowmove", win, 0, 0, env=scr.env)
        run("xdotool", "windowsize", win, 1600, 1000, env=scr.env)
        time.sleep(1.0)
        scr.shot("welcome")
        scr.xdo("mousemove", 700, 700, "click", 1)  # bare Xvfb has no window manager: click to focus
        scr.key("ctrl+n")
        time.sleep(1.0)
        scr.type(str(ref_path))
        scr.key("Tab", "Tab")
        scr.type(str(mov_path))
        time.sleep(0.3)
        scr.shot("new_session_dialog")
        scr.key("Return")
        time.sleep(4.0)
        img = scr.shot("session_opened")
        ref_rect, mov_rect = photo_rects(img, sizes)
        checks["photo_rects"] = [list(map(int, ref_rect)), list(map(int, mov_rect))]

        for k, (mov_seg, ref_seg) in enumerate(pairs):
            a, b = (to_screen(mov_rect, sizes[1], p) for p in mov_seg)
            scr.drag(a, b)
            time.sleep(0.8)
            img = scr.shot(f"pair{k + 1}_drawn")
            handles = find_handles(img, ref_rect, PALETTE[k])
            if len(handles) != 2:
                raise RuntimeError(f"pair {k + 1}: found {len(handles)} handles of its colour in the vintage view")
            targets = [to_screen(ref_rect, sizes[0], p) for p in ref_seg]
            # match each handle to the nearer target
            h0, h1 = handles
            d = lambda p, q: (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2  # noqa: E731
            if d(h0, targets[0]) + d(h1, targets[1]) > d(h0, targets[1]) + d(h1, targets[0]):
                h0, h1 = h1, h0
            for h, t in ((h0, targets[0]), (h1, targets[1])):
                scr.drag(h, t, mods=("alt",))  # Alt: no snapping to other endpoints
            time.sleep(0.8)
        img = scr.shot("six_pairs")
        ref_after = img[int(ref_rect[1]):int(ref_rect[3]), int(ref_rect[0]):int(ref_rect[2])].copy()

        cx, cy = (ref_rect[0] + ref_rect[2]) / 2, (ref_rect[1] + ref_rect[3]) / 2
        scr.xdo("mousemove", int(cx), int(cy))
        for _ in range(3):
            scr.xdo("click", 4)  # wheel up: zoom in under the cursor
            time.sleep(0.15)
        time.sleep(0.6)
        img = scr.shot("zoomed")
        zoomed = img[int(ref_rect[1]):int(ref_rect[3]), int(ref_rect[0]):int(ref_rect[2])]
        scr.drag((cx, cy), (cx - 150, cy - 60), button=2)
        time.sleep(0.6)
        img = scr.shot("panned")
        panned = img[int(ref_rect[1]):int(ref_rect[3]), int(ref_rect[0]):int(ref_rect[2])]
        checks["zoom_changed_screen"] = float(np.abs(zoomed.astype(int) - ref_after).mean())
        checks["pan_changed_screen"] = float(np.abs(panned.astype(int) - zoomed).mean())
        scr.key("f")  # Fit
        scr.key("alt+6")  # the normalised-difference comparison
        time.sleep(0.8)
        scr.shot("normalised_difference")
        scr.key("alt+7")
        time.sleep(0.8)
        scr.shot("edges")
        scr.key("alt+1")

        session = work / "journey.rephoto.json"
        scr.key("ctrl+s")
        time.sleep(1.0)
        scr.shot("save_dialog")
        scr.key("ctrl+a")
        scr.type(str(session))
        scr.key("Return")
        time.sleep(1.0)
        checks["saved"] = session.exists()
        scr.xdo("mousemove", 800, 985, "click", 1)  # the status bar: gives the window the keyboard back
        time.sleep(0.3)
        scr.key("ctrl+e")
        time.sleep(1.0)
        scr.shot("export_dialog")
        scr.key("Return")
        exported = work / "modern_warped.png"
        for _ in range(60):
            if exported.exists():
                break
            time.sleep(0.5)
        time.sleep(1.0)
        scr.shot("exported")
        checks["exported"] = exported.exists()
        if session.exists():
            data = json.loads(session.read_text())
            checks["pairs_saved"] = len(data.get("lines", data.get("line_pairs", [])))
        scr.key("ctrl+q")
        time.sleep(1.5)
    finally:
        if app is not None:
            if app.poll() is None:
                app.terminate()
                try:
                    app.wait(10)
                except subprocess.TimeoutExpired:
                    app.kill()
            err = app.stderr.read() if app.stderr else ""
            report["app_exit"] = app.returncode
            report["app_stderr_tail"] = err[-2000:]
        xvfb.terminate()
        xvfb.wait(10)
        if (work / "journey.rephoto.json").exists():
            shutil.copy(work / "journey.rephoto.json", out / "journey.rephoto.json")
        if (work / "modern_warped.png").exists():
            shutil.copy(work / "modern_warped.png", out / "exported_warped.png")
        shutil.rmtree(work, ignore_errors=True)
    (out / "report.json").write_text(json.dumps(report, indent=1))
    print(json.dumps(checks, indent=1))
    ok = checks.get("saved") and checks.get("exported") and \
        checks.get("zoom_changed_screen", 0) > 3 and checks.get("pan_changed_screen", 0) > 3
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
