"""Region half-extents of the points for one update of the coverage planner.

:class:`ExtentCache` gives each point the half-extents of the poses whose fovea holds it:
the caller's, else the fovea model's, else probed from the black-box ``covers``. Probing
is the expensive case, so a point is probed again only when it is new or moved by more
than ``pose_tol`` since its last probe.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .fovea import probe_extents

__all__ = ["ExtentCache"]


class ExtentCache:
    """The probed extents of the points of the latest update, by id."""

    def __init__(self, pose_tol: float = 1e-9):
        self.pose_tol = pose_tol
        self._probed: dict[str, tuple[np.ndarray, np.ndarray]] = {}   # id -> (target, extent)

    def extents(self, ids: Sequence[str], targets: np.ndarray, covers: Any, extents: Any,
                fovea: Any) -> np.ndarray:
        """(n, 2) half-extents for the points ``ids`` at ``targets``."""
        if extents is not None:
            e = np.array(extents, dtype=float).reshape(-1, 2)
            if len(e) != len(ids):
                raise ValueError("extents must have one row per point")
            return e
        if fovea is not None and hasattr(fovea, "half_extents"):
            return np.asarray(fovea.half_extents(targets), dtype=float)
        out = np.zeros((len(ids), 2))
        known = [i for i, pid in enumerate(ids) if pid in self._probed]
        todo = [i for i, pid in enumerate(ids) if pid not in self._probed]
        if known:
            old = np.array([self._probed[ids[i]][0] for i in known])
            ext = np.array([self._probed[ids[i]][1] for i in known])
            same = np.abs(old - targets[known]).max(axis=1) <= self.pose_tol
            rows = np.asarray(known)
            out[rows[same]] = ext[same]
            todo += rows[~same].tolist()
        if todo:
            out[todo] = probe_extents(covers, targets, idx=todo)
            for i in todo:
                self._probed[ids[i]] = (targets[i].copy(), out[i].copy())
        self._probed = {pid: self._probed[pid] for pid in ids}
        return out
