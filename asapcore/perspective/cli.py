"""The command line of the perspective mode: ``rephoto new`` and ``rephoto warp`` on one photo.

Kept apart from :mod:`asapcore.cli` so that the two-photo commands stay as they are; the CLI
calls in here for ``new`` and for a perspective session given to ``warp``.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

from ..errors import RephotoError

__all__ = ["add_new_parser", "cmd_new", "cmd_warp_perspective"]


class _CliError(RephotoError):
    pass


def add_new_parser(sub) -> None:
    p = sub.add_parser("new", help="start a session: two photos, or --perspective PHOTO to correct one")
    p.add_argument("photos", nargs="*", metavar="PHOTO", help="REFERENCE MOVING (a re-photography session)")
    p.add_argument("--perspective", metavar="PHOTO", help="one photo whose perspective is to be corrected")
    p.add_argument("-o", "--output", required=True, help="the session file to write (.rephoto.json)")
    p.add_argument("--quick", choices=("verticals", "horizontals", "both"),
                   help="perspective: add the detected segments of this quick action as constraints")
    p.add_argument("--framing", choices=("crop", "fit", "keep"), default="crop", help="perspective output frame")
    p.add_argument("--keep-aspect", action="store_true", help="crop: keep the photo's aspect ratio")
    p.add_argument("--overwrite", action="store_true", help="replace an existing session file")


def cmd_new(args, out_stream, err_stream) -> int:
    from ..io.outputs import check_output
    from ..io.photos import image_size, read_image
    from ..io.session import Session, save
    from ..rendering.framing import Framing
    from . import correct as P

    if args.perspective is None and len(args.photos) != 2:
        raise _CliError("give two photos (REFERENCE MOVING) or --perspective PHOTO")
    if args.perspective is not None and args.photos:
        raise _CliError("--perspective takes one photo; leave out the others")
    photos = [Path(args.perspective)] if args.perspective else [Path(p) for p in args.photos]
    from ..io.photos import DEFAULT_MAX_PIXELS

    for photo in photos:
        w, h = image_size(photo)  # a clear message now rather than when the session is opened
        if w * h > DEFAULT_MAX_PIXELS:
            raise _CliError(f"{photo} is {w} x {h} pixels, more than the {DEFAULT_MAX_PIXELS / 1e6:.0f} megapixels "
                            "Rephoto opens; reduce it first")
    # the shared output guard: never over a photo, never over an existing file unasked
    out = check_output(args.output, overwrite=args.overwrite, protected=photos, kinds="session")
    if args.perspective is None:
        if args.quick:
            raise _CliError("--quick is for perspective sessions")
        reference, moving = photos
        save(Session.new(reference, moving), out)
        print(f"wrote {out} (re-photography of {photos[1].name} onto {photos[0].name})", file=out_stream)
        return 0
    s = P.new_session(photos[0])
    s = dataclasses.replace(s, framing=Framing(args.framing, bool(args.keep_aspect)))
    added = 0
    if args.quick:
        from .linefind import propose

        lines = P.quick_lines(propose(read_image(photos[0]).pixels), args.quick, range(1, 10_000))
        s = dataclasses.replace(s, line_pairs=tuple(lines))
        added = len(lines)
    save(s, out)
    print(f"wrote {out} (perspective of {photos[0].name}, {added} constraints)", file=out_stream)
    return 0


def cmd_warp_perspective(s, args, out_stream, err_stream, check_output, progress_bar=None) -> int:
    """``rephoto warp`` on a perspective session: solve, frame (crop by default), write."""
    from ..io.export import write_warped
    from . import correct as P

    out = check_output(Path(args.output), args.overwrite, (s.moving_path, args.session))
    method = "homography" if args.method == "homography" else "grid"
    quality = "preview" if getattr(args, "preview", False) else "exact"
    result, transform, photo = P.correct_session(s, method=method, quality=quality,
                                                 interpolation=getattr(args, "interpolation", "bilinear"),
                                                 progress=progress_bar)
    done = write_warped(out, result.image, result.mask, photo, transparent=not getattr(args, "opaque", False),
                        quality=args.quality, overwrite=args.overwrite, protected=(s.moving_path, args.session))
    for note in done.notes:
        print(f"rephoto: {note}", file=err_stream)
    r = result.rect
    folded = len(getattr(transform, "folded_cells", ()))
    print(f"wrote {out} ({done.width} x {done.height}, {s.framing.mode} at x {r.x0}..{r.x1}, "
          f"y {r.y0}..{r.y1}, {method}, {folded} folded cells)", file=out_stream)
    return 0
