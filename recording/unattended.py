"""How long each point has gone unattended, sample by sample, for colouring and timelines.

A point's unattended time is the time since it was last seen in the fovea, or since it
first appeared if it never was; 0 while it is in the fovea. The producer says which points
are in the fovea at each sample (the head model decides); this keeps only the last time
each was seen. It is the reading of the metric of :mod:`attention.metrics` at sample
resolution, for display: the run's numbers come from the metrics themselves.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["UnattendedClock"]


class UnattendedClock:
    def __init__(self) -> None:
        self._since: dict[str, float] = {}

    def update(self, t: float, ids: Sequence[str], in_fovea: np.ndarray) -> np.ndarray:
        """Unattended seconds of ``ids`` at ``t`` (``in_fovea`` per id); forgets points
        that are no longer among ``ids``."""
        since = self._since
        out = np.empty(len(ids))
        for i, pid in enumerate(ids):
            if in_fovea[i]:
                since[pid] = t
                out[i] = 0.0
            else:
                out[i] = t - since.setdefault(pid, t)
        if len(since) > len(ids):
            keep = set(ids)
            for pid in [p for p in since if p not in keep]:
                del since[pid]
        return out
