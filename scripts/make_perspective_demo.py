"""Regenerates the perspective demo in resources/demo from HPatches v_dogman 1.ppm (run from the repo root).

The leaning photo is image 1 of v_dogman seen by a camera tilted up 12 degrees and rolled 2
(asapcore.perspective.keystone, a known homography); the constraints are the quick action "both" on it, kept
only where the truth agrees (the segment is within 2 degrees of vertical / horizontal on the flat
mural), so that the demo shows what the quick action does on a good day and nothing false.
"""
import json
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from asapcore.io.session import save  # noqa: E402
from asapcore.perspective import correct as P  # noqa: E402
from asapcore.perspective.keystone import keystone  # noqa: E402
from asapcore.perspective.linefind import propose  # noqa: E402
from asapcore.perspective.upright import apply_homography  # noqa: E402
from asapcore.rendering.framing import Framing  # noqa: E402

KEYSTONE = dict(pitch=-12.0, roll=2.0, zoom=1.45)
SIZE = (600, 400)
out = Path("resources/demo")
SOURCE = "../shared/data/hpatches_v_dogman/1.ppm"
bgr = cv2.imread(SOURCE)
if bgr is None:
    raise SystemExit(f"cannot read {SOURCE} (run from the repository folder, beside ../shared)")
flat = bgr[:, :, ::-1].copy()
ks = keystone(flat, SIZE, **KEYSTONE)
photo = out / "dogman_leaning.png"
cv2.imwrite(str(photo), ks.photo[:, :, ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9])


def true_tilt(seg, kind):
    a, b = apply_homography(ks.to_front, np.array(seg, float))
    d = b - a
    ang = np.degrees(np.arctan2(d[0], d[1])) if kind == "vertical" else np.degrees(np.arctan2(-d[1], d[0]))
    return abs((ang + 90) % 180 - 90)


good = [s for s in propose(ks.photo, count=24) if true_tilt(s.segment, s.kind) < 2.0]
lines = P.quick_lines(good, "both", range(1, 1000))
session = P.new_session(photo.resolve())
from dataclasses import replace  # noqa: E402

session = replace(session, line_pairs=tuple(lines), framing=Framing("crop"))
save(session, out / "dogman-perspective.rephoto.json")
(out / "dogman_leaning.truth.json").write_text(json.dumps(
    {"keystone": KEYSTONE, "size": SIZE, "to_front": ks.to_front.tolist(),
     "note": "to_front maps dogman_leaning.png pixels to HPatches v_dogman 1.ppm pixels (x' ~ H x)"}, indent=2) + "\n")
print(f"{len(lines)} constraints ({sum(l.kind == 'vertical' for l in lines)} vertical) of {len(propose(ks.photo, count=24))} proposals")
