"""The live solve's child process (issue 9): its overlay is the in-thread render, pixel for pixel,
and both sample the moving photo where the warp's exact inverse says; a release and a zoom reuse
the very objects the parent got; a child that dies leaves the solve to the thread.

The truth is the one of tests/test_overlay_frame.py: the moving photo is a picture of its own
coordinates (float32 x, y), so each overlay pixel is the moving position it sampled, compared
with the warp's closed-form inverse at the pixel's centre.
"""
from __future__ import annotations

import os
import signal
import time
from dataclasses import replace
from multiprocessing import shared_memory
from pathlib import Path

import numpy as np
import pytest

from app.model.live_process import ProcessSolver
from app.model.overlay_frame import view_frame
from app.model.solving import Solver, SolveRequest
from asapcore import LinePair
from asapcore.io.session import Method, Session

W, H = 480, 320
#: screen px between a preview pixel's sample and the warp's exact inverse (the bound of
#: tests/test_overlay_frame.py for a solved warp: its kinks at the lines fall between lattice nodes)
POSITION_BOUND_SCREEN_PX = 0.25
#: seconds a child may take to start (it imports numpy, scipy, OpenCV) on a loaded machine
START_S = 120.0


def _coordinates() -> np.ndarray:
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
    return np.dstack([xx, yy, np.zeros_like(xx), np.ones_like(xx)])


def _session(dx: float = 0.0) -> Session:
    pairs = (LinePair(moving=((40.0, 60.0), (440.0, 60.0)), reference=((42.0 + dx, 58.0), (437.0, 66.0)), id=1),
             LinePair(moving=((60.0, 80.0), (60.0, 300.0)), reference=((63.0, 80.0), (58.0, 296.0 - dx)), id=2))
    return Session(reference_path=Path("ref.png"), moving_path=Path("mov.png"), line_pairs=pairs,
                   method=Method(name="aaap", cells=24))


def _request(rid, session, image, frame, settled=False):
    return SolveRequest(rid, 0, session, (W, H), (W, H), moving_display=image, frame=frame, settled=settled)


def _started(solver: ProcessSolver, image, frame) -> None:
    """Ask until the child answers (requests are solved in the thread while it starts)."""
    deadline = time.monotonic() + START_S
    rid = 0
    while solver.remote_runs == 0:
        assert time.monotonic() < deadline, "the live process did not start"
        rid += 1
        assert solver.run(_request(-rid, _session(), image, frame, settled=True)).ok
        time.sleep(0.02)
    assert solver.ready and solver.process is not None and solver.process.is_alive()


@pytest.fixture
def pair():
    solver = ProcessSolver()
    yield solver
    solver.close()


def test_the_process_overlay_is_the_thread_s_render_and_samples_the_exact_inverse(pair):
    image = _coordinates()
    frame = view_frame((W, H), 0.64, (10.2, 7.9), (400, 300))
    zoomed = view_frame((W, H), 1.9, (-200.4, -90.6), (400, 300))
    assert frame is not None and zoomed is not None
    _started(pair, image, frame)
    local = Solver()
    runs = pair.remote_runs
    for rid, (dx, f) in enumerate([(3.0, frame), (-4.0, zoomed)], 1):
        remote = pair.run(_request(rid, _session(dx), image, f))
        here = local.run(_request(rid, _session(dx), image, f))
        assert pair.remote_runs == runs + rid  # answered by the child
        assert remote.ok and remote.frame == f and remote.overlay.dtype == np.float32
        # the same code on the same values: the same warp and the same pixels, bit for bit
        np.testing.assert_array_equal(remote.warp.vertices, here.warp.vertices)
        assert dict(remote.warp.residuals) == dict(here.warp.residuals)
        np.testing.assert_array_equal(remote.overlay, here.overlay)
        # and both where the exact inverse says (the independent truth)
        ii, jj = np.meshgrid(np.arange(f.width), np.arange(f.height))
        centres = np.stack([f.x0 + (ii + 0.5) / f.scale, f.y0 + (jj + 0.5) / f.scale], axis=-1)
        truth = remote.warp.inverse(centres.reshape(-1, 2)).reshape(f.height, f.width, 2)
        x, y = truth[..., 0], truth[..., 1]
        inner = np.isfinite(x) & (x > 2) & (x < W - 3) & (y > 2) & (y < H - 3) & (remote.overlay[..., 3] > 0)
        assert inner.mean() > 0.5
        assert np.abs(remote.overlay[..., :2] - truth)[inner].max() * f.scale <= POSITION_BOUND_SCREEN_PX


def test_a_zoom_and_a_release_give_back_the_objects_the_parent_already_has(pair):
    image = _coordinates()
    frame = view_frame((W, H), 0.64, (10.2, 7.9), (400, 300))
    zoomed = view_frame((W, H), 1.9, (-200.4, -90.6), (400, 300))
    _started(pair, image, frame)
    session = _session(2.5)
    first = pair.run(_request(1, session, image, frame))
    solves, renders = pair.solves, pair.renders
    finer = pair.run(_request(2, session, image, zoomed))  # the same warp, rendered into the new frame
    assert finer.redrawn and finer.warp is first.warp and pair.solves == solves and pair.renders == renders + 1
    release = pair.run(_request(3, session, image, zoomed, settled=True))
    assert release.reused and release.warp is first.warp and release.overlay is finer.overlay
    assert (pair.solves, pair.renders) == (solves, renders + 1)  # no second solve, no second render
    assert release.session is session  # the parent's own value, not the child's copy


def test_a_child_that_dies_leaves_the_solve_to_the_thread(pair):
    image = _coordinates()
    frame = view_frame((W, H), 0.64, (10.2, 7.9), (400, 300))
    _started(pair, image, frame)
    pid = pair.process.pid
    os.kill(pid, signal.SIGKILL)
    pair.process.join(30)
    runs = pair.remote_runs
    result = pair.run(_request(1, _session(1.0), image, frame))
    assert result.ok and result.overlay is not None and pair.remote_runs == runs
    assert pair.process is None and not pair.ready
    later = pair.run(_request(2, _session(-1.0), image, frame))  # and it stays in the thread
    assert later.ok and pair.remote_runs == runs and pair.process is None


def test_close_ends_the_child_and_frees_the_shared_memory(pair):
    image = _coordinates()
    frame = view_frame((W, H), 0.64, (10.2, 7.9), (400, 300))
    _started(pair, image, frame)
    pid = pair.process.pid
    names = [pair._image[1].name, pair._output.name]
    pair.close()
    assert pair.process is None and pair.exitcode == 0  # it left by itself when asked
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # gone, and reaped
    for name in names:
        with pytest.raises(FileNotFoundError):
            shared_memory.SharedMemory(name=name)
    # asked again after close: the thread answers, no new child
    again = pair.run(_request(1, replace(_session(), method=Method(name="aaap", cells=24)), image, frame))
    assert again.ok


def test_methods_of_the_registry_are_solved_in_the_child_as_in_the_thread(pair):
    # new sessions solve with "auto", a method of the registry: its drags belong in the child
    # too (they stayed in the thread until stop 17, the GIL's reach and all)
    image = _coordinates()
    frame = view_frame((W, H), 0.64, (10.2, 7.9), (400, 300))
    _started(pair, image, frame)
    local = Solver()
    for rid, name in enumerate(("auto", "homography", "aaap-h"), 1):
        session = replace(_session(0.5 * rid), method=Method(name=name, cells=24))
        runs = pair.remote_runs
        remote = pair.run(_request(rid, session, image, frame, settled=True))
        here = local.run(_request(rid, session, image, frame, settled=True))
        assert remote.ok and pair.remote_runs == runs + 1, name
        assert type(remote.warp) is type(here.warp)
        np.testing.assert_array_equal(remote.overlay, here.overlay)


def test_a_method_whose_warps_cannot_be_sent_back_stays_in_the_thread(pair, caplog):
    # MLS keeps a closure in its transform: the child cannot pickle it; the thread answers that
    # request and every later one of the method, and the child goes on with the others
    image = _coordinates()
    frame = view_frame((W, H), 0.64, (10.2, 7.9), (400, 300))
    _started(pair, image, frame)
    runs = pair.remote_runs
    mls = replace(_session(), method=Method(name="mls-affine", cells=24))
    with caplog.at_level("INFO", logger="app.model.live_process"):
        first = pair.run(_request(1, mls, image, frame))
    assert first.ok and first.overlay is not None and pair.remote_runs == runs
    assert "mls-affine" in pair.thread_methods and "cannot send mls-affine's warps back" in caplog.text
    again = pair.run(_request(2, replace(_session(1.0), method=mls.method), image, frame))
    assert again.ok and pair.remote_runs == runs  # not sent to the child again
    engine = pair.run(_request(3, _session(2.0), image, frame))
    assert engine.ok and pair.remote_runs == runs + 1  # the child still answers the engine


def test_without_display_frames_the_child_renders_the_whole_photo_as_the_thread_does(pair):
    image = _coordinates()
    small = view_frame((W, H), 1.9, (-200.4, -90.6), (120, 90))  # a view smaller than the photo
    _started(pair, image, small)
    assert pair.local._warper is None  # the child holds the factor: the thread's copy was let go
    pair.display_frames = False  # the loop before issue 9: the whole photo within the pixel budget
    local = Solver()
    local.display_frames = False
    runs = pair.remote_runs
    remote = pair.run(_request(1, _session(1.5), image, small))
    here = local.run(_request(1, _session(1.5), image, small))
    assert pair.remote_runs == runs + 1 and remote.frame == here.frame != small
    assert remote.overlay.shape[:2] == here.frame.shape
    np.testing.assert_array_equal(remote.overlay, here.overlay)
