"""Plain-Python change notification (no Qt), in the spirit of napari's EventEmitter.

>>> class Box:
...     def __init__(self):
...         self.events = EmitterGroup("value")
>>> box = Box()
>>> seen = []
>>> box.events.value.connect(seen.append)
>>> box.events.value.emit(3)
>>> seen
[3]
"""
from __future__ import annotations

from collections.abc import Callable

__all__ = ["Emitter", "EmitterGroup"]


class Emitter:
    """One kind of event: callbacks connected to it are called, in order, by :meth:`emit`.

    Emission is re-entrancy safe: a callback may connect or disconnect others while it runs.
    Exceptions in a callback propagate to the emitter's caller (nothing is swallowed).
    """

    def __init__(self, name: str):
        self.name = name
        self._callbacks: list[Callable] = []
        self._blocked = 0

    def connect(self, callback: Callable) -> Callable:
        if callback not in self._callbacks:
            self._callbacks.append(callback)
        return callback

    def disconnect(self, callback: Callable | None = None) -> None:
        """Disconnect ``callback`` (or every callback when None); unknown callbacks are ignored."""
        if callback is None:
            self._callbacks.clear()
        elif callback in self._callbacks:
            self._callbacks.remove(callback)

    def emit(self, *args) -> None:
        if self._blocked:
            return
        for cb in list(self._callbacks):
            cb(*args)

    def __len__(self) -> int:
        return len(self._callbacks)


class EmitterGroup:
    """Named emitters as attributes: ``group.session.connect(cb)``."""

    def __init__(self, *names: str):
        self._names = names
        for n in names:
            setattr(self, n, Emitter(n))

    def disconnect_all(self) -> None:
        for n in self._names:
            getattr(self, n).disconnect()

    def __iter__(self):
        return (getattr(self, n) for n in self._names)
