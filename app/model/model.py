"""The Qt-free session model: one current Session value, its photos, selection and latest warp.

Widgets subscribe to ``model.events.<name>`` and draw what the model holds; they keep no copy.
Every change of the session goes through :meth:`SessionModel.set_session` (the undo commands
call it), which announces it with a *phase*: ``"changing"`` while a drag is in progress and
``"changed"`` when an edit is complete.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .events import EmitterGroup

__all__ = ["Selection", "LoadedPhoto", "SessionModel", "ViewOptions", "COMPARISON_MODES", "same_content"]

# "normalised" (luminance-normalised difference) and "edges" stay readable between a black-and-white
# vintage print and a colour modern photo, where a plain difference shows mostly the tone gap
COMPARISON_MODES = ("blend", "swipe", "difference", "flicker", "checker", "normalised", "edges")


@dataclass(frozen=True)
class Selection:
    """What is selected: a pair, on which side, and which part (endpoint index or None for all)."""

    pair_id: Any
    side: str = "moving"
    part: int | None = None


@dataclass(frozen=True, eq=False)
class LoadedPhoto:
    """A photo read from disk plus the 8-bit RGB copy the screen shows.

    Attributes
    ----------
    path : the file it was read from.
    photo : the core's Photo (``.pixels`` at full depth, ``.icc_profile``, ``.exif``).
    display : ndarray of shape (h, w, 3), uint8, read-only.
    bgra : ndarray of shape (h', w', 4), uint8, read-only, or None: the display copy as B, G, R, 255,
        shrunk by ``bgra_factor`` for a large photo.  Rendered through a warp it is directly a
        premultiplied overlay (the render leaves 0 where nothing maps, alpha included), which
        saves a conversion per live update; the smaller copy keeps the live render's reads
        local and free of aliasing.
    bgra_factor : ``w' / w`` (1.0: full size).
    """

    path: str
    photo: Any
    display: np.ndarray
    bgra: np.ndarray | None = None
    bgra_factor: float = 1.0

    @property
    def width(self) -> int:
        return int(self.display.shape[1])

    @property
    def height(self) -> int:
        return int(self.display.shape[0])


def same_content(a, b) -> bool:
    """True when two sessions differ at most in their ``view`` (zoom, scroll: not user work)."""
    if a is None or b is None:
        return a is b
    return replace(a, view={}) == replace(b, view={})


class SessionModel:
    """Holds the current session value and announces every change.

    Events
    ------
    session(session, phase) : a new session value; phase is "changing" or "changed".
    selection(selection) : the selection changed (None for nothing).
    path(path) : the file the session is saved to changed.
    photos(side) : the photo of side "reference" or "moving" was (re)loaded.
    result(result) : a new solve result arrived (see :class:`app.model.solving.SolveResult`); the last
        successful one stays in ``good_result``.
    dirty(bool) : the unsaved-changes state flipped.
    """

    def __init__(self):
        self.events = EmitterGroup("session", "selection", "path", "photos", "result", "dirty", "agreement")
        #: {pair id: asapcore.rendering.agreement.Agreement} of the latest settled solve
        self.agreement: dict = {}
        self.session = None
        self.path: str | None = None
        self.selection: Selection | None = None
        self.photos: dict[str, LoadedPhoto | None] = {"reference": None, "moving": None}
        self.result = None
        self.good_result = None
        self.phase = "changed"
        self._saved = None
        self._dirty = False

    # --- the session value -----------------------------------------------------------------
    def open(self, session, path: str | None = None, saved: bool | None = None) -> None:
        """Start working on ``session`` (read from ``path``, or new when None).

        ``saved`` says whether it counts as saved work (default: when it came from a file); a
        template opened without a path (the demo) is saved=True: nothing to lose yet.
        """
        self.session = session
        self._saved = session if (saved if saved is not None else path is not None) else None
        self.selection = None
        self.result = None
        self.good_result = None
        self.agreement = {}
        self.phase = "changed"
        self.path = path
        self.events.path.emit(path)
        self.events.selection.emit(None)
        self.events.session.emit(session, "changed")
        self._update_dirty()

    def set_session(self, session, phase: str = "changed") -> None:
        if phase not in ("changing", "changed"):
            raise ValueError(f"phase must be 'changing' or 'changed', not {phase!r}")
        self.session = session
        self.phase = phase
        if self.selection is not None:
            from .edits import find_pair

            if session is None or find_pair(session, self.selection.pair_id) is None:
                self.selection = None
                self.events.selection.emit(None)
        self.events.session.emit(session, phase)
        self._update_dirty()

    def close(self) -> None:
        self.session = None
        self._saved = None
        self.path = None
        self.selection = None
        self.result = None
        self.good_result = None
        self.agreement = {}
        self.photos = {"reference": None, "moving": None}
        self.events.path.emit(None)
        self.events.selection.emit(None)
        self.events.session.emit(None, "changed")
        self._update_dirty()

    def mark_saved(self, path: str) -> None:
        self._saved = self.session
        if path != self.path:
            self.path = path
            self.events.path.emit(path)
        self._update_dirty()

    @property
    def dirty(self) -> bool:
        """True when the session holds work that is not in its file."""
        return self.session is not None and not same_content(self.session, self._saved)

    def _update_dirty(self) -> None:
        d = self.dirty
        if d != self._dirty:
            self._dirty = d
            self.events.dirty.emit(d)

    # --- selection, photos, results --------------------------------------------------------
    def select(self, selection: Selection | None) -> None:
        if selection != self.selection:
            self.selection = selection
            self.events.selection.emit(selection)

    def set_photo(self, side: str, photo: LoadedPhoto | None) -> None:
        self.photos[side] = photo
        self.events.photos.emit(side)

    @property
    def ready(self) -> bool:
        """A session is open and both of its photos are loaded."""
        return self.session is not None and all(self.photos.values())

    @property
    def solvable(self) -> bool:
        """Ready, and the photos loaded are the ones the session names.

        A replaced photo (a relink, a drop, their undo) changes the session's path at once, while the
        new file is still being read; until it arrives the old photo stays on screen (the model is
        ready: the pairs can be seen and edited) but must not be solved or exported with the new
        session."""
        s = self.session
        if s is None or not self.ready:
            return False
        named = {"reference": s.reference_path, "moving": s.moving_path}
        return all(os.path.abspath(p.path) == os.path.abspath(str(named[side]))
                   for side, p in self.photos.items() if p is not None)

    def set_result(self, result) -> None:
        """Show ``result``; a failed one (``result.error``) keeps the last good warp on screen."""
        self.result = result
        if result is not None and result.warp is not None:
            self.good_result = result
        self.events.result.emit(result)

    def set_agreement(self, values: dict) -> None:
        """The image-agreement figures of the pairs (see :mod:`asapcore.rendering.agreement`)."""
        self.agreement = dict(values)
        self.events.agreement.emit(self.agreement)

    @property
    def warp(self):
        """The latest successfully solved warp, or None."""
        return None if self.good_result is None else self.good_result.warp


class ViewOptions:
    """How things are shown (not user work): comparison mode, toggles, tools.  Evented.

    ``options.events.changed(name, value)`` fires on every assignment that changes a value.
    """

    DEFAULTS = {
        "mode": "blend",  # one of COMPARISON_MODES
        "opacity": 0.5,  # overlay opacity in blend mode
        "swipe": 0.5,  # divider position, fraction of the reference width
        "flicker_hz": 2.0,
        "checker_px": 64,  # checker square side, reference pixels
        "show_mesh": False,
        "show_residuals": False,
        "show_overlay": True,
        "linked": False,
        "snap": True,  # snap endpoints to nearby endpoints
        "loupe": True,
        "tool": "line",  # "line" or "point": what a drag on empty canvas creates
        "new_kind": "flexible",
    }

    def __init__(self, **values):
        object.__setattr__(self, "events", EmitterGroup("changed"))
        object.__setattr__(self, "_values", dict(self.DEFAULTS))
        for k, v in values.items():
            setattr(self, k, v)

    def __getattr__(self, name):
        try:
            return self._values[name]
        except KeyError:
            raise AttributeError(name) from None

    def __setattr__(self, name, value):
        if name not in self.DEFAULTS:
            raise AttributeError(f"ViewOptions has no option {name!r}")
        if name == "mode" and value not in COMPARISON_MODES:
            raise ValueError(f"unknown comparison mode {value!r}")
        default = self.DEFAULTS[name]
        if isinstance(default, bool):
            value = bool(value)
        elif isinstance(default, float):
            value = float(value)
        elif isinstance(default, int):
            value = int(value)
        if self._values[name] != value:
            self._values[name] = value
            self.events.changed.emit(name, value)

    def as_dict(self) -> dict:
        return dict(self._values)
