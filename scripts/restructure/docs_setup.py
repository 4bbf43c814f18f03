#!/usr/bin/env python3
"""docs/architecture.md redrawn for the new layout (run from the repository root after restructure.py).

Replaces the head of the file (up to "### The solve") and the "## app" section (up to
"### The perspective mode"); the sections in between and after, written by others, are kept.
"""
from __future__ import annotations

import sys
from pathlib import Path

HEAD = '''# How Rephoto is built

Layers, one direction of dependency; import-linter checks it (`lint-imports`, the contracts in
`pyproject.toml`, run by `tests/test_layers.py`):

```
app/launcher.py  `rephoto`: the core's sub-commands without Qt, else the GUI
app/qt/          PySide6: windows, canvases and items, panels, dialogs, the worker threads
app/model/       Qt-free: the session model, pure edits, events, pointer logic, the live solve's snapshot
asapcore/        numpy / scipy / OpenCV only: mathematics, files, rendering, CLI (never Qt, never app)
```

Contracts: `asapcore` never imports Qt or `app`; `app.model.model` never imports Qt (nor `app.qt`);
`app.launcher > app.qt > app.model.model > asapcore`; inside the core
`cli > experiments > evaluation > methods > perspective > io > rendering > solve > transforms > mesh`.
`asapcore/errors.py` (the exception types) and `asapcore/limits.py` (the guard values every layer
checks against) sit beside the layers; `limits` names two of `io`'s error types lazily, the one
import the layer contract is told to ignore.

## asapcore, one folder per idea

| folder | modules | holds |
|---|---|---|
| `mesh/` | `energy`, `assembly`, `grid` | per-cell matrices (`square_matrix(alpha, beta)`, presets, quads 3.3, triangles 3.4, mean-value alpha); the sparse Hermitian `L` and its real form; `Grid` (cells over a photo, numbering, point location, bilinear weights) |
| `solve/` | `constraints`, `solver`, `factor`, `kkt` | `LinePair`, `PointPair` compiled into rows `T p = d`; `Warper` (factor once per grid, alpha, beta, border; solve each constraint set exactly); the CHOLMOD factor; the plain sparse KKT solve (the tests' oracle, the benchmark's baseline) |
| `transforms/` | `grid_warp`, `degenerate` | `Warp`, the immutable result (forward, inverse, residuals, conflicts, energy, folds); the collapse and fold checks made before a warp is used |
| `rendering/` | `render`, `_raster`, `composite`, `framing`, `visual_diff`, `agreement` | exact and preview rendering of a warp, banded export; blend / side-by-side / difference / checker; output framing and `largest_rectangle`; image evidence on renders (edge agreement of a pair) |
| `io/` | `photos`, `session`, `outputs`, `tempfiles` | photos with orientation, ICC and EXIF, atomic writes; the session file (`docs/session-format.md`) and `Session.solve()`; the one output guard every writing path uses; stale temporary files |
| `perspective/` | `correct`, `upright`, `linefind`, `keystone`, `cli`, `evaluate` | the single-photo mode: lines and pins, quick actions, grid and homography solves; the camera-rotation homography; segment detection; synthetic leaning photos; `rephoto new` / `warp` of perspective sessions; the evaluation table |
| `evaluation/` | `cases`, `data`, `lines`, `methods`, `run`, `scene`, `softsolve` | measured error on pairs with known geometry (`rephoto evaluate`) |
| `experiments/` | `run`, `fig6`, `demo`, `bench`, `bench_render`, `robustness`, `fuzz` | the paper's experiments, the demo PNG, the benchmarks, generated stress runs (`python -m asapcore.experiments.bench`, `.robustness`, `.fuzz`) |
| `cli.py` | | the Qt-free `rephoto` sub-commands |

Public names stay importable from `asapcore` (`Grid`, `LinePair`, `PointPair`, `Warper`, `Warp`,
energies, errors) and `asapcore.render(...)`, `asapcore.io.session`, `asapcore.io.photos` load their
modules on first use.

'''

APP = '''## app

- `model/` (Qt-free; the contract keeps it so):
  - `model.SessionModel`: the current immutable `Session`, the selection, the latest result, and
    plain-Python events (`events.py`); views subscribe and never keep their own copy.
  - `edits`: pure functions from a session to the next; `qt/commands` wraps them in
    `QUndoCommand`s (consecutive moves of one handle merge, a drag is one command pushed on release).
  - `interaction.CanvasController`: press / move / release logic for drawing and dragging,
    testable with plain event objects.
  - `solving.Solver` keeps a `Warper` (reused while `warper_key` holds) and turns a
    `SolveRequest` (a frozen snapshot) into a `SolveResult` with the preview overlay;
    `perspective_live` is the same for the perspective mode.
  - `photos`, `core`, `composites`, `exporting`, `recovery`: photo loading for display and line
    detection, the core calls the app makes, composite pictures, the export guard, recovery files.
- `qt/`: `main_window.MainWindow` (layout, actions, file lifecycle, export), `canvas` (the
  `PhotoView`s and their items), `panels`, `dialogs`, `filedialogs`, `commands`, `worker`
  (`SolverWorker` on one `QThread`, `Job` for photo loads, detection and export), `autosave`,
  `perspective_*` (the perspective window, canvas and its entry points), `gui` (the
  application object, screenshots), `scripted`, `selftest`, `bench` (`python -m app.qt.bench`).
- `assets` (Qt-free, beside the layers) is the one place that finds `resources/`: inside the
  installed package (`rephoto_app/resources`, or `app/resources` in the PyInstaller bundle)
  through `importlib.resources`, else beside the package in a checkout; `REPHOTO_RESOURCES`
  overrides it. `qt/selftest` (`rephoto --selftest`) checks an install or bundle.
- Painting: the photo and the pairs not being edited are cached at screen resolution, and
  repaints are limited to one per display frame. PySide6 holds the GIL during Qt's C++ painting,
  so every repaint costs the solver thread time.

### A drag, from the mouse to the pixels

```
mouse move on the viewport
  -> app/qt/canvas.py     PhotoView.mouseMoveEvent: Qt event -> Pointer (scene px, tolerance)
  -> app/model/interaction.py  CanvasController.move: the dragged handle's new position
  -> app/model/edits.py   a pure edit: Session -> next Session (frozen)
  -> app/model/model.py   SessionModel.set_session(session, "changing") -> events.session
  -> app/qt/main_window.py  _on_session -> request_solve: a frozen SolveRequest
                          (session, photo sizes, display pixels, request id, generation)
  -> app/qt/worker.py     SolverWorker.submit: one slot; a newer request supersedes a pending one
       [worker QThread]
  -> app/model/solving.py Solver.run: warper_for (kept Warper) -> Warper.solve(pairs)
  -> asapcore/solve/solver.py  Gamma cache + dense saddle (drag factor reused) -> one back-substitution
  -> asapcore/transforms/grid_warp.py  Warp (vertices, residuals, conflicts)
  -> asapcore/rendering/render.py  render(..., quality="preview") -> premultiplied BGRA overlay
  -> SolverWorker.result_ready (queued signal)
       [GUI thread]
  -> MainWindow._on_worker_result: stale ids and old generations dropped
  -> SessionModel.set_result -> events.result
  -> app/qt/canvas.py     OverlayItem repaints (at most once per display frame)
mouse release
  -> CanvasController.release: one commit(before, after, text, merge_key) to the undo stack
     (app/qt/commands.py); the command sets the final session with phase "changed", which solves
     and renders the same state once more (settled; issue 9 wants this second solve dropped)
```

'''


def main():
    p = Path("docs/architecture.md")
    text = p.read_text()
    try:
        i = text.index("### The solve")
        a = text.index("## app\n")
        b = text.index("### The perspective mode")
    except ValueError as e:
        sys.exit(f"docs_setup: anchor missing: {e}")
    p.write_text(HEAD + text[i:a] + APP + text[b:])
    print("docs_setup: done")


if __name__ == "__main__":
    main()
