"""The "compare methods" view: the current session warped by several methods side by side
(the paper's Fig. 8 layout), each tile labelled with the method, its solve time and the image
agreement of the line pairs (:mod:`asapcore.rendering.agreement`, RMS edge offset); clicking a tile makes
that method the session's.

The solving and rendering run on a :class:`~app.qt.worker.Job` thread, one method after the other,
each tile shown as soon as it is ready.
"""
from __future__ import annotations

import math
import queue
from dataclasses import replace

import numpy as np
from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QImage, QPainter, QPixmap
from PySide6.QtWidgets import (
    QDialog,
    QGridLayout,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QScrollArea,
    QToolButton,
    QVBoxLayout,
    QWidget,
)

from asapcore import methods as registry
from asapcore.methods.for_session import method_with

from ..model.solving import Solver, SolveRequest
from .worker import Job

__all__ = ["CompareDialog", "DEFAULT_METHODS", "session_with_method", "tile_label", "agreement_summary"]

#: the paper's Fig. 8 compares AAAP, MLS, ASAP and triangle ASAP; the homography and AAAP-h
#: are the baselines a photographer knows and the planar-scene answer; auto is the default
DEFAULT_METHODS = ("auto", "aaap", "mls-affine", "asap", "tri-asap", "homography", "aaap-h")
#: pixel budget of one tile's render
TILE_PIXELS = 160_000
COLUMNS = 3
TILE_ICON = QSize(296, 200)


def session_with_method(session, name: str):
    """``session`` solved by registry method ``name`` (its parameters at their defaults, the
    grid fields kept)."""
    m = method_with(session.method, name)
    return replace(session, method=m)


def agreement_summary(agreements: dict, min_confidence: float = 0.4) -> tuple[float, int, int]:
    """``(rms offset px, measured, total)`` of the pairs' image agreement
    (:mod:`asapcore.rendering.agreement`): how far the warped modern edges lie from the vintage ones
    along the line pairs, over the pairs whose edge is clear enough to measure."""
    good = [a.offset for a in agreements.values() if a.measured and a.confidence >= min_confidence]
    rms = math.sqrt(sum(o * o for o in good) / len(good)) if good else math.nan
    return rms, len(good), len(agreements)


def tile_label(name: str, result, agreement=None) -> str:
    """``"AAAP\\nsolve 12 ms \u00b7 edges 0.4 px"``: the solve of the prepared method (not its
    preparation) and the RMS image agreement of the line pairs when measured."""
    label = registry.spec(name).label
    if result is None or not result.ok:
        return f"{label}\n{'failed' if result is not None else '...'}"
    ms = getattr(result.warp, "solve_time_ms", math.nan)
    if not math.isfinite(ms):
        ms = result.solve_ms
    text = f"{label}\nsolve {ms:.0f} ms"
    if agreement is not None and agreement[1]:
        text += f" \u00b7 edges {agreement[0]:.2f} px"
    return text


def compare_job(session, moving, reference, names, tiles: queue.Queue, tile_pixels: int = TILE_PIXELS):
    """The job function: solve and render each method and measure its image agreement, putting
    ``(name, SolveResult, agreement summary or None)`` on ``tiles``."""
    from asapcore.rendering.agreement import pair_agreements, to_grey

    def work(progress, cancelled):
        display = moving.bgra if moving.bgra is not None else moving.display
        factor = moving.bgra_factor if moving.bgra is not None else 1.0
        greys = None
        for k, name in enumerate(names):
            if cancelled():
                return k
            s = session_with_method(session, name)
            request = SolveRequest(k, 0, s, (moving.width, moving.height), (reference.width, reference.height),
                                   display, tile_pixels, moving_factor=factor)
            result = Solver().run(request, cancel=cancelled)
            agreement = None
            if result.ok:
                if greys is None:
                    greys = (to_grey(reference.display), to_grey(moving.display))
                try:
                    agreement = agreement_summary(pair_agreements(*greys, result.warp, s.line_pairs, cancelled))
                except Exception:  # a figure, not the result: the tile shows without it
                    agreement = None
            tiles.put((name, result, agreement))
            progress((k + 1) / len(names))
        return len(names)

    return work


class CompareDialog(QDialog):
    """Tiles of the session rendered by several methods.

    Signals
    -------
    methodChosen(str) : a tile was clicked; the window makes it the session's method.
    """

    methodChosen = Signal(str)

    def __init__(self, model, parent=None):
        super().__init__(parent)
        self.setObjectName("compare_dialog")
        self.setWindowTitle("Compare Methods")
        self.model = model
        self._job: Job | None = None
        self._tiles: queue.Queue = queue.Queue()
        self.results: dict = {}
        self.agreements: dict = {}
        self.buttons: dict[str, QToolButton] = {}

        self.methods = QListWidget()
        self.methods.setObjectName("compare_methods")
        for name in registry.names():
            item = QListWidgetItem(registry.spec(name).label)
            item.setData(Qt.ItemDataRole.UserRole, name)
            item.setToolTip(registry.spec(name).summary)
            item.setFlags(item.flags() | Qt.ItemFlag.ItemIsUserCheckable)
            item.setCheckState(Qt.CheckState.Checked if name in DEFAULT_METHODS else Qt.CheckState.Unchecked)
            self.methods.addItem(item)
        self.methods.setMaximumWidth(190)
        self.render_button = QPushButton("Render")
        self.render_button.setObjectName("compare_render")
        self.render_button.setToolTip("Solve and render the session with the ticked methods")
        self.render_button.clicked.connect(self.start)
        self.status = QLabel()
        self.status.setObjectName("compare_status")
        self.status.setWordWrap(True)
        side = QVBoxLayout()
        side.addWidget(QLabel("Methods"))
        side.addWidget(self.methods, 1)
        side.addWidget(self.render_button)
        side.addWidget(self.status)

        self.grid_host = QWidget()
        self.grid = QGridLayout(self.grid_host)
        self.grid.setSpacing(6)
        scroll = QScrollArea()
        scroll.setWidgetResizable(True)
        scroll.setWidget(self.grid_host)
        hint = QLabel("Click a result to make it the session's method.")
        main = QVBoxLayout()
        main.addWidget(hint)
        main.addWidget(scroll, 1)
        lay = QHBoxLayout(self)
        lay.addLayout(side)
        lay.addLayout(main, 1)
        self.resize(1190, 800)
        model.events.session.connect(self._on_session)

    # --- running --------------------------------------------------------------------------
    def chosen_names(self) -> list[str]:
        out = []
        for i in range(self.methods.count()):
            item = self.methods.item(i)
            if item.checkState() == Qt.CheckState.Checked:
                out.append(item.data(Qt.ItemDataRole.UserRole))
        return out

    def start(self) -> None:
        """Solve and render the session with every ticked method (a running comparison stops)."""
        self.stop()
        m = self.model
        if not m.solvable:
            self.status.setText("Open a session with both photos first." if not m.ready
                                else "Wait until the replaced photo is read.")
            return
        names = self.chosen_names()
        self._clear_tiles()
        self.results, self.agreements = {}, {}
        if not names:
            self.status.setText("Tick at least one method.")
            return
        self._names = names
        self._reference = m.photos["reference"]
        self._add_reference_tile()
        for k, name in enumerate(names, start=1):
            self._add_tile(k, name)
        ref = self._reference
        self._tiles = queue.Queue()
        work = compare_job(m.session, m.photos["moving"], ref, names, self._tiles)
        self._job = Job(work, name="compare")
        self._job.progressed.connect(self._drain, Qt.ConnectionType.QueuedConnection)
        # bound methods of this GUI-thread dialog, not lambdas: the slots run on the GUI thread
        self._job.succeeded.connect(self._succeeded, Qt.ConnectionType.QueuedConnection)
        self._job.failed.connect(self._failed, Qt.ConnectionType.QueuedConnection)
        self.status.setText(f"Rendering 0 of {len(names)}\u2026")
        self._job.start()

    def stop(self) -> None:
        if self._job is not None:
            self._job.stop()
            self._job = None

    @property
    def running(self) -> bool:
        return self._job is not None and self._job.isRunning()

    def _drain(self, fraction=None) -> None:
        while True:
            try:
                name, result, agreement = self._tiles.get_nowait()
            except queue.Empty:
                break
            self.results[name] = result
            self.agreements[name] = agreement
            self._show_tile(name, result, agreement)
        self.status.setText(f"Rendered {len(self.results)} of {len(self._names)}")

    def _succeeded(self, job, value) -> None:
        self._finished(job)

    def _finished(self, job) -> None:
        self._drain()
        if job is self._job:
            self._job = None
        failed = [registry.spec(n).label for n, r in self.results.items() if not r.ok]
        text = f"Rendered {len(self.results)} methods."
        if failed:
            text += " Failed: " + ", ".join(failed) + " (hover for the reason)."
        self.status.setText(text)

    def _failed(self, job, message: str) -> None:
        self._drain()
        if job is self._job:
            self._job = None
        self.status.setText(f"The comparison stopped: {message}")

    # --- tiles ----------------------------------------------------------------------------
    def _clear_tiles(self) -> None:
        for b in self.buttons.values():
            self.grid.removeWidget(b)
            b.deleteLater()
        self.buttons = {}

    def _add_reference_tile(self) -> None:
        """The reference photo first, as in the paper's Fig. 8 (not a method: not clickable)."""
        ref = np.ascontiguousarray(self._reference.display)
        image = QImage(ref.data, ref.shape[1], ref.shape[0], ref.strides[0], QImage.Format.Format_RGB888)
        b = QToolButton()
        b.setObjectName("tile_reference")
        b.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextUnderIcon)
        b.setAutoRaise(True)
        b.setEnabled(True)
        b.setIconSize(TILE_ICON)
        b.setMinimumSize(TILE_ICON + QSize(10, 44))
        b.setIcon(QPixmap.fromImage(image.scaled(TILE_ICON, Qt.AspectRatioMode.KeepAspectRatio,
                                                 Qt.TransformationMode.SmoothTransformation)))
        b.setText("Reference (vintage)\nthe target")
        self.grid.addWidget(b, 0, 0)
        self.buttons["reference"] = b

    def _add_tile(self, k: int, name: str) -> None:
        b = QToolButton()
        b.setObjectName(f"tile_{name}")
        b.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextUnderIcon)
        b.setCheckable(True)
        b.setAutoRaise(True)
        b.setIconSize(TILE_ICON)
        b.setMinimumSize(TILE_ICON + QSize(10, 44))
        b.setText(tile_label(name, None))
        b.setToolTip(registry.spec(name).summary)
        b.clicked.connect(lambda checked=False, n=name: self._choose(n))
        self.grid.addWidget(b, k // COLUMNS, k % COLUMNS)
        self.buttons[name] = b
        self._mark_current()

    def _show_tile(self, name: str, result, agreement=None) -> None:
        b = self.buttons.get(name)
        if b is None:
            return
        b.setText(tile_label(name, result, agreement))
        if not result.ok:
            b.setToolTip(f"{registry.spec(name).summary}\n\n{result.error}")
            return
        b.setIcon(QPixmap.fromImage(self._composite(result)))
        total = f"{result.solve_ms:.0f} ms with preparing the method" if math.isfinite(result.solve_ms) else ""
        residual = getattr(result.warp, "max_residual", math.nan)
        edges = ""
        if agreement is not None:
            edges = (f"\nimage agreement: the warped edges lie {agreement[0]:.2f} px (RMS) from the vintage ones "
                     f"along {agreement[1]} of {agreement[2]} line pairs" if agreement[1]
                     else "\nimage agreement: no clear common edge along the line pairs")
        b.setToolTip(f"{registry.spec(name).summary}\n{total}\nlargest residual {residual:.2f} px{edges}")

    def _composite(self, result) -> QImage:
        """The warped moving photo over the reference, both at the tile's scale."""
        over = np.ascontiguousarray(result.overlay)
        h, w = over.shape[:2]
        ref = np.ascontiguousarray(self._reference.display)  # kept alive while QImage reads it
        base = QImage(ref.data, ref.shape[1], ref.shape[0], ref.strides[0],
                      QImage.Format.Format_RGB888).scaled(w, h, Qt.AspectRatioMode.IgnoreAspectRatio,
                                                          Qt.TransformationMode.SmoothTransformation)
        top = QImage(over.data, w, h, over.strides[0], QImage.Format.Format_ARGB32_Premultiplied)
        out = QImage(w, h, QImage.Format.Format_ARGB32_Premultiplied)
        painter = QPainter(out)
        painter.drawImage(0, 0, base)
        painter.setOpacity(0.85)  # a little of the reference shows through: misalignment ghosts
        painter.drawImage(0, 0, top)
        painter.end()
        return out

    def _choose(self, name: str) -> None:
        self.methodChosen.emit(name)
        self._mark_current()

    def _mark_current(self) -> None:
        s = self.model.session
        current = s.method.name if s is not None else None
        for n, b in self.buttons.items():
            if n != "reference":
                b.setChecked(n == current)

    def _on_session(self, session, phase) -> None:
        if phase != "changing":
            self._mark_current()

    # --- closing --------------------------------------------------------------------------
    def done(self, code: int) -> None:
        self.stop()
        super().done(code)

    def closeEvent(self, event) -> None:
        self.stop()
        try:
            self.model.events.session.disconnect(self._on_session)
        except (RuntimeError, TypeError, ValueError):
            pass
        super().closeEvent(event)
