"""Where the server's points are in the robot frame, and how fast their aim moves.

:class:`PointPositions` resolves every point from its local coordinates and the graph's
current transform of its frame (one graph lookup per frame, then one vectorised
transform), caches the result for the samples until a transform or the point set changes
(the graph's transform events count the changes), and gives the pan/tilt rates between
two views for policies that aim ahead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .store import PointStore

__all__ = ["PointPositions"]


class PointPositions:
    """The positions of ``store``'s points in frame ``robot`` of ``graph``.

    Subscribes to the graph's transform events on construction; :meth:`close` ends that.
    """

    def __init__(self, graph: Any, robot: str, store: PointStore):
        self.graph = graph
        self.robot = robot
        self.store = store
        # Robot-frame positions for the samples: recomputed when a transform or the point
        # set changes (static scenes then cost one fovea test per sample).
        self._xyz = np.zeros((0, 3))
        self._xyz_version = (-1, -1)
        self._graph_version = 0
        self._prev_aim: tuple | None = None        # (ids, pan, tilt, time) of the last view
        self._sub = graph.subscribe(self._on_graph_transform, kind="transform")

    def _on_graph_transform(self, event: Any) -> None:
        self._graph_version += 1

    @property
    def version(self) -> int:
        """Counts the graph's transform changes: equal between two calls, nothing moved."""
        return self._graph_version

    def resolve(self) -> tuple[np.ndarray, np.ndarray]:
        """Robot-frame xyz of every point (NaN rows where the frame does not resolve),
        and a mask of the rows whose frame resolved. Always recomputes: one graph lookup
        per frame, then one vectorised transform of every point by its frame's matrix."""
        store = self.store
        local = store.local
        frames = store.frames
        mats = np.empty((len(frames), 4, 4))
        found = np.ones(len(frames), dtype=bool)
        for k, frame in enumerate(frames):
            try:
                mats[k] = self.graph.transform(frame, self.robot)
            except (KeyError, ValueError):
                found[k] = False  # FrameError / UnknownFrame: reported as unreachable
                mats[k] = np.nan
        fi = store.frame_index
        m = mats[fi]
        xyz = np.einsum("nij,nj->ni", m[:, :3, :3], local) + m[:, :3, 3]
        ok = found[fi]
        self._xyz = xyz
        self._xyz_version = (store.version, self._graph_version)
        return xyz, ok

    def positions(self) -> np.ndarray:
        """Robot-frame xyz of every point, cached until a transform or the set changes."""
        if self._xyz_version != (self.store.version, self._graph_version):
            self.resolve()
        return self._xyz

    def rates(self, now: float, pan: np.ndarray, tilt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pan/tilt rates of the points (rad/s) from the previous view: how fast each
        target pose moves, for policies that aim ahead. Zero when unknown."""
        ids = self.store.ids
        prev = self._prev_aim
        self._prev_aim = (ids, pan, tilt, now)
        zero = np.zeros(len(ids))
        if prev is None or not now > prev[3]:
            return zero, zero.copy()
        pids, ppan, ptilt, pt = prev
        if pids is ids:
            dp, dt = pan - ppan, tilt - ptilt
        else:
            index = {pid: i for i, pid in enumerate(pids)}
            rows = np.array([index.get(pid, -1) for pid in ids], dtype=np.intp)
            known = rows >= 0
            dp, dt = np.full(len(ids), np.nan), np.full(len(ids), np.nan)
            dp[known] = pan[known] - ppan[rows[known]]
            dt[known] = tilt[known] - ptilt[rows[known]]
        scale = 1.0 / (now - pt)
        return (np.nan_to_num(dp * scale, nan=0.0), np.nan_to_num(dt * scale, nan=0.0))

    def close(self) -> None:
        """Unsubscribe from the graph's transform events."""
        self._sub.unsubscribe()
