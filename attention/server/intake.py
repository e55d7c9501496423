"""How point changes reach the attention server: at once on its thread, queued from others.

:class:`PointIntake` is the server's :class:`attention.points.PointSink` face. Clients call
it from whichever thread delivers their graph events; a change made on the server's own
thread applies at once, one from any other thread waits in the inbox until the server
drains it at its next tick. So the store, the reach and the listeners are only ever
touched by one thread. It also gathers the ids that came and went for the policy's next
``points_changed``.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

from ..points import AttentionPoint
from .reach import Reach
from .store import PointStore

__all__ = ["PointIntake"]


class PointIntake:
    """Point changes for ``store``; ``emit(name, *args)`` reaches the listeners."""

    def __init__(self, store: PointStore, reach: Reach, clock: Any,
                 emit: Callable[..., None]):
        self.store = store
        self.reach = reach
        self.clock = clock
        self._emit = emit
        self._owner = threading.get_ident()
        self._inbox: deque[tuple[str, Any]] = deque()
        self._added: list[str] = []
        self._removed: list[str] = []

    def claim(self) -> None:
        """The calling thread becomes the server's thread."""
        self._owner = threading.get_ident()

    def add_points(self, points: Sequence[AttentionPoint]) -> None:
        """Add (or replace) points. From another thread: queued for the next tick."""
        if threading.get_ident() != self._owner:
            self._inbox.append(("add", list(points)))
            return
        new, _ = self.store.add(points, self.reach.join_epoch(), self.clock.now())
        if new:
            self._added.extend(new)
            self._emit("on_points_added", new, self.clock.now())

    def remove_points(self, type: str, instance: str | None = None) -> list[str]:
        """Remove a type's (or one instance's) points; returns their ids. From another
        thread: queued for the next tick (returns ``[]``)."""
        if threading.get_ident() != self._owner:
            self._inbox.append(("remove", (type, instance)))
            return []
        gone = self.store.remove(type, instance)
        self.reach.forget(gone)
        if gone:
            self._removed.extend(gone)
            self._emit("on_points_removed", gone, self.clock.now())
        return gone

    def drain(self) -> None:
        """Apply the queued changes (on the server's thread)."""
        inbox = self._inbox
        while inbox:
            op, arg = inbox.popleft()
            if op == "add":
                self.add_points(arg)
            else:
                self.remove_points(*arg)

    def take_changes(self) -> tuple[list[str], list[str]] | None:
        """(added, removed) since the last call, or ``None`` if nothing changed."""
        if not (self._added or self._removed):
            return None
        changes = self._added, self._removed
        self._added, self._removed = [], []
        return changes
