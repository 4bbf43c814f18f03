"""The asapcore entry points the app uses, gathered in one place (no Qt here).

``asapcore.render``, ``asapcore.photo_io`` and ``asapcore.session`` are being written at the same
time as the app.  Until each lands, the TEMPORARY stand-in from :mod:`app._core_shim` is used and
:data:`SHIMMED` names it, so the fallback is visible (the About box and the bench print it).
Only a *missing* module falls back; an import error inside an existing module propagates.
"""
from __future__ import annotations

import importlib
import logging

_log = logging.getLogger(__name__)

#: names of the asapcore modules replaced by the temporary shim in this process
SHIMMED: list[str] = []


def _module(name: str):
    try:
        return importlib.import_module(f"asapcore.{name}")
    except ModuleNotFoundError as exc:
        if exc.name != f"asapcore.{name}":
            raise
        from . import _core_shim

        SHIMMED.append(name)
        _log.info("asapcore.%s is not there yet: using the temporary shim in app/_core_shim.py", name)
        return _core_shim


render_module = _module("render")
photo_io = _module("photo_io")
session_module = _module("session")

render = render_module.render
RenderCancelled = getattr(render_module, "RenderCancelled", None)
read_image = photo_io.read_image
write_image = photo_io.write_image
image_size = photo_io.image_size
PhotoError = photo_io.PhotoError

Session = session_module.Session
Method = session_module.Method
SessionError = session_module.SessionError
load_session = session_module.load
save_session = session_module.save

try:  # optional module; app.composites uses it when present
    composite_module = importlib.import_module("asapcore.composite")
except ModuleNotFoundError as exc:
    if exc.name != "asapcore.composite":
        raise
    composite_module = None
