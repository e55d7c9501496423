"""Other ways to count a run's attention than the server's credits, from the same samples.

:class:`FoveaLog` is a server listener that follows every point in and out of one camera
area (the fovea of the head file, or any other fraction of the image) and keeps each
interval a point spent outside it that ended with its coming back. It answers the two
readings of the paper's Table 1 that its text leaves open: an attend event as a point
*entering* the fovea (the text: "the robot deals with a point of attention when it is in
the fovea"), and the published code's own log - a line "Time since fovea" each time a
point comes back into the *whole image* after more than 1 s out of it - as the source of
its unattended times. :class:`CreditLog` keeps the time between a point's consecutive
credits (from its arrival to its first): the wait of Table 1 read as "time to deal with an
attention point" again. Samples hold until the next, as in :mod:`attention.metrics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from ..kinematics import HeadModel
from ..metrics import summarize
from ..server.listeners import ServerListener

__all__ = ["CreditLog", "FoveaLog", "count_listeners", "counts"]


class FoveaLog(ServerListener):
    """Entries of points into ``head``'s fovea, and the intervals out of it they ended."""

    def __init__(self, head: HeadModel):
        self.head = head
        self._out: dict[str, float] = {}         # id -> since when it is out
        self._live: set[str] = set()
        self._ids: Sequence[str] | None = None   # the ids of the last sample
        self._inside = np.zeros(0, dtype=bool)
        self.intervals: list[float] = []          # closed by an entry, in order

    def on_points_added(self, ids: Sequence[str], t: float) -> None:
        for pid in ids:
            if pid not in self._live:
                self._live.add(pid)
                self._out[pid] = t
        self._ids = None

    def on_points_removed(self, ids: Sequence[str], t: float) -> None:
        for pid in ids:
            self._live.discard(pid)
            self._out.pop(pid, None)
        self._ids = None

    def on_sample(self, t: float, state: Any, ids: Sequence[str], xyz: np.ndarray) -> None:
        if not len(ids):
            return
        inside = self.head.in_fovea(state.pan.position, state.tilt.position, xyz)
        if ids is not self._ids or len(self._inside) != len(ids):
            # The set changed: the previous state of these ids from the bookkeeping.
            self._ids = ids
            self._inside = np.array([pid in self._live and pid not in self._out
                                     for pid in ids], dtype=bool)
        for i in np.flatnonzero(inside != self._inside).tolist():
            pid = ids[i]
            if pid not in self._live:
                continue
            if inside[i]:
                since = self._out.pop(pid)
                if t > since:
                    self.intervals.append(t - since)
            else:
                self._out[pid] = t
        self._inside = inside

    def entries(self, longer_than: float = 0.0) -> int:
        """Comebacks after more than ``longer_than`` s out (0: every entry)."""
        return sum(1 for d in self.intervals if d > longer_than)

    def stats(self, longer_than: float = 0.0) -> dict[str, float]:
        """max/mean/median/count of the closed intervals longer than ``longer_than``."""
        return summarize([d for d in self.intervals if d > longer_than])


class CreditLog(ServerListener):
    """The gaps between consecutive credits of each point (arrival to first credit too)."""

    def __init__(self) -> None:
        self._last: dict[str, float] = {}
        self.gaps: list[float] = []

    def on_points_added(self, ids: Sequence[str], t: float) -> None:
        for pid in ids:
            self._last.setdefault(pid, t)

    def on_points_removed(self, ids: Sequence[str], t: float) -> None:
        for pid in ids:
            self._last.pop(pid, None)

    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None:
        for pid in ids:
            last = self._last.get(pid)
            if last is not None:
                self.gaps.append(t - last)
                self._last[pid] = t


def count_listeners(config: Any) -> dict[str, Any]:
    """The logs a trial keeps: ``fovea`` (the head file's fovea), ``image`` (the whole
    image, as the published code tested "in fovea") and ``credits``."""
    head = HeadModel.from_config(config)
    return {"fovea": FoveaLog(head), "image": FoveaLog(replace(head, fovea=1.0)),
            "credits": CreditLog()}


def counts(logs: dict[str, Any], code_threshold_s: float = 1.0) -> dict[str, Any]:
    """The run record's ``counts``: fovea entries, the code's log (image comebacks after
    more than ``code_threshold_s``, with the unattended times it would print) and the
    gaps between credits."""
    return {"fovea_entries": logs["fovea"].entries(),
            "code_log_entries": logs["image"].entries(code_threshold_s),
            "code_log_unattended_s": logs["image"].stats(code_threshold_s),
            "credit_gap_s": summarize(logs["credits"].gaps)}
