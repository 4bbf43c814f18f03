"""``rephoto evaluate DATADIR``: every method against the ground truth, and the default it picks.

For every case (real planar pair or synthetic parallax scene), every number of lines (4, 8,
16) and every endpoint noise (0 and 1 px), each method is solved on the line pairs alone and
judged on held-out correspondences: RMS and 95th percentile of the distance between where
the method sends a held-out point and where it truly goes, plus the solve time (the grid's
factorisation, done once per photo in the app, is built before the clock starts).
"""
from __future__ import annotations

import csv
import io
import math
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import RephotoError
from . import methods as M
from .cases import Case, planar_case, scene_case
from .data import planar_pairs
from .lines import add_noise, make_pairs
from .scene import default_scenes

__all__ = ["Config", "MAIN_CONFIGS", "SWEEP_CONFIGS", "evaluate", "summarise", "choose_default", "main"]

LINE_COUNTS = (4, 8, 16)
NOISES = (0.0, 1.0)
NOISE_DRAWS = 3  # independent noise draws per noisy setting


@dataclass(frozen=True)
class Config:
    """One method with its settings, as a row of the tables."""

    label: str
    method: str
    params: dict = field(default_factory=dict)


MAIN_CONFIGS = [
    Config("homography", "homography"),
    Config("aaap (paper: flexible, beta 1e-3, exact)", "aaap"),
    Config("asap (beta 3)", "asap"),
    Config("tps", "tps"),
    Config("aaap soft 1 px", "aaap", {"precision": 1.0}),
    Config("aaap soft 2 px", "aaap", {"precision": 2.0}),
    Config("aaap-h exact", "aaap-h"),
    Config("aaap-h soft 1 px", "aaap-h", {"precision": 1.0}),
    Config("aaap-h soft 2 px", "aaap-h", {"precision": 2.0}),
    Config("aaap-h soft 4 px", "aaap-h", {"precision": 4.0}),
    Config("auto (leave-one-line-out)", "auto"),
]
#: registry methods the evaluation adds when the registry offers them
REGISTRY_EXTRA = ["mls-affine", "mls-similarity", "mls-rigid", "tri-asap", "apap"]

SWEEP_CONFIGS = [
    Config(f"aaap {kind} beta {beta:g}", "aaap", {"beta": beta, "kind": kind})
    for kind in ("flexible", "linear") for beta in (1e-4, 1e-3, 1e-2)
] + [Config("asap linear beta 3", "asap", {"kind": "linear"})]


def configs(with_registry: bool = True) -> list[Config]:
    return list(MAIN_CONFIGS) + (registry_configs() if with_registry else [])


def registry_configs() -> list[Config]:
    """The registry's methods the evaluation has no version of (MLS, triangle ASAP, APAP)."""
    names = set(M.registry.names())
    return [Config(n, n) for n in REGISTRY_EXTRA if n in names]


def build_cases(datadir, quick: bool = False, progress=None, seed: int = 0) -> list[Case]:
    rng = np.random.default_rng(2026 + seed)
    out = []
    pairs = planar_pairs(datadir)
    if quick:
        pairs = [p for p in pairs if p.name in ("dogman 1->3", "graf 1->3")]
    for p in pairs:
        if progress:
            progress(f"lines and held-out points: {p.name}")
        out.append(planar_case(p, max(LINE_COUNTS), rng, 200 if quick else 500))
    scenes = default_scenes(400, 300) if quick else default_scenes()
    if quick:
        scenes = scenes[:1]
    for s in scenes:
        if progress:
            progress(f"rendering and lines: {s.name}")
        out.append(scene_case(s, max(LINE_COUNTS), rng, 200 if quick else 500))
    return out


def run_case(case: Case, cfgs, line_counts=LINE_COUNTS, noises=NOISES, draws=NOISE_DRAWS, seed: int = 0) -> list[dict]:
    """Records (one per config, line count, noise and draw) for one case."""
    recs = []
    for nl in line_counts:
        if len(case.segments) < nl:
            continue
        for noise in noises:
            for draw in range(draws if noise > 0 else 1):
                draw_seed = zlib.crc32(f"{case.name}|{nl}|{noise}|{draw}".encode()) + seed  # same draws every run
                mv, rf = add_noise(case.segments[:nl], case.carried[:nl], noise, np.random.default_rng(draw_seed))
                pairs = make_pairs(mv, rf)
                for cfg in cfgs:
                    rec = {"case": case.name, "family": case.family, "lines": nl, "noise": noise, "draw": draw,
                           "method": cfg.label}
                    params = dict(cfg.params)
                    _warm(cfg, case.size, params)
                    t0 = time.perf_counter()
                    try:
                        tr = M.solve(cfg.method, case.size, pairs, **params)
                        ms = (time.perf_counter() - t0) * 1e3
                        pred = np.asarray(tr(case.heldout_src), dtype=float)
                        err = np.linalg.norm(pred - case.heldout_dst, axis=1)
                        err = np.where(np.isfinite(err), err, np.inf)
                        rec.update(rms=float(np.sqrt(np.mean(err**2))), p95=float(np.percentile(err, 95)),
                                   ms=ms, error="")
                    except (RephotoError, ValueError, np.linalg.LinAlgError) as exc:
                        rec.update(rms=math.inf, p95=math.inf, ms=(time.perf_counter() - t0) * 1e3,
                                   error=type(exc).__name__)
                    recs.append(rec)
    return recs


def _warm(cfg: Config, size, params) -> None:
    """Build the method's factorisation outside the timed solve (the app does it once per photo)."""
    rparams = {k: v for k, v in params.items() if k != "kind"}
    try:
        M.registry_prepared(M.registry, cfg.method, size, rparams)
    except (TypeError, ValueError, KeyError):
        pass  # the timed solve reports it


# --- tables ---------------------------------------------------------------------------------

def summarise(recs: list[dict]) -> list[dict]:
    """Mean over cases (and noise draws) per family, line count, noise and method."""
    groups: dict[tuple, list[dict]] = {}
    for r in recs:
        groups.setdefault((r["family"], r["lines"], r["noise"], r["method"]), []).append(r)
    out = []
    for (fam, nl, noise, meth), rs in groups.items():
        rms = np.array([r["rms"] for r in rs])
        fails = int(np.sum(~np.isfinite(rms)))
        ok = rms[np.isfinite(rms)]
        out.append({
            "family": fam, "lines": nl, "noise": noise, "method": meth, "runs": len(rs), "failed": fails,
            "rms": float(np.mean(ok)) if len(ok) else math.inf,
            "rms_all": float(np.mean(rms)) if fails == 0 else math.inf,
            "median_rms": float(np.median(rms)),
            "worst_rms": float(np.max(rms)),
            "p95": float(np.mean([r["p95"] for r in rs if np.isfinite(r["p95"])] or [math.inf])),
            "ms": float(np.median([r["ms"] for r in rs])),
        })
    return out


#: the issue's test of a default: (family, lines, noise)
CRITERION = (("planar", 8, 1.0), ("parallax", 8, 0.0), ("parallax", 8, 1.0))
BASELINES = ("homography", "aaap (paper: flexible, beta 1e-3, exact)")


def choose_default(summary: list[dict], tolerance: float = 1.1, criterion=CRITERION):
    """Each method's ratio to the better baseline on each criterion setting, and the winner.

    A failed run counts as infinitely bad (a default must never refuse a user's lines).
    The winner is the passing method with the smallest worst ratio; if none passes, the
    closest one is named and ``passed`` is False.
    """
    table = {(s["family"], s["lines"], s["noise"], s["method"]): s["rms_all"] for s in summary}
    methods = sorted({s["method"] for s in summary}, key=[s["method"] for s in summary].index)
    ratios = {}
    for m in methods:
        row = []
        for fam, nl, noise in criterion:
            base = min(table.get((fam, nl, noise, b), math.inf) for b in BASELINES)
            v = table.get((fam, nl, noise, m), math.inf)
            row.append(v / base if base > 0 and math.isfinite(base) else math.inf)
        ratios[m] = row
    best = min(ratios, key=lambda m: max(ratios[m]))
    return best, max(ratios[best]) <= tolerance, ratios


def _fmt(v, digits=2):
    if isinstance(v, str):
        return v
    if not math.isfinite(v):
        return "fail"
    if abs(v) >= 1e5:  # a blown-up solve: keep the magnitude readable
        return f"{v:.1e}"
    return f"{v:.{digits}f}"


def markdown(summary: list[dict], recs: list[dict], default, cases: list[Case], elapsed: float) -> str:
    best, passed, ratios = default
    fams = sorted({s["family"] for s in summary}, key=["planar", "parallax"].index)
    methods = list(dict.fromkeys(s["method"] for s in summary))
    idx = {(s["family"], s["lines"], s["noise"], s["method"]): s for s in summary}
    L = ["# Ground-truth evaluation", "",
         "Generated by `rephoto evaluate DATADIR` (do not edit by hand). Held-out RMS in px, mean over the cases "
         "of a family (noisy settings: over three noise draws as well, except the registry's MLS, triangle "
         "ASAP and APAP rows: 8 and 16 lines, one draw); 'fail' = at least one run refused.", "",
         f"Cases: {', '.join(c.name + f' ({len(c.segments)} lines)' for c in cases)}. "
         f"Held-out points per case: {len(cases[0].heldout_src) if cases else 0}. Run time {elapsed:.0f} s.", ""]
    settings = sorted({(s["lines"], s["noise"]) for s in summary})
    for fam in fams:
        L += [f"## {fam} (held-out RMS px; p95 of the 8-line exact setting; median solve ms)", ""]
        head = "| method | " + " | ".join(f"{nl} lines, {_fmt(n, 0)} px" for nl, n in settings) + " | p95 8/0 | ms |"
        L += [head, "|" + "---|" * (len(settings) + 3)]
        for m in methods:
            cells = []
            for nl, n in settings:
                s = idx.get((fam, nl, n, m))
                cells.append(_fmt(s["rms_all"]) if s else "-")
            s8 = idx.get((fam, 8, 0.0, m))
            L.append(f"| {m} | " + " | ".join(cells) + f" | {_fmt(s8['p95']) if s8 else '-'} | "
                     f"{_fmt(s8['ms'], 1) if s8 else '-'} |")
        L.append("")
    L += ["## The default (issue 10): ratio to the better of homography and AAAP", "",
          "| method | " + " | ".join(f"{f} {nl} lines {_fmt(n, 0)} px" for f, nl, n in CRITERION) + " | worst |",
          "|" + "---|" * (len(CRITERION) + 2)]
    for m, row in sorted(ratios.items(), key=lambda kv: max(kv[1])):
        L.append(f"| {m} | " + " | ".join(_fmt(r) for r in row) + f" | {_fmt(max(row))} |")
    L += ["", f"**{'Chosen' if passed else 'No method reaches 1.1x; closest'}: {best}** "
          f"(worst ratio {_fmt(max(ratios[best]))}).", ""]
    return "\n".join(L)


def write_csv(path: Path, recs: list[dict]) -> None:
    buf = io.StringIO()
    _csv_rows(buf, recs)
    path.write_text(buf.getvalue(), encoding="utf-8")


def evaluate(datadir, quick=False, cfgs=None, progress=None, seed: int = 0):
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    cfgs = cfgs or configs()
    with threadpool_limits(limits=1, user_api="blas"):
        cases = build_cases(datadir, quick, progress, seed)
        recs = []
        for c in cases:
            M.clear_cache()  # one photo's factorisations at a time (each Warper may hold 100s of MB)
            if progress:
                progress(f"solving: {c.name}")
            main_cfgs = [k for k in cfgs if k.label not in {r.label for r in registry_configs()}]
            extra = [k for k in cfgs if k not in main_cfgs]
            recs += run_case(c, main_cfgs, LINE_COUNTS[:2] if quick else LINE_COUNTS,
                             draws=1 if quick else NOISE_DRAWS, seed=seed)
            # MLS and APAP take about a second of CPU per solve (dense lattices): 8 and 16
            # lines, one noise draw, so that the command stays within minutes
            recs += run_case(c, extra, (8,) if quick else (8, 16), draws=1, seed=seed)
            if not quick:
                recs += run_case(c, SWEEP_CONFIGS, (8, 16), draws=1, seed=seed)
    return cases, recs, time.perf_counter() - t0


def _repo_figures() -> Path:
    """``resources/figures`` of the source checkout this module runs from."""
    return Path(__file__).resolve().parents[2] / "resources" / "figures"


def main(args, out_stream, err_stream) -> int:
    """The ``rephoto evaluate`` command (arguments parsed by :mod:`asapcore.cli`)."""
    from ..io.outputs import check_output
    from ..io.photos import atomic_write

    out_dir = Path(args.output_dir) if args.output_dir else _repo_figures()
    if not out_dir.is_dir():
        raise RephotoError(f"the output folder {out_dir} does not exist (choose one with --output-dir)")
    seed = int(getattr(args, "seed", 0) or 0)
    stem = ("evaluation-quick" if args.quick else "evaluation") + (f"-seed{seed}" if seed else "")
    # the checkout's own tables are regenerated in place; elsewhere an existing file needs --overwrite
    overwrite = bool(getattr(args, "overwrite", False)) or not args.output_dir
    csv_path = check_output(out_dir / f"{stem}.csv", overwrite=overwrite, suffixes=(".csv",))
    md_path = check_output(out_dir / f"{stem}.md", overwrite=overwrite, suffixes=(".md",))

    def progress(msg):
        print(f"  {msg}", file=err_stream, flush=True)

    cases, recs, elapsed = evaluate(args.datadir, quick=args.quick, progress=progress, seed=seed)
    summary = summarise(recs)
    main_labels = {c.label for c in configs()}
    default = choose_default([s for s in summary if s["method"] in main_labels])
    md = markdown(summary, recs, default, cases, elapsed)
    buf = io.StringIO()
    _csv_rows(buf, recs)
    text = buf.getvalue().encode("utf-8")
    atomic_write(csv_path, lambda f: f.write(text))
    mdb = md.encode("utf-8")
    atomic_write(md_path, lambda f: f.write(mdb))
    out_stream.write(md + "\n")
    print(f"wrote {md_path} and {csv_path} ({elapsed:.0f} s)", file=err_stream)
    return 0


def _csv_rows(stream, recs) -> None:
    cols = ["family", "case", "lines", "noise", "draw", "method", "rms", "p95", "ms", "error"]
    w = csv.DictWriter(stream, fieldnames=cols, extrasaction="ignore")
    w.writeheader()
    for r in recs:
        w.writerow({k: (f"{r[k]:.4f}" if isinstance(r[k], float) else r[k]) for k in cols})
