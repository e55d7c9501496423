"""The hybrid logical clock that stamps every write of a replica.

A stamp is ``(wall_ns, counter, replica_id)``. Stamps of one replica strictly increase,
and a replica that has observed a stamp only makes larger ones afterwards, so "after"
in causality is "after" in stamp order; concurrent writes are ordered by wall time,
then counter, then replica id, the same way everywhere. Stamps are unique.
"""

from __future__ import annotations

import time
from collections.abc import Callable

__all__ = ["Stamp", "HLC"]

Stamp = tuple  # (wall_ns: int, counter: int, replica_id: str)


class HLC:
    """Hybrid logical clock of one replica. ``wall`` returns nanoseconds (injectable)."""

    def __init__(self, replica_id: str, wall: Callable[[], int] | None = None):
        self.replica_id = replica_id
        self._wall = wall or time.time_ns
        self._l = 0
        self._c = 0

    def now(self) -> Stamp:
        """A stamp larger than every stamp made or observed here before."""
        pt = self._wall()
        if pt > self._l:
            self._l, self._c = pt, 0
        else:
            self._c += 1
        return (self._l, self._c, self.replica_id)

    def observe(self, stamp: Stamp) -> None:
        """Account for a stamp seen in a remote delta."""
        if stamp[0] > self._l or (stamp[0] == self._l and stamp[1] > self._c):
            self._l, self._c = stamp[0], stamp[1]
