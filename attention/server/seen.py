"""The points seen in the fovea during a fixation, for a decision that credits them.

:class:`FoveaSeen` collects, from when a fixation asks (the start of its dwell, or of its
move for a sweep) to its end, every point the measured camera pose held in the fovea at
a reading: the server credits them with the fixation, once each, in store order.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..kinematics import HeadModel
from .positions import PointPositions
from .reader import HeadReader
from .store import PointStore

__all__ = ["FoveaSeen"]


class FoveaSeen:
    """The ids seen in the fovea of ``head``'s readings on ``reader`` since :meth:`begin`."""

    def __init__(self, store: PointStore, positions: PointPositions, reader: HeadReader,
                 head: HeadModel):
        self.store = store
        self.positions = positions
        self.reader = reader
        self.head = head
        self._seen: set[str] | None = None      # None: not collecting

    def begin(self) -> None:
        """Start collecting, with the latest reading."""
        self._seen = set()
        self.note()

    def note(self) -> None:
        """Add what the latest reading shows in the fovea (while collecting)."""
        ids = self.store.ids
        s: Any = self.reader.latest
        if ids and s is not None and self._seen is not None:
            seen = self.head.in_fovea(s.pan.position, s.tilt.position, self.positions.positions())
            self._seen.update(ids[i] for i in np.flatnonzero(seen))

    def end(self) -> set[str]:
        """Stop collecting; what was seen."""
        seen, self._seen = self._seen or set(), None
        return seen
