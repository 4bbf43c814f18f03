"""``python -m asapcore.experiments.fuzz --cases 10000``: hostile session files against the engine.

Sessions are drawn with hypothesis strategies in four families: *valid* (within every limit),
*near-valid* (a valid one with one to three fields broken), *hostile* (what an attacker or a
broken tool would write: huge numbers, deep nesting, thousands of pairs, photos that are
header bombs, FIFOs or links to ``/dev/zero``) and the *demo* session mutated.  Each case is
loaded, solved and saved by a worker child process whose address space is capped
(``RLIMIT_AS``), so that a runaway allocation fails inside it; a case that takes longer than
the time limit is a hang and the worker is replaced.  A sample of the cases also goes through
the command line (``rephoto info``) in a capped child.

Outcomes: ``ok``, ``documented`` (SessionError, PhotoError, ConstraintError, ConstraintConflict
with a one-line message), ``undocumented`` (any other exception leaving the API), ``traceback``
(a CLI run printing one), ``crash`` (the worker died), ``hang``, and ``noise`` (a case that
wrote to stderr: libpng messages, numpy warnings).

Needs ``hypothesis`` (in the ``test`` extra).  The tests in ``tests/test_fuzz.py`` run a few
hundred cases; this command runs as many as asked and prints the counts.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import select
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib
from collections import Counter
from pathlib import Path

__all__ = [
    "make_sandbox",
    "Runner",
    "session_cases",
    "run_cli",
    "DOCUMENTED",
    "MEMORY_CAP",
    "main",
]

#: address-space cap of every child that runs a case
MEMORY_CAP = 2 << 30
#: a case running longer than this (s) is a hang
HANG_S = 60.0
#: a JSON value nested in lists (the nesting attacks)
Nested = int | list["Nested"]
DOCUMENTED = ("SessionError", "PhotoError", "ConstraintError", "ConstraintConflict", "UnstableSolve")
DEMO = Path(__file__).resolve().parents[2] / "resources" / "demo"

GOOD_PHOTOS = ("ref.png", "mov.png", "ref16.tif", "dogman_front.png", "dogman_angle.png")
HOSTILE_PHOTOS = (
    "bomb32k.png",  # a 100-byte PNG declaring 32000 x 32000
    "bomb20k.png",  # 20000 x 20000: over the pixel limit
    "bomb14k.png",  # 14000 x 14000: under the limit, but its data is missing
    "truncated.png",
    "empty.png",
    "text.png",
    "fifo.png",
    "folder.png",
    "zero.png",  # a link to /dev/zero
    "dangling.png",
    "missing.png",
)


# --- the sandbox: photos good and bad -------------------------------------------------------


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)


def header_bomb(width: int, height: int) -> bytes:
    """A valid-looking PNG header declaring ``width x height`` with almost no pixel data."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    idat = zlib.compress(b"\x00" * 64)
    return b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", idat) + _chunk(b"IEND", b"")


def make_sandbox(folder: os.PathLike | str) -> Path:
    """Fill ``folder`` with the photos the cases name; returns it."""
    import cv2
    import numpy as np

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(1)
    cv2.imwrite(str(folder / "ref.png"), rng.integers(0, 255, (150, 200, 3), dtype=np.uint8))
    cv2.imwrite(str(folder / "mov.png"), rng.integers(0, 255, (180, 240, 3), dtype=np.uint8))
    cv2.imwrite(str(folder / "ref16.tif"), rng.integers(0, 65535, (120, 160, 3), dtype=np.uint16))
    for name in ("dogman_front.png", "dogman_angle.png", "demo.rephoto.json"):
        shutil.copy(DEMO / name, folder / name)
    (folder / "bomb32k.png").write_bytes(header_bomb(32000, 32000))
    (folder / "bomb20k.png").write_bytes(header_bomb(20000, 20000))
    (folder / "bomb14k.png").write_bytes(header_bomb(14000, 14000))
    good = (folder / "mov.png").read_bytes()
    (folder / "truncated.png").write_bytes(good[: len(good) // 3])
    (folder / "empty.png").write_bytes(b"")
    (folder / "text.png").write_text("not a photo\n")
    for name, make in (
        ("fifo.png", lambda p: os.mkfifo(p)),
        ("folder.png", lambda p: os.mkdir(p)),
        ("zero.png", lambda p: os.symlink("/dev/zero", p)),
        ("dangling.png", lambda p: os.symlink(folder / "nothing-here.png", p)),
    ):
        if not os.path.lexists(folder / name):
            make(folder / name)
    return folder


def _sha(folder: Path) -> dict:
    import hashlib

    return {n: hashlib.sha256((folder / n).read_bytes()).hexdigest() for n in (*GOOD_PHOTOS, "demo.rephoto.json")}


# --- strategies ----------------------------------------------------------------------------


def session_cases():
    """A hypothesis strategy of ``(family, text)``: a session file's text and its family."""
    from hypothesis import strategies as st

    from .. import limits

    coord = st.floats(0, 110, allow_nan=False, allow_infinity=False)  # inside every good photo
    point = st.tuples(coord, coord).map(list)
    segment = st.tuples(point, point).map(list)
    edge_numbers = st.sampled_from(
        [0, -0.0, -1, 1e-300, 5e-324, 1e-5, 1e12, 1e15, 2**63, -(2**63), 1e308, -1e308, 10**400,
         -(10**400), 0.5, 1000, 10**6, 1e300, 3.5, 299, 300, 301, 2000, 1e-7, 1e3, 1e-3]
    )
    junk = st.recursive(
        st.none() | st.booleans() | edge_numbers | st.integers() | st.floats(allow_nan=False, allow_infinity=False)
        | st.text(max_size=8) | st.sampled_from(["\ud800.png", "a\x00b", "", " ", "../../etc/passwd", "fifo.png"]),
        lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner, max_size=4),
        max_leaves=12,
    )

    @st.composite
    def line(draw, k):
        kind = draw(st.sampled_from(["flexible", "linear", "vertical", "horizontal", "angle"]))
        obj = {"id": k, "kind": kind, "moving": draw(segment), "enabled": draw(st.booleans())}
        obj["reference"] = draw(segment) if kind in ("flexible", "linear") else None
        if kind == "angle":
            obj["angle"] = draw(st.floats(-360, 360))
        if draw(st.booleans()):
            obj["samples_per_cell"] = draw(st.floats(0.1, limits.MAX_SAMPLES_PER_CELL))
        return obj

    @st.composite
    def valid(draw):
        n_lines = draw(st.integers(0, 8))
        n_points = draw(st.integers(0, 4))
        lines = [draw(line(k)) for k in range(n_lines)]
        points = [{"id": 100 + k, "moving": draw(point), "reference": draw(point), "enabled": True}
                  for k in range(n_points)]
        method = {"name": draw(st.sampled_from(["aaap", "asap", "two-triangle", "bilinear", "custom"])),
                  "alpha": draw(st.floats(0.1, 10)), "beta": draw(st.floats(1e-3, 1.0)),
                  "cells": draw(st.integers(1, 80)), "samples_per_cell": draw(st.floats(0.2, 4)),
                  "border": draw(st.sampled_from(["free", "fixed", "sliding"]))}
        return {"format": "rephoto-session", "version": 1,
                "reference": {"path": draw(st.sampled_from(GOOD_PHOTOS))},
                "moving": {"path": draw(st.sampled_from(GOOD_PHOTOS))},
                "lines": lines, "points": points, "method": method, "view": {"zoom": 1.0}}

    def places(obj, path=()):
        yield path
        if isinstance(obj, dict):
            for k, v in obj.items():
                yield from places(v, (*path, k))
        elif isinstance(obj, list):
            for k, v in enumerate(obj):
                yield from places(v, (*path, k))

    @st.composite
    def mutated(draw, base):
        data = json.loads(json.dumps(base))
        for _ in range(draw(st.integers(1, 3))):
            spots = list(places(data))[1:]
            if not spots:
                break
            where = draw(st.sampled_from(spots))
            parent = data
            for key in where[:-1]:
                parent = parent[key]
            action = draw(st.sampled_from(["set", "set", "edge", "delete", "photo"]))
            if action == "delete":
                del parent[where[-1]]
            elif action == "photo":
                role = draw(st.sampled_from(["reference", "moving"]))
                data[role] = {"path": draw(st.sampled_from(HOSTILE_PHOTOS + GOOD_PHOTOS))}
            else:
                parent[where[-1]] = draw(edge_numbers if action == "edge" else junk)
        return data

    @st.composite
    def hostile(draw):
        data = draw(valid())
        attack = draw(st.sampled_from(
            ["pairs", "spc", "cells", "nest_view", "nest_unknown", "bigint", "coords", "photo", "surrogate",
             "alpha_beta", "tiny", "samples_total", "dup_ids"]))
        if attack == "pairs":
            count = draw(st.sampled_from([1001, 3000, 10000]))
            data["points"] = [{"id": k, "moving": [k % 200, k % 150], "reference": [k % 190, k % 140]}
                              for k in range(count)]
        elif attack == "spc":
            data["lines"] = [{"id": 1, "moving": [[0, 0], [200, 140]], "reference": [[5, 5], [190, 130]],
                              "samples_per_cell": draw(st.sampled_from([21, 1000, 1e300, 1e-300]))}]
        elif attack == "cells":
            data["method"]["cells"] = draw(st.sampled_from([301, 500, 1000, 10**6]))
        elif attack in ("nest_view", "nest_unknown"):
            depth = draw(st.integers(60, 1200))
            nested: Nested = 0
            for _ in range(depth):
                nested = [nested]
            data["view" if attack == "nest_view" else "unknown_key"] = nested
        elif attack == "bigint":
            data["lines"] = [{"id": 1, "moving": [[10**400, 0], [5, 5]], "reference": [[0, 0], [9, 9]]}]
        elif attack == "coords":
            big = draw(st.sampled_from([2.0**63, 1e15, -1e308, 1e7, 5e6, 3000.0]))
            data["lines"] = [{"id": 1, "moving": [[10, 10], [100, 80]], "reference": [[big, 0], [9, 9]]}]
        elif attack == "photo":
            data[draw(st.sampled_from(["reference", "moving"]))] = {"path": draw(st.sampled_from(HOSTILE_PHOTOS))}
        elif attack == "surrogate":
            data["moving"] = {"path": "\ud800.png"}
        elif attack == "alpha_beta":
            data["method"].update(alpha=draw(st.sampled_from([1e12, 1e-12, 1.0])),
                                  beta=draw(st.sampled_from([1e-300, 1e12, 1e-9, 1e-3])))
        elif attack == "tiny":
            a = draw(point)
            size = draw(st.sampled_from([1e-5, 1e-3, 0.4, 0.6]))
            data["lines"] = [{"id": 1, "moving": [a, [a[0] + size, a[1]]], "reference": [[5, 5], [90, 60]]}]
        elif attack == "samples_total":
            data["method"]["samples_per_cell"] = 20
            data["method"]["cells"] = 300
            data["lines"] = [{"id": k, "moving": [[0, k], [239, 179 - k]], "reference": [[0, k], [199, 149 - k]],
                              "kind": "linear"} for k in range(draw(st.integers(1, 40)))]
        elif attack == "dup_ids":
            data["points"] = [{"id": 1, "moving": [1, 1], "reference": [1, 1]}] * 2
        return data

    demo = json.loads((DEMO / "demo.rephoto.json").read_text())
    family = st.sampled_from(["valid", "near-valid", "near-valid", "hostile", "demo"])

    def text_of(data):
        return json.dumps(data)  # ensure_ascii: lone surrogates survive as \\ud800 escapes

    @st.composite
    def case(draw):
        kind = draw(family)
        if kind == "valid":
            data = draw(valid())
        elif kind == "near-valid":
            data = draw(mutated(draw(valid())))
        elif kind == "hostile":
            data = draw(hostile())
        else:
            data = draw(mutated(demo))
        try:
            return kind, text_of(data)
        except (RecursionError, ValueError):
            return kind, json.dumps({"format": "rephoto-session"})

    return case()


# --- the worker ------------------------------------------------------------------------------


def _one_case(folder: Path, text: str) -> dict:
    from ..io import session as sessions
    from ..methods.for_session import solve_session

    path = folder / "case.rephoto.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    started = time.perf_counter()
    stage = "load"
    try:
        s = sessions.load(path)
        stage = "solve"
        if not s.missing:
            solve_session(s)
        stage = "save"
        sessions.save(s, folder / "out.rephoto.json")
        outcome, kind, message = "ok", "", ""
    except Exception as exc:  # classify everything: that is the point
        kind = type(exc).__name__
        message = str(exc)
        documented = kind in DOCUMENTED and "\n" not in message and message.strip()
        outcome = "documented" if documented else "undocumented"
        if not documented:
            import traceback

            message = "".join(traceback.format_exception(exc))[-1500:]
    return {
        "outcome": outcome,
        "type": kind,
        "stage": stage,
        "message": message[:1500],
        "seconds": time.perf_counter() - started,
        "rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    }


def _cap_memory(limit: int = MEMORY_CAP) -> None:
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def worker_main(folder: str) -> int:
    """Read one JSON request per line on stdin, answer one JSON line per case on stdout."""
    _cap_memory()
    cases = Path(folder)
    import warnings

    warnings.simplefilter("default")  # warnings are seen (as noise on stderr), not errors
    out = sys.stdout
    for line in sys.stdin:
        request = json.loads(line)
        result = _one_case(cases, request["text"])
        out.write(json.dumps(result) + "\n")
        out.flush()
    return 0


class Runner:
    """Feeds cases to a capped worker child, replacing it when it dies or hangs."""

    def __init__(self, folder: os.PathLike | str, hang_s: float = HANG_S, command: list | None = None):
        self.folder = Path(folder)
        self.hang_s = hang_s
        self.command = command or [sys.executable, "-m", "asapcore.experiments.fuzz", "--worker", str(self.folder)]
        self.proc: subprocess.Popen[bytes] | None = None
        self.stderr_path = self.folder / "worker-stderr.txt"
        self.originals = _sha(self.folder)

    def _start(self) -> subprocess.Popen[bytes]:
        env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", PYTHONWARNINGS="default")
        root = str(Path(__file__).resolve().parents[2])
        env["PYTHONPATH"] = root + os.pathsep + env.get("PYTHONPATH", "")
        self._stderr = open(self.stderr_path, "ab")
        self.proc = subprocess.Popen(
            self.command, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._stderr, env=env, bufsize=0,
        )
        return self.proc

    def stop(self) -> None:
        if self.proc is not None:
            if self.proc.poll() is None:
                self.proc.kill()
            self.proc.wait()
            self.proc = None
            self._stderr.close()

    def run(self, text: str) -> dict:
        proc = self.proc
        if proc is None or proc.poll() is not None:
            self.stop()
            proc = self._start()
        # both pipes exist: _start asks for them
        stdin, stdout = proc.stdin, proc.stdout
        assert stdin is not None and stdout is not None
        before = self.stderr_path.stat().st_size if self.stderr_path.exists() else 0
        started = time.perf_counter()
        try:
            stdin.write((json.dumps({"text": text}) + "\n").encode())
            stdin.flush()
        except BrokenPipeError:
            pass
        buffer = b""
        while not buffer.endswith(b"\n"):
            left = self.hang_s - (time.perf_counter() - started)
            ready, _, _ = select.select([stdout], [], [], max(left, 0))
            if not ready:
                self.stop()
                return {"outcome": "hang", "type": "", "message": f"over {self.hang_s:g} s", "rss_mb": 0}
            chunk = os.read(stdout.fileno(), 65536)
            if not chunk:
                code = proc.wait()
                self.stop()
                return {"outcome": "crash", "type": f"exit {code}", "message": "", "rss_mb": 0}
            buffer += chunk
        result = json.loads(buffer)
        noise = (self.stderr_path.stat().st_size if self.stderr_path.exists() else 0) - before
        if noise:
            with open(self.stderr_path, "rb") as f:
                f.seek(before)
                result["stderr"] = f.read(400).decode("utf-8", "replace")
        changed = [n for n, h in _sha(self.folder).items() if self.originals[n] != h]
        if changed:
            result["outcome"] = "overwrote"
            result["message"] = f"changed {changed}"
            self.originals = _sha(self.folder)
        return result


def run_cli(folder: Path, text: str, timeout: float = HANG_S) -> dict:
    """``rephoto info`` on the case in a capped child: exit status and what it printed."""
    path = folder / "cli-case.rephoto.json"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    root = str(Path(__file__).resolve().parents[2])
    env = dict(os.environ, PYTHONPATH=root, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    try:
        done = subprocess.run(
            [sys.executable, "-m", "asapcore.cli", "info", str(path)], capture_output=True, text=True,
            timeout=timeout, env=env, preexec_fn=_cap_memory,
        )
    except subprocess.TimeoutExpired:
        return {"outcome": "hang", "message": ""}
    err = done.stderr.strip()
    if "Traceback" in done.stderr:
        return {"outcome": "traceback", "message": err[-1500:]}
    if done.returncode == 0:
        return {"outcome": "ok", "message": ""}
    if done.returncode == 2 and err.startswith("rephoto: ") and "\n" not in err:
        return {"outcome": "documented", "message": err}
    return {"outcome": "crash" if done.returncode < 0 else "undocumented", "message": f"exit {done.returncode}: {err[-800:]}"}


# --- the command -----------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m asapcore.experiments.fuzz", description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=1000)
    parser.add_argument("--cli-every", type=int, default=25, help="run the CLI on every Nth case (0: never)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--report", help="write every non-ok, non-documented case here (JSON lines)")
    parser.add_argument("--worker", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return worker_main(args.worker)
    try:
        from hypothesis import HealthCheck, Phase, given, seed, settings
    except ImportError:
        print("python -m asapcore.experiments.fuzz needs hypothesis: pip install -e .[test]", file=sys.stderr)
        return 2

    counts: Counter = Counter()
    cli_counts: Counter = Counter()
    by_family: Counter = Counter()
    slowest = [0.0]
    peak = [0.0]
    report = open(args.report, "w") if args.report else None
    started = time.time()
    with tempfile.TemporaryDirectory(prefix="rephoto-fuzz-") as tmp:
        folder = make_sandbox(tmp)
        runner = Runner(folder)
        n = [0]

        @seed(args.seed)
        @settings(max_examples=args.cases, database=None, deadline=None, phases=[Phase.generate],
                  suppress_health_check=list(HealthCheck))
        @given(session_cases())
        def one(case):
            family, text = case
            n[0] += 1
            result = runner.run(text)
            counts[result["outcome"]] += 1
            by_family[(family, result["outcome"])] += 1
            if result.get("stderr"):
                counts["noise"] += 1
            slowest[0] = max(slowest[0], result.get("seconds", 0.0))
            peak[0] = max(peak[0], result.get("rss_mb", 0.0))
            interesting = result["outcome"] not in ("ok", "documented") or result.get("stderr")
            if args.cli_every and n[0] % args.cli_every == 0:
                cli = run_cli(folder, text)
                cli_counts[cli["outcome"]] += 1
                if cli["outcome"] not in ("ok", "documented"):
                    interesting = True
                    result["cli"] = cli
            if interesting and report:
                report.write(json.dumps({"family": family, "text": text[:4000], **result}) + "\n")
                report.flush()
            if n[0] % 500 == 0:
                print(f"  {n[0]} cases, {time.time() - started:.0f} s: {dict(counts)}", file=sys.stderr, flush=True)

        try:
            one()
        finally:
            runner.stop()
    if report:
        report.close()
    total = sum(v for k, v in counts.items() if k != "noise")
    print(f"{total} sessions in {time.time() - started:.0f} s (memory cap {MEMORY_CAP >> 30} GiB per child, "
          f"hang = over {HANG_S:g} s)")
    for key in ("ok", "documented", "undocumented", "crash", "hang", "overwrote", "noise"):
        print(f"  {key:<13} {counts.get(key, 0)}")
    print(f"  peak RSS of a worker {peak[0]:.0f} MB; slowest case {slowest[0]:.1f} s")
    print("  by family: " + ", ".join(f"{f}/{o} {c}" for (f, o), c in sorted(by_family.items())))
    if cli_counts:
        print(f"{sum(cli_counts.values())} CLI runs (rephoto info): " + ", ".join(
            f"{k} {cli_counts.get(k, 0)}" for k in ("ok", "documented", "traceback", "undocumented", "crash", "hang")))
    bad = counts["undocumented"] + counts["crash"] + counts["hang"] + counts["overwrote"]
    bad += cli_counts["traceback"] + cli_counts["undocumented"] + cli_counts["crash"] + cli_counts["hang"]
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
