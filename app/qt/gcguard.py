"""Python's cyclic garbage collector, run on the GUI thread only.

The collector runs in whichever thread happens to allocate when a generation's count passes
its threshold.  With the app's worker threads busy allocating (solves, renders), that is
often a worker, and a collection there destroys whatever cyclic garbage is waiting: a closed
window, a dialog, their widgets, QImages.  Qt widgets destroyed off the GUI thread crash the
process at random places (seen as segfaults "in a CHOLMOD solve on the worker thread" and "in
the canvas").  So automatic collection is switched off and a GUI-thread timer collects
instead, by the same generation thresholds (the approach pyqtgraph's GarbageCollector takes).
"""
from __future__ import annotations

import gc

from PySide6.QtCore import QCoreApplication, QObject, QTimer

__all__ = ["GuiThreadCollector", "install"]

#: how often the GUI thread looks at the collector's counts
INTERVAL_MS = 500


class GuiThreadCollector(QObject):
    """Disables automatic collection; collects on a GUI-thread timer by the usual thresholds."""

    def __init__(self, parent: QObject | None = None, interval_ms: int = INTERVAL_MS):
        super().__init__(parent)
        self.setObjectName("rephoto-gc")
        self.threshold = gc.get_threshold()
        self.collections = 0
        gc.disable()
        self._timer = QTimer(self)
        self._timer.timeout.connect(self.check)
        self._timer.start(interval_ms)

    def check(self) -> None:
        """Collect the oldest generation whose count passed its threshold, as Python would."""
        c0, c1, c2 = gc.get_count()
        t0, t1, t2 = self.threshold
        if c0 <= t0:
            return
        generation = 2 if (c1 > t1 and c2 > t2) else 1 if c1 > t1 else 0
        gc.collect(generation)
        self.collections += 1


def install() -> GuiThreadCollector | None:
    """Install the collector on the running QCoreApplication (once; call on the GUI thread).
    Returns it, or None when there is no application yet."""
    app = QCoreApplication.instance()
    if app is None:
        return None
    found = app.findChild(GuiThreadCollector, "rephoto-gc")
    if found is not None:
        gc.disable()  # someone may have re-enabled it
        return found
    return GuiThreadCollector(app)
