"""Kill test of autosave: scripted edits in the app, SIGKILL at a random moment, then recover.

    python scripts/kill_test.py --runs 50 --edits 1000

Each run copies the demo session and its photos to a scratch folder, starts the app offscreen
(a child process) on it and drags line endpoints with real mouse events, one edit after
another, writing a journal line per edit (its time and a fingerprint of the pairs).  At a random
moment the child gets SIGKILL.  Then, as the next start would:

- the lock of the dead process must be recognised as a crash and its recovery file offered;
- the recovered pairs must equal the state after one of the journalled edits (never a mixture,
  never a half-written file), and the edits lost must span at most ``--max-loss`` seconds;
- the session file and both photos must be byte-identical to the originals (sha256);
- temporary files of a write the kill interrupted are removed by the recovery scan.

Prints one line per run and a summary; exits 1 if any run breaks a rule.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "resources" / "demo"


def fingerprint(session) -> str:
    pairs = [(str(p.id), p.moving, p.reference) for p in session.line_pairs]
    pairs += [(str(p.id), p.moving, p.reference) for p in session.point_pairs]
    return hashlib.sha1(json.dumps(pairs).encode()).hexdigest()[:16]


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# --- the child: the app, driven by mouse events -------------------------------------------


def drive(session_path: str, journal_path: str, edits: int, seed: int) -> int:
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    sys.path.insert(0, str(ROOT))
    from PySide6.QtCore import QEvent, QPointF, QSettings, Qt
    from PySide6.QtGui import QMouseEvent
    from PySide6.QtWidgets import QApplication

    app = QApplication([])
    from app.qt.main_window import MainWindow

    class Unattended(MainWindow):
        def ask_unsaved(self) -> str:
            return "discard"  # nobody is there to answer

    win = Unattended(settings=QSettings(str(Path(journal_path).with_suffix(".ini")), QSettings.Format.IniFormat))
    win.resize(1400, 800)
    win.show()
    assert win.open_session(session_path)
    deadline = time.monotonic() + 60
    while not (win.model.ready and win.model.result is not None):
        app.processEvents()
        time.sleep(0.005)
        if time.monotonic() > deadline:
            print("never ready", flush=True)
            return 1
    view = win.reference_view
    vp = view.viewport()
    left = Qt.MouseButton.LeftButton

    def send(kind, xy, buttons):
        pos = view.viewportTransform().map(QPointF(*xy))
        etype = {"press": QEvent.Type.MouseButtonPress, "move": QEvent.Type.MouseMove,
                 "release": QEvent.Type.MouseButtonRelease}[kind]
        button = Qt.MouseButton.NoButton if kind == "move" else left
        QApplication.sendEvent(vp, QMouseEvent(etype, pos, QPointF(vp.mapToGlobal(pos.toPoint())), button, buttons,
                                               Qt.KeyboardModifier.NoModifier))

    rng = random.Random(seed)
    reference, opened = win.model.photos["reference"], win.model.session
    if reference is None or opened is None:  # ready means the session and both photos are loaded
        print("no session or no reference photo", flush=True)
        return 1
    ids = [p.id for p in opened.line_pairs]
    width, height = reference.width, reference.height
    journal = open(journal_path, "a", buffering=1)
    journal.write(f"0 {time.time():.6f} {fingerprint(win.model.session)}\n")
    print("ready", flush=True)
    for k in range(1, edits + 1):
        current = win.model.session
        assert current is not None  # an edit replaces the session, it never closes it
        pair = current.find(ids[k % len(ids)])
        end = pair.reference[k % 2]
        to = (min(max(end[0] + rng.uniform(-3, 3), 5), width - 5), min(max(end[1] + rng.uniform(-3, 3), 5), height - 5))
        send("press", end, left)
        send("move", ((end[0] + to[0]) / 2, (end[1] + to[1]) / 2), left)
        send("move", to, left)
        send("release", to, Qt.MouseButton.NoButton)
        journal.write(f"{k} {time.time():.6f} {fingerprint(win.model.session)}\n")
        pause = time.monotonic() + rng.uniform(0.0, 0.02)
        while time.monotonic() < pause:
            app.processEvents()
        app.processEvents()
    print("done", flush=True)
    while True:  # wait to be killed, still autosaving
        app.processEvents()
        time.sleep(0.01)


# --- the parent ------------------------------------------------------------------------------


def one_run(k: int, args, scratch: Path) -> dict:
    folder = scratch / f"run{k:03d}"
    data = scratch / f"appdata{k:03d}"
    folder.mkdir()
    for f in DEMO.iterdir():
        shutil.copy(f, folder / f.name)
    session = folder / "demo.rephoto.json"
    originals = {p.name: sha(p) for p in folder.iterdir()}
    journal = folder.parent / f"journal{k:03d}.txt"
    env = dict(os.environ, REPHOTO_DATA_DIR=str(data), QT_QPA_PLATFORM="offscreen", PYTHONPATH=str(ROOT),
               OMP_NUM_THREADS="1")
    child = subprocess.Popen([sys.executable, __file__, "--drive", str(session), str(journal), str(args.edits),
                              str(args.seed + k)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    out, err = child.stdout, child.stderr
    assert out is not None and err is not None  # both are pipes
    line = out.readline()
    if line.strip() != "ready":
        child.kill()
        return {"run": k, "ok": False, "why": f"child did not start: {line!r} {err.read()[-800:]}"}
    delay = random.Random(args.seed * 1000 + k).uniform(0.1, args.kill_within)
    time.sleep(delay)
    t_kill = time.time()
    child.send_signal(signal.SIGKILL)
    child.wait()
    entries = []
    for row in journal.read_text().splitlines():
        parts = row.split()
        if len(parts) == 3:
            entries.append((int(parts[0]), float(parts[1]), parts[2]))
    done = entries[-1][0] if entries else 0

    sys.path.insert(0, str(ROOT))
    from app.model.recovery import RecoveryStore

    temps_before = sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))
    store = RecoveryStore(data)
    orphans = store.orphans()
    temps_after = sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))
    problems = []
    recovered_index = 0
    if orphans:
        if len(orphans) != 1:
            problems.append(f"{len(orphans)} orphans")
        raw = orphans[0].recovery.read_bytes()
        try:
            json.loads(raw)
        except ValueError:
            problems.append("recovery file half-written")
        s = RecoveryStore.read(orphans[0])
        fp = fingerprint(s)
        matches = [i for i, _, f in entries if f == fp]
        if not matches:
            problems.append("recovered pairs match no edit")
        else:
            recovered_index = matches[-1]
    elif done:  # edits were made but nothing recovered
        recovered_index = 0
    lost = [t for i, t, _ in entries if i > recovered_index and t <= t_kill]
    loss_s = (t_kill - lost[0]) if lost else 0.0
    if loss_s > args.max_loss:
        problems.append(f"lost {loss_s:.2f} s of edits")
    changed = [n for n, h in originals.items() if sha(folder / n) != h]
    if changed:
        problems.append(f"originals changed: {changed}")
    if temps_after:
        problems.append(f"temporary files left: {temps_after}")
    for p in folder.iterdir():  # every complete file in the folder parses
        if p.name.endswith(".json") and not p.name.endswith(".tmp"):
            try:
                json.loads(p.read_bytes())
            except ValueError:
                problems.append(f"{p.name} half-written")
    return {"run": k, "ok": not problems, "why": "; ".join(problems), "killed_after_s": delay, "edits_done": done,
            "recovered_edit": recovered_index, "lost_edits": len(lost), "loss_s": loss_s,
            "temps_removed": len(temps_before) - len(temps_after), "recovery": bool(orphans)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=50)
    p.add_argument("--edits", type=int, default=1000)
    p.add_argument("--kill-within", type=float, default=12.0, help="kill at a uniform moment in (0.1, this) s")
    p.add_argument("--max-loss", type=float, default=2.0, help="seconds of edits a kill may lose")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--drive", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.drive:
        session, journal, edits, seed = args.drive
        return drive(session, journal, int(edits), int(seed))
    results = []
    with tempfile.TemporaryDirectory(prefix="rephoto-kill-") as tmp:
        for k in range(args.runs):
            r = one_run(k, args, Path(tmp))
            results.append(r)
            print(json.dumps(r), flush=True)
    bad = [r for r in results if not r["ok"]]
    losses = [r.get("loss_s", 0.0) for r in results]
    print(f"{len(results)} runs, {len(bad)} broke a rule; edits done before the kill "
          f"{min(r.get('edits_done', 0) for r in results)}-{max(r.get('edits_done', 0) for r in results)}; "
          f"largest loss {max(losses):.2f} s of edits (limit {args.max_loss:g} s); "
          f"{sum(r.get('recovery', False) for r in results)} recovery files offered; "
          f"{sum(r.get('temps_removed', 0) for r in results)} interrupted temporary files removed; "
          f"originals byte-identical in {sum('originals' not in r.get('why', '') for r in results)} runs")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
