"""A view's connections to the model's events, made together and undone together.

Each view subscribed in its constructor and listed the same events again to unsubscribe on
close; the two lists could drift (an event left connected keeps a closed view alive and
painting).  Here they are one list.
"""
from __future__ import annotations

from collections.abc import Callable

from ..model.events import Emitter

__all__ = ["Subscriptions"]


class Subscriptions:
    """Connect each ``(emitter, callback)`` pair now; :meth:`disconnect` undoes all of them."""

    def __init__(self, *pairs: tuple[Emitter, Callable[..., object]]):
        self._pairs = pairs
        for emitter, callback in pairs:
            emitter.connect(callback)

    def disconnect(self) -> None:
        for emitter, callback in self._pairs:
            emitter.disconnect(callback)
        self._pairs = ()
