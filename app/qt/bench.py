"""``python -m app.qt.bench``: replay a scripted drag and measure the live loop as a user sees it.

A drag of ``--moves`` real mouse moves (QMouseEvents on the reference view's viewport, one every
``--interval-ms``, driven by a timer so the event loop runs between them as with a real mouse)
pulls one endpoint of the demo session in a circle.  For every move the latency is measured from
the event to the end of the first repaint of the reference view that shows an overlay solved
from that state or a later one.  A 4 ms heartbeat timer measures how long the GUI thread was
ever unable to run; the worker reports how many intermediate snapshots it skipped.

What the latency measures.  The moves come faster than frames (every 8 ms, as a 125 Hz mouse
sends them), so a move usually lands while the worker is busy with an earlier state, waits for
that frame, and is shown by the next one (or superseded by a newer move, which that frame
shows).  That wait is real: a person sees it.  Averaged over the moves, the per-event latency
equals the time-averaged age of the hand position the overlay on screen shows (the picture
updates once a frame, and in between it ages), so it is the measure of the lag a person sees,
and the target is judged on it.  Beside it the bench gives the pipeline's own latency per drawn
frame (the move whose state a frame shows -> that frame painted) and the time between drawn
frames: per event ~= per frame + half a frame interval.  Each drawn frame's path is stamped
(:data:`STAGES`: event, request, worker picks up, solve, render, emit, GUI slot, model update,
paint) and printed as medians and means.

Runs offscreen unless ``QT_QPA_PLATFORM`` says otherwise.
"""
from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

from .bench_frames import STAGES, first_paints, frame_stages, percentile

__all__ = ["run", "main", "STAGES"]

#: period of the timer that detects GUI-thread blocks (a gap longer than this is a block)
# 4 ms resolves a 50 ms block well; a 1 ms heartbeat (1000 Python wake-ups a second) took the
# GIL from the worker often enough to slow its renders measurably, which no user setup does
HEARTBEAT_MS = 4


def run(session_path: str | None = None, moves: int = 300, interval_ms: float = 8.0,
        preview_pixels: int | None = None, radius: float = 25.0, window_size=(1500, 900), app=None,
        paths: tuple[str, ...] = ("after",), rounds: int = 1) -> dict:
    """Run the bench; returns the figures as a dict (see :func:`main` for their meaning).

    ``paths`` names live paths of :data:`app.qt.worker.LIVE_PATHS`.  Each round drags once with
    each path in turn (the same circle, in the same window), so paths are compared on the same
    machine in the same minutes.  The top-level figures are those of the last path's drags;
    ``figures["paths"]`` maps each path to the median over its rounds of every number, and
    ``figures["drags"]`` lists each drag's figures in the order run.
    """
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from PySide6.QtCore import QElapsedTimer, QEvent, QEventLoop, QPointF, QSettings, Qt, QTimer
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication

    from ..model import edits
    from ..model.solving import PREVIEW_PIXELS, uses_engine
    from .gui import make_application
    from .main_window import MainWindow, demo_session_path
    from .worker import LIVE_PATHS, live_path, use_live_path

    unknown = [name for name in paths if name not in LIVE_PATHS]
    if unknown or not paths or rounds < 1:
        raise RuntimeError(f"live paths must be some of {', '.join(LIVE_PATHS)} and rounds >= 1, got {paths}, {rounds}")
    path_before = live_path()

    app = app or make_application()
    session_path = session_path or str(demo_session_path())
    if not Path(session_path).exists():
        raise FileNotFoundError(f"no session at {session_path} (give one with --session)")
    tmp = tempfile.TemporaryDirectory()
    settings = QSettings(os.path.join(tmp.name, "bench.ini"), QSettings.Format.IniFormat)
    win = MainWindow(settings=settings, preview_pixels=preview_pixels or PREVIEW_PIXELS)
    win.ask_unsaved = lambda: "discard"
    errors = []
    win.show_error = lambda title, text: errors.append(f"{title}: {text}")
    win.resize(*window_size)
    win.show()

    def pump_until(cond, timeout_s):
        """Run the Qt event loop (sleeping between events, as the app does) until ``cond()``.

        A busy loop of processEvents() here would itself take a core and the GIL from the
        worker, and measure the harness instead of the app.
        """
        if cond():
            return True
        loop = QEventLoop()
        deadline = time.perf_counter() + timeout_s
        done = {"ok": False}

        def check():
            if cond():
                done["ok"] = True
                loop.quit()
            elif time.perf_counter() > deadline:
                loop.quit()

        poll = QTimer()
        poll.setInterval(5)
        poll.timeout.connect(check)
        poll.start()
        loop.exec()
        poll.stop()
        return done["ok"]

    try:
        if not win.open_session(session_path):
            raise RuntimeError(f"cannot open {session_path}: {errors}")
        view = win.reference_view
        if not pump_until(lambda: win.model.good_result is not None and view.overlay_item.drawn_request_id >= 1, 60):
            raise RuntimeError(f"no first solve on screen: {errors or win.error_label.text()}")
        session = win.model.session
        target = None
        for pair in edits.all_pairs(session):
            pts = edits.pair_points(pair, "reference")
            if pts and pair.enabled:
                target = (pair.id, pts[0])
                break
        if target is None:
            raise RuntimeError("the session has no pair with a reference endpoint to drag")
        pid, start = target
        ref = win.model.photos["reference"]
        vp = view.viewport()

        def send(kind, xy):
            pos = view.viewportTransform().map(QPointF(*xy))
            etype = {"press": QEvent.Type.MouseButtonPress, "move": QEvent.Type.MouseMove,
                     "release": QEvent.Type.MouseButtonRelease}[kind]
            button = Qt.MouseButton.NoButton if kind == "move" else Qt.MouseButton.LeftButton
            buttons = Qt.MouseButton.NoButton if kind == "release" else Qt.MouseButton.LeftButton
            QApplication.sendEvent(vp, QMouseEvent(etype, pos, QPointF(vp.mapToGlobal(pos.toPoint())), button, buttons,
                                                   Qt.KeyboardModifier.NoModifier))

        def drag(moves: int = moves) -> dict:
            """One drag around the circle and back to its start; the figures of :func:`main`."""
            events = []  # (t_event, request_id)
            paints = []  # (t_end_of_paint, drawn_request_id)
            handler_ms = []
            paint_ms = []
            def on_paint(rid):
                paints.append((time.perf_counter(), rid))
                paint_ms.append(view.last_paint_ms)

            view.painted.connect(on_paint)
            # heartbeat: the longest gap between two 1 ms timer ticks is the longest GUI-thread block
            beat = {"last": math.nan, "max": 0.0}
            clock = QElapsedTimer()

            def tick():
                now = time.perf_counter()
                if not math.isnan(beat["last"]):
                    beat["max"] = max(beat["max"], now - beat["last"])
                beat["last"] = now

            heart = QTimer()
            heart.setTimerType(Qt.TimerType.PreciseTimer)
            heart.timeout.connect(tick)
            superseded0 = win.worker.superseded_total
            remote0 = getattr(win.worker.solver, "remote_runs", 0)
            shown = []
            received = {}
            def on_shown(r):
                shown.append(r)
                received[r.request_id] = time.perf_counter()

            win.resultShown.connect(on_shown)
            # the GUI thread's side of each result: when the slot got it, and when the model's
            # subscribers (overlay, status bar, panels) were done with it
            model_set = {}
            set_result = win.model.set_result

            def timed_set_result(result):
                t = time.perf_counter()
                set_result(result)
                if result is not None:
                    model_set[result.request_id] = (t, time.perf_counter())

            win.model.set_result = timed_set_result

            send("press", start)
            app.processEvents()
            path = []
            for k in range(1, moves + 1):
                a = 2 * math.pi * k / moves
                path.append((start[0] + radius * math.sin(a), start[1] - radius * (1 - math.cos(a)) * 0.5))
            state = {"i": 0}

            def step():
                i = state["i"]
                if i >= len(path):
                    driver.stop()
                    return
                t0 = time.perf_counter()
                send("move", path[i])
                t1 = time.perf_counter()
                handler_ms.append((t1 - t0) * 1e3)
                events.append((t0, win.last_request_id))
                state["i"] = i + 1

            driver = QTimer()
            driver.setTimerType(Qt.TimerType.PreciseTimer)
            driver.timeout.connect(step)
            clock.start()
            heart.start(HEARTBEAT_MS)
            driver.start(max(1, int(round(interval_ms))))
            pump_until(lambda: state["i"] >= len(path), moves * interval_ms / 1000 * 20 + 30)
            last_id = win.last_request_id
            pump_until(lambda: any(rid >= last_id for _, rid in paints), 30)
            heart.stop()
            t_release = time.perf_counter()
            send("release", path[-1])
            final_id = win.last_request_id
            pump_until(lambda: win.model.result is not None and win.model.result.request_id >= final_id, 30)
            release_ms = (received.get(final_id, math.nan) - t_release) * 1e3
            view.painted.disconnect(on_paint)
            win.resultShown.disconnect(on_shown)
            win.model.set_result = set_result
            pump_until(lambda: False, 0.3)  # the settled solve's edge offsets, before the next drag

            latencies = []
            unseen = 0
            for t_ev, rid in events:
                t_show = next((t for t, drawn in paints if drawn >= rid and t >= t_ev), None)
                if t_show is None:
                    unseen += 1
                else:
                    latencies.append((t_show - t_ev) * 1e3)
            in_drag = [r for r in shown if r.request_id <= last_id]
            drawn = [r for r in in_drag if r.overlay is not None]
            preview = (drawn[-1].overlay.shape[1], drawn[-1].overlay.shape[0]) if drawn else (0, 0)
            overlay_scale = drawn[-1].overlay_scale if drawn else math.nan
            ids_shown = {r.request_id for r in in_drag}
            requested = {rid for _, rid in events}
            stages = [((r.finished_at - r.submitted_at) * 1e3, (received[r.request_id] - r.finished_at) * 1e3)
                      for r in in_drag if r.request_id in received]
            event_at = {rid: t for t, rid in events}
            frames = frame_stages(in_drag, event_at, model_set, paints, paint_ms)
            ages = frames.pop("_ages")
            firsts = sorted({t for t, rid in first_paints(paints)})
            figures = {
                "submit_to_finish_median_ms": statistics.median([a for a, _ in stages]) if stages else math.nan,
                "finish_to_gui_median_ms": statistics.median([b for _, b in stages]) if stages else math.nan,
                "session": session_path,
                "reference_size": (ref.width, ref.height),
                "preview_size": preview,
                "preview_mp": preview[0] * preview[1] / 1e6,
                "preview_scale": overlay_scale,
                "moves": len(events),
                "interval_ms": interval_ms,
                "latency_median_ms": statistics.median(latencies) if latencies else math.nan,
                "latency_p95_ms": percentile(latencies, 0.95),
                "latency_max_ms": max(latencies) if latencies else math.nan,
                "frame_latency_median_ms": statistics.median(ages) if ages else math.nan,
                "frame_latency_p95_ms": percentile(ages, 0.95),
                "frame_interval_median_ms": statistics.median(b - a for a, b in zip(firsts, firsts[1:])) * 1e3
                if len(firsts) > 2 else math.nan,
                "release_to_settled_ms": release_ms,
                "never_shown": unseen,
                "gui_block_max_ms": max(0.0, beat["max"] * 1e3 - HEARTBEAT_MS),
                "handler_max_ms": max(handler_ms) if handler_ms else math.nan,
                "handler_median_ms": statistics.median(handler_ms) if handler_ms else math.nan,
                "paint_median_ms": statistics.median(paint_ms) if paint_ms else math.nan,
                "paints": len(paint_ms),
                "results_shown": len(in_drag),
                # frames whose solve kept the other rows' factor (asapcore.solve.drag)
                "fast_path_frames": sum(1 for r in in_drag if (getattr(r.warp, "info", None) or {}).get("dragged", 0) > 0),
                "skipped_superseded": win.worker.superseded_total - superseded0,
                # requests of this drag (and its release) answered by the live process
                "process_runs": getattr(win.worker.solver, "remote_runs", 0) - remote0,
                "skipped_states": len(requested - ids_shown),
                "solve_median_ms": statistics.median([r.solve_ms for r in in_drag]) if in_drag else math.nan,
                "render_median_ms": statistics.median([r.render_ms for r in in_drag if r.overlay is not None])
                if in_drag else math.nan,
                "solve_cpu_median_ms": statistics.median([r.cpu_ms[0] for r in in_drag]) if in_drag else math.nan,
                "render_cpu_median_ms": statistics.median([r.cpu_ms[1] for r in in_drag]) if in_drag else math.nan,
                "load_average": os.getloadavg()[0] if hasattr(os, "getloadavg") else math.nan,
                "cpus": os.cpu_count(),
                "errors": errors + ([win.error_label.text()] if win.error_label.text() else []),
                "stages": frames,
            }
            figures.update({f"stage_{k}_ms": v for k, v in frames.items()})
            return figures

        solver = win.worker.solver
        asked = {"id": -1}

        def serving() -> bool:
            """True once the live process answers (asking again each time the last request is answered)."""
            if solver.remote_runs > 0 or solver.failed:
                return True
            result = win.model.result
            if asked["id"] < 0 or (result is not None and result.request_id >= asked["id"]):
                asked["id"] = win.request_solve() or -1
            return False

        # untimed: each path's first drag (caches, and the live process started and answering)
        for name in paths:
            use_live_path(name, solver)
            _gui_path(win, LIVE_PATHS[name])
            if LIVE_PATHS[name].live_process and hasattr(solver, "remote_runs") \
                    and uses_engine(win.model.session.method):  # (other methods stay in the thread)
                if not pump_until(serving, 120) or solver.remote_runs == 0:
                    errors.append(f"{name}: the live process did not answer; its drags ran in the thread")
            drag(min(moves, 60))
        drags = []
        for _ in range(rounds):
            for name in paths:
                use_live_path(name, win.worker.solver)
                _gui_path(win, LIVE_PATHS[name])
                figures = drag()
                figures["path"] = name
                drags.append(figures)
        numbers = [k for k, v in drags[0].items() if isinstance(v, (int, float)) and not isinstance(v, bool)]
        summary = {name: {k: statistics.median([d[k] for d in drags if d["path"] == name]) for k in numbers}
                   for name in paths}
        figures = dict(drags[-1], paths=summary, drags=drags, rounds=rounds)
        figures.update(summary[paths[-1]])
        figures["errors"] = [e for d in drags for e in d["errors"]]
        # the same kind of frames in a loop of their own, in this process with nothing else
        # running: how much the live loop's own solve and render cost more than their work
        # (this machine's speed also varies 2x between quarters of an hour: this is the
        # run's own yardstick)
        alone = worker_steps(session_path, frames=60, rounds=2, paths=("after",),
                             radius=radius, display_scale=figures["preview_scale"])["after"]
        figures["alone_solve_ms"], figures["alone_render_ms"] = alone["solve_ms"], alone["render_ms"]
        return figures
    finally:
        if path_before is not None:
            use_live_path(path_before, win.worker.solver)
        _gui_path(win, LIVE_PATHS[live_path() or "after"])
        win.model._saved = win.model.session
        win.close()
        win.shutdown()
        app.processEvents()
        tmp.cleanup()


def _gui_path(win, path) -> None:
    """The window's part of a live path (see :class:`app.qt.worker.LivePath`)."""
    win.reference_view.RESULT_REPAINT_MS = path.result_repaint_ms
    win.reference_view.coalesce_repaints = path.coalesce_repaints
    win.status_after_paint = path.status_after_paint


def worker_steps(session_path: str | None = None, frames: int = 60, rounds: int = 5,
                 paths: tuple[str, ...] = ("before", "last-stop", "after"), radius: float = 25.0,
                 display_scale: float = 0.74) -> dict:
    """The worker's step alone, without Qt's event loop: ``Solver.run`` on the states of one drag
    around the circle, ``rounds`` times per path, paths interleaved.  Each request carries the
    frame of a view showing the whole photo at ``display_scale`` (the bench window's 0.74x);
    the paths without display frames render the whole photo within the pixel budget instead.

    Returns {path: {"solve_ms", "render_ms", "solve_cpu_ms", "render_cpu_ms", "step_cpu_ms"}},
    medians over every frame (wall time, CPU time of the thread, and the process's CPU time of
    the whole step, which counts OpenCV's own threads: the CPU figures are what load does not
    inflate).
    """
    from asapcore.io import session as session_io

    from ..model import edits
    from ..model.overlay_frame import OverlayFrame
    from ..model.photos import load_photo
    from ..model.solving import Solver, SolveRequest
    from .main_window import demo_session_path
    from .worker import live_path, use_live_path

    session = session_io.load(session_path or str(demo_session_path()))
    ref, mov = load_photo(str(session.reference_path)), load_photo(str(session.moving_path))
    pair = next((p for p in edits.all_pairs(session) if p.enabled and edits.pair_points(p, "reference")), None)
    if pair is None:
        raise RuntimeError("the session has no pair with a reference endpoint to drag")
    pts = edits.pair_points(pair, "reference")
    assert pts is not None
    states = [edits.replace_pair(session, edits.with_points(pair, "reference", [
        (pts[0][0] + radius * math.sin(2 * math.pi * k / frames),
         pts[0][1] - radius * (1 - math.cos(2 * math.pi * k / frames)) * 0.5), *pts[1:]])) for k in range(frames)]
    before = live_path()
    solver = Solver()
    figures: dict = {name: [] for name in paths}
    frame = OverlayFrame(-0.5, -0.5, round(ref.width * display_scale), round(ref.height * display_scale),
                         display_scale)
    try:
        for _ in range(rounds):
            for name in paths:
                use_live_path(name, solver)
                for i, state in enumerate(states):
                    c0 = time.process_time()
                    r = solver.run(SolveRequest(i, 0, state, (mov.width, mov.height), (ref.width, ref.height),
                                                moving_display=mov.bgra, moving_factor=mov.bgra_factor, frame=frame))
                    c1 = time.process_time()
                    if r.error:
                        raise RuntimeError(r.error)
                    figures[name].append((r.solve_ms, r.render_ms, *r.cpu_ms, (c1 - c0) * 1e3))
    finally:
        if before is not None:
            use_live_path(before)
    keys = ("solve_ms", "render_ms", "solve_cpu_ms", "render_cpu_ms", "step_cpu_ms")
    return {name: {k: statistics.median(v[j] for v in rows) for j, k in enumerate(keys)}
            for name, rows in figures.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m app.qt.bench", description=__doc__.split("\n\n")[0])
    p.add_argument("--session", help="session to drag in (default: the demo session)")
    p.add_argument("--moves", type=int, default=300)
    p.add_argument("--interval-ms", type=float, default=8.0, help="time between mouse moves (default 8 ms)")
    p.add_argument("--preview-pixels", type=int, default=None, help="overlay pixel budget (default 1000000)")
    p.add_argument("--path", default="after", help="live path to measure: after (the app's) or before (the "
                   "loop before issue 9)")
    p.add_argument("--compare", action="store_true", help="drag with the before, the last-stop and the after "
                   "path in turn, --rounds times each, and report them and the ratio after / before")
    p.add_argument("--paths", default=None, help="comma-separated live paths to drag with in turn (as --compare)")
    p.add_argument("--rounds", type=int, default=None, help="drags per path (default 1; 5 with --compare)")
    p.add_argument("--worker-only", action="store_true", help="time the worker's solve and preview render alone "
                   "(no window) for the before and the after path, interleaved")
    args = p.parse_args(argv)
    if args.worker_only:
        try:
            steps = worker_steps(args.session, rounds=args.rounds or 5)
        except (FileNotFoundError, RuntimeError) as exc:
            print(f"bench: {exc}", file=sys.stderr)
            return 2
        print("worker step alone (medians over the frames; thread CPU time in brackets; the step's CPU time "
              "on all threads):")
        for name, v in steps.items():
            print(f"  {name:9s} solve {v['solve_ms']:5.1f} ms ({v['solve_cpu_ms']:4.1f}), preview render "
                  f"{v['render_ms']:5.1f} ms ({v['render_cpu_ms']:4.1f}), step CPU {v['step_cpu_ms']:5.1f} ms")
        if {"before", "after"} <= set(steps):
            a, b = steps["before"], steps["after"]
            print(f"  after / before: render {b['render_ms'] / a['render_ms']:.2f} "
                  f"(CPU {b['render_cpu_ms'] / a['render_cpu_ms']:.2f}), step "
                  f"{(b['solve_ms'] + b['render_ms']) / (a['solve_ms'] + a['render_ms']):.2f}")
        return 0
    paths = tuple(args.paths.split(",")) if args.paths else (
        ("before", "last-stop", "after") if args.compare else (args.path,))
    rounds = args.rounds or (5 if args.compare or args.paths else 1)
    try:
        f = run(args.session, args.moves, args.interval_ms, args.preview_pixels, paths=paths, rounds=rounds)
    except (FileNotFoundError, RuntimeError) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    ok = lambda good: "ok" if good else "MISSED"  # noqa: E731
    print(f"Rephoto GUI bench: {f['session']}")
    print(f"  reference {f['reference_size'][0]}x{f['reference_size'][1]}, live preview "
          f"{f['preview_size'][0]}x{f['preview_size'][1]} ({f['preview_mp']:.2f} MP, "
          f"{f['preview_scale']:.2f} px per reference px)")
    print(f"  {f['moves']} mouse moves, one every {f['interval_ms']:g} ms, dragging a reference endpoint")
    print(f"  latency per event (move -> overlay of it or a newer state on screen): median {f['latency_median_ms']:.1f} ms "
          f"[{ok(f['latency_median_ms'] <= 16)} <= 16], p95 {f['latency_p95_ms']:.1f} ms "
          f"[{ok(f['latency_p95_ms'] <= 33)} <= 33], max {f['latency_max_ms']:.1f} ms")
    print(f"  per drawn frame (the move it shows -> its paint done): median {f['frame_latency_median_ms']:.1f} ms, "
          f"p95 {f['frame_latency_p95_ms']:.1f} ms; between drawn frames: median "
          f"{f['frame_interval_median_ms']:.1f} ms")
    print(f"  mouse release -> settled result on the GUI thread: {f['release_to_settled_ms']:.1f} ms")
    print(f"  longest GUI-thread block: {f['gui_block_max_ms']:.1f} ms [{ok(f['gui_block_max_ms'] <= 50)} <= 50]; "
          f"mouse-move handler median {f['handler_median_ms']:.1f} ms, max {f['handler_max_ms']:.1f} ms; "
          f"reference view repaint median {f['paint_median_ms']:.1f} ms ({f['paints']} repaints)")
    print(f"  results shown during the drag: {f['results_shown']}; intermediate snapshots skipped by the worker: "
          f"{f['skipped_superseded']}; states never drawn: {f['skipped_states']}; answered by the live "
          f"process: {f['process_runs']:g}; solved on the drag path (the other rows' factor kept): "
          f"{f['fast_path_frames']:g}")
    print(f"  worker: solve median {f['solve_median_ms']:.1f} ms, preview render median {f['render_median_ms']:.1f} ms "
          f"(thread CPU time {f['solve_cpu_median_ms']:.1f} + {f['render_cpu_median_ms']:.1f} ms)")
    print(f"  the same frames in a loop of their own (this process, no window busy): solve {f['alone_solve_ms']:.1f} ms, "
          f"render {f['alone_render_ms']:.1f} ms; in the drag {f['solve_median_ms'] / f['alone_solve_ms']:.1f}x "
          f"and {f['render_median_ms'] / f['alone_render_ms']:.1f}x that")
    print(f"  machine: {f['cpus']} CPUs, load average {f['load_average']:.2f} during the run"
          + ("  -- other processes were busy: figures are pessimistic" if f['load_average'] > 1.2 else ""))
    print("  one drag frame, over the frames drawn (ms):   median    mean")
    for name, _, _ in STAGES:
        print(f"    {name:40s}{f['stages'][name]:7.1f}{f['stages'][name + ' (mean)']:8.1f}")
    if f["errors"]:
        print(f"  errors: {f['errors']}")
    if len(paths) > 1:
        _print_comparison(f, paths)
    return 0


#: (figure, label, target) rows of the --compare table
_COMPARED = [
    ("latency_median_ms", "latency median, ms", 16), ("latency_p95_ms", "latency p95, ms", 33),
    ("latency_max_ms", "latency max, ms", None),
    ("frame_latency_median_ms", "per drawn frame median, ms", None), ("frame_latency_p95_ms", "per drawn frame p95, ms", None),
    ("frame_interval_median_ms", "between drawn frames, ms", None), ("gui_block_max_ms", "longest GUI block, ms", 50),
    ("release_to_settled_ms", "release -> settled result, ms", None),
    ("results_shown", "results shown", None), ("process_runs", "answered by the live process", None),
    ("fast_path_frames", "solved on the drag path", None),
    ("submit_to_finish_median_ms", "submit -> result, ms", None),
    ("finish_to_gui_median_ms", "result -> GUI thread, ms", None), ("solve_median_ms", "solve, ms", None),
    ("render_median_ms", "preview render, ms", None), ("solve_cpu_median_ms", "solve thread CPU, ms", None),
    ("render_cpu_median_ms", "render thread CPU, ms", None), ("paint_median_ms", "view repaint, ms", None),
    ("stage_emit -> GUI slot (mean)_ms", "emit -> GUI slot mean, ms", None),
    ("stage_model update (subscribers) (mean)_ms", "model update mean, ms", None),
    ("stage_updated -> paint starts (mean)_ms", "updated -> paint mean, ms", None),
    ("load_average", "load average", None),
]


def _print_comparison(f: dict, paths) -> None:
    before, after = paths[0], paths[-1]
    print(f"\n  {f['rounds']} drags per path, interleaved ({' / '.join(paths)}); medians over the drags:")
    print(f"  {'':32s}" + "".join(f"{name:>11s}" for name in paths) + f"{'ratio':>8s}  target")
    for key, label, target in _COMPARED:
        values = [f["paths"][name].get(key, math.nan) for name in paths]
        a, b = values[0], values[-1]
        ratio = b / a if a else math.nan
        goal = "" if target is None else f"<= {target} ({'ok' if b <= target else 'MISSED'})"
        print(f"  {label:32s}" + "".join(f"{v:11.1f}" for v in values) + f"{ratio:8.2f}  {goal}")
    print(f"  (ratio: {after} / {before})")
    print("  per drag (path: median / p95 latency ms, load):")
    print("   " + "; ".join(f"{d['path']}: {d['latency_median_ms']:.0f}/{d['latency_p95_ms']:.0f} "
                           f"({d['load_average']:.1f})" for d in f["drags"]))


if __name__ == "__main__":
    sys.exit(main())
