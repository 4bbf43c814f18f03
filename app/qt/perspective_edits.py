"""The perspective window's edits: lines and pins drawn, deleted or changed, suggestions accepted
or rejected (singly, all, or by a quick action), method and framing chosen.  Each is one undo
step (:meth:`PerspectiveWindow.commit`)."""
from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from asapcore import LinePair
from asapcore.io.session import Method
from asapcore.perspective import correct as P
from asapcore.perspective.linefind import Suggestion, propose
from asapcore.rendering.framing import Framing

from ..model import edits
from ..model.perspective_state import PerspectiveState
from .perspective_panel import METHODS
from .window_part import WindowPart
from .worker import Job

__all__ = ["PerspectiveEdits"]


class PerspectiveEdits(WindowPart):
    """Part of :class:`app.qt.perspective_window.PerspectiveWindow` (a mixin)."""

    state: PerspectiveState
    selected: tuple[str, Any] | None  # ("line" | "point" | "suggestion", id or index)
    #: the opening detection while it runs: its segments are offered when it lands, unless the
    #: person decided about suggestions meanwhile (Reject all, Suggest Segments)
    detection: Job | None = None

    # =================================================================== edits
    def add_line(self, tool: str, a, b) -> None:
        a, b = (float(a[0]), float(a[1])), (float(b[0]), float(b[1]))
        lid = self._next_id()
        if tool == "move":
            line = P.dragged_line((a, b), lid)
            text = "Add a line to move"
        elif tool == "angle":
            angle = round(math.degrees(math.atan2(-(b[1] - a[1]), b[0] - a[0])))
            line = LinePair((a, b), kind="angle", angle=float(angle), id=lid)
            text = "Add a line at an angle"
        else:
            line = LinePair((a, b), kind=tool, id=lid)
            text = f"Add a {tool} line"
        self.selected = ("line", lid)
        self._edit_session(edits.put_pair(self.state.session, line), text)

    def add_pin(self, xy) -> None:
        pid = self._next_id()
        self.selected = ("point", pid)
        self._edit_session(edits.put_pair(self.state.session, P.pinned_point((float(xy[0]), float(xy[1])), pid)), "Pin a point")

    def delete_selected(self) -> None:
        if self.selected is None:
            return
        kind, key = self.selected
        s = self.state.session
        if kind == "line":
            self._edit_session(edits.remove_pair(s, key), "Delete a line")
        elif kind == "point":
            self._edit_session(edits.remove_pair(s, key), "Delete a pin")
        elif kind == "suggestion":
            self.reject_selected()
            return
        self.selected = None
        self._refresh()

    def _angle_edited(self) -> None:
        line = self._selected_line()
        if line is None or line.kind != "angle" or abs(line.angle - self.angle_box.value()) < 1e-9:
            return
        self._edit_session(edits.put_pair(self.state.session, replace(line, angle=float(self.angle_box.value()))), "Change an angle")

    def _accept(self, indices, text: str) -> None:
        s = self.state
        indices = sorted(set(indices))
        if not indices:
            return
        session = s.session
        lid = self._next_id()
        for k in indices:
            sug = s.suggestions[k]
            session = edits.add_pair(session, LinePair(sug.segment, kind=sug.kind, id=lid))
            lid += 1
        left = [x for k, x in enumerate(s.suggestions) if k not in indices]
        self.selected = None
        self.commit(s, PerspectiveState(session, tuple(left)), text)

    def accept_selected(self) -> None:
        if self.selected and self.selected[0] == "suggestion":
            self._accept([self.selected[1]], "Accept a suggestion")

    def reject_selected(self) -> None:
        if self.selected and self.selected[0] == "suggestion":
            k = self.selected[1]
            s = self.state
            self.selected = None
            self.commit(s, PerspectiveState(s.session, s.suggestions[:k] + s.suggestions[k + 1:]), "Reject a suggestion")

    def accept_all(self) -> None:
        self._accept(range(len(self.state.suggestions)), "Accept all suggestions")

    def reject_all(self) -> None:
        s = self.state
        if self._drop_detection():
            self.statusBar().showMessage("No suggestions will be offered; Suggest Segments (Ctrl+Shift+G) looks "
                                         "for them again.", 8000)
        if s.suggestions:
            self.selected = None
            self.commit(s, PerspectiveState(s.session, ()), "Reject all suggestions")

    def _propose(self) -> list[Suggestion]:
        return propose(self.display)

    def suggest(self, replace_pending: bool = True, background: bool = False) -> None:
        """Detect segments and offer them as suggestions (not yet constraints)."""
        if self.display is None:
            return
        self._drop_detection()
        if background:
            display = self.display
            job = Job(lambda progress, cancelled: propose(display), "detect")
            self.detection = job
            self._start_job(job)
            return
        self._set_suggestions(self._propose(), undoable=True)

    def _drop_detection(self) -> bool:
        """Forget the running opening detection (it is cancelled; were its result already on its
        way, :meth:`detection_landed` drops it); whether there was one."""
        job, self.detection = self.detection, None
        if job is None:
            return False
        job.cancel()
        return True

    def detection_landed(self, job: Job, found) -> None:
        """The opening detection's segments (GUI thread): offered if it is still the one wanted."""
        if job is not self.detection:
            return  # superseded: the person rejected them or asked again meanwhile
        self.detection = None
        if not self.state.suggestions:
            self._set_suggestions(found, undoable=False)

    def _set_suggestions(self, found, undoable: bool) -> None:
        taken = {(tuple(map(tuple, p.moving)), p.kind) for p in self.state.session.line_pairs}
        fresh = tuple(s for s in found if (tuple(map(tuple, s.segment)), s.kind) not in taken)
        if undoable:
            self.commit(self.state, PerspectiveState(self.state.session, fresh), "Suggest segments")
        else:  # the first detection on opening is not an edit of the user's
            self.state = PerspectiveState(self.state.session, fresh)
            self._refresh()

    def quick(self, action: str) -> None:
        """A quick action: the suggestions of its kinds become constraints, in one undo step."""
        kinds = P.QUICK_ACTIONS[action]
        if not any(s.kind in kinds for s in self.state.suggestions):
            if self.display is None:
                return
            self._set_suggestions(self._propose(), undoable=False)  # not detected yet, or all decided
        chosen = [k for k, s in enumerate(self.state.suggestions) if s.kind in kinds]
        if not chosen:
            self.statusBar().showMessage("No long straight edges of that kind were found: draw them (V, H).", 8000)
            return
        label = {"verticals": "Make verticals vertical", "horizontals": "Level horizontals", "both": "Straighten both"}
        self._accept(chosen, label[action])

    def _method_chosen(self, index: int) -> None:
        key = METHODS[self.method_box.itemText(index)]
        if key == "homography":
            self.method = "homography"
            self._refresh()
            return
        self.method = "grid"
        s = self.state.session
        if s.method.name != key:
            m = Method.from_preset(key, cells=s.method.cells, samples_per_cell=s.method.samples_per_cell,
                                   border=s.method.border)
            self._edit_session(replace(s, method=m), f"Use {key.upper()}")
        else:
            self._refresh()

    def _framing_chosen(self, *args) -> None:
        mode = self.framing_box.currentData()
        framing = Framing(mode, bool(self.aspect_box.isChecked()) and mode == "crop")
        s = self.state.session
        if framing != s.framing:
            self._edit_session(replace(s, framing=framing), "Change the framing")
