"""Which view option is saved where: one owner for each (issue 9), Qt-free.

- The session file's ``view`` owns how *this pair* is compared and where one looked: the
  comparison mode, its opacity, the swipe divider, the checker square size and each view's zoom
  and centre.  Opening a session sets them (defaults for what the file does not say), so one
  session's comparison never leaks into another.
- The application's settings (QSettings, ``prefs/NAME``) own the person's working habits, the same
  in every session: flicker rate, mesh and residual display, linked views, snapping, the loupe.

The comparison mode is called ``"checker"`` everywhere (the composite, the CLI, the GUI); the
GUI's former ``"checkerboard"`` still loads from old session files.
"""
from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from .model import ViewOptions

__all__ = ["SESSION_OPTIONS", "PREFERENCES", "MODE_ALIASES", "session_options", "session_view",
           "read_preferences", "write_preferences"]

#: kept in the session file's ``view``
SESSION_OPTIONS = ("mode", "opacity", "swipe", "checker_px")
#: kept in the application's settings; not "new_kind": a kind chosen for one photo's lines must
#: not silently carry into the next session
PREFERENCES = ("flicker_hz", "show_mesh", "show_residuals", "linked", "snap", "loupe")
#: names older files used
MODE_ALIASES = {"checkerboard": "checker"}


def _valid(name: str, value: Any) -> Any:
    """``value`` as option ``name`` takes it, or raise TypeError / ValueError."""
    default = ViewOptions.DEFAULTS[name]
    if isinstance(default, bool):
        value = value if isinstance(value, bool) else str(value).lower() in ("1", "true", "yes")
    elif name == "mode":
        value = MODE_ALIASES.get(str(value), str(value))
    else:
        kind: Any = type(default)
        value = kind(value)
    setattr(ViewOptions(), name, value)  # raises for a value the option refuses
    return value


def session_options(view: Mapping[str, Any]) -> dict:
    """The session-owned options a session file's ``view`` sets (defaults for what is missing or
    unusable)."""
    out = {}
    for name in SESSION_OPTIONS:
        out[name] = ViewOptions.DEFAULTS[name]
        if name in view:
            try:
                out[name] = _valid(name, view[name])
            except (TypeError, ValueError):
                pass
    return out


def session_view(options: ViewOptions, places: Mapping[str, tuple[float, tuple[float, float]]]) -> dict:
    """The ``view`` written into the session file: the session-owned options and, per side,
    ``{"zoom": z, "centre": [x, y]}`` from ``places`` (side -> (zoom, centre))."""
    out: dict[str, Any] = {name: getattr(options, name) for name in SESSION_OPTIONS}
    for side, (zoom, centre) in places.items():
        out[f"{side}_view"] = {"zoom": float(zoom), "centre": [float(centre[0]), float(centre[1])]}
    return out


def read_preferences(value: Callable[[str], Any]) -> dict:
    """The preferences found by ``value(key)`` (None when unset); unusable values are skipped."""
    out = {}
    for name in PREFERENCES:
        v = value(f"prefs/{name}")
        if v is None:
            continue
        try:
            out[name] = _valid(name, v)
        except (TypeError, ValueError):
            continue
    return out


def write_preferences(options: ViewOptions, set_value: Callable[[str, Any], None]) -> None:
    for name in PREFERENCES:
        set_value(f"prefs/{name}", getattr(options, name))
