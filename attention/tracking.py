"""How closely the camera holds moving targets during the dwells: the tracking error.

:class:`TrackingError` is fed the server's dwells (their targets, start and end) and the
measured samples, and gives ``tracking_error_rad``: the angle between the camera's optical
axis and each target that moves, over the dwell time - ``mean`` (weighted by time, each
sample holding until the next, as every metric here) and ``max`` - or ``None`` when no
dwell was on a moving target. A target moves at a sample when its robot-frame position
changed since the previous one at no more than :data:`JUMP_SPEED`; a frame set elsewhere
at once (an object appearing) is a jump, not motion, and a static scene has no error.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .kinematics import HeadModel

__all__ = ["TrackingError", "JUMP_SPEED"]

#: m/s: a point that moved faster between two samples was set there, it did not move.
JUMP_SPEED = 5.0


class TrackingError:
    """The tracking error of the dwells on moving targets (see the module docstring)."""

    def __init__(self, head: HeadModel):
        self.head = head
        self._targets: set[str] | None = None     # the dwell under way, if any
        # The latest two samples, by reference: (t, ids, xyz); pose of the latest.
        self._last: tuple[float, Sequence[str], Any] | None = None
        self._prev: tuple[float, Sequence[str], Any] | None = None
        self._pose: tuple[float, float] | None = None
        self._index: tuple[Sequence[str] | None, dict[str, int]] = (None, {})
        self._index_prev: tuple[Sequence[str] | None, dict[str, int]] = (None, {})
        self._held: np.ndarray = np.zeros(0)      # errors of the latest sample in the dwell
        self._t_held = 0.0
        self._sum = 0.0                           # sum of error x seconds
        self._time = 0.0                          # target-seconds
        self._max: float | None = None

    def _errors(self, pan: float, tilt: float, xyz: np.ndarray) -> np.ndarray:
        if not len(xyz):
            return np.zeros(0)
        v = xyz - self.head.camera_position(pan, tilt)
        axis = self.head.optical_axis(pan, tilt)
        cos = (v @ axis) / np.linalg.norm(v, axis=1)
        return np.arccos(np.clip(cos, -1.0, 1.0))

    def _close_hold(self, t: float) -> None:
        dt = t - self._t_held
        if dt > 0 and len(self._held):
            self._sum += float(self._held.sum()) * dt
            self._time += len(self._held) * dt
        self._t_held = t

    @staticmethod
    def _rows(cache: tuple[Sequence[str] | None, dict[str, int]], ids: Sequence[str]
              ) -> tuple[tuple[Sequence[str] | None, dict[str, int]], dict[str, int]]:
        if cache[0] is not ids:
            cache = (ids, {pid: i for i, pid in enumerate(ids)})
        return cache, cache[1]

    def _moving_targets(self) -> np.ndarray:
        """Positions at the latest sample of the dwell's targets that moved since the one
        before (no faster than :data:`JUMP_SPEED`)."""
        last, prev = self._last, self._prev
        if self._targets is None or last is None or prev is None or not last[0] > prev[0]:
            return np.zeros((0, 3))
        self._index, now = self._rows(self._index, last[1])
        self._index_prev, before = self._rows(self._index_prev, prev[1])
        reach = JUMP_SPEED * (last[0] - prev[0])
        out = []
        for pid in self._targets:
            i, j = now.get(pid), before.get(pid)
            if i is None or j is None:
                continue
            p, q = np.asarray(last[2][i], dtype=float), np.asarray(prev[2][j], dtype=float)
            if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
                continue
            if 0.0 < float(np.linalg.norm(p - q)) <= reach:
                out.append(p)
        return np.array(out).reshape(-1, 3)

    def _hold(self, t: float) -> None:
        """The latest sample's errors on the dwell's moving targets hold from ``t``."""
        self._t_held = t
        if self._targets is None or self._pose is None:
            self._held = np.zeros(0)
            return
        self._held = self._errors(*self._pose, self._moving_targets())
        if len(self._held):
            top = float(self._held.max())
            self._max = top if self._max is None else max(self._max, top)

    def dwell(self, targets: Sequence[str], t: float) -> None:
        """A dwell on ``targets`` starts at ``t``."""
        self._targets = set(targets)
        self._hold(t)

    def dwell_end(self, t: float) -> None:
        self._close_hold(t)
        self._targets = None
        self._held = np.zeros(0)

    def sample(self, t: float, pan: float, tilt: float, ids: Sequence[str], xyz: Any) -> None:
        """A measured pose at ``t`` with the points' robot-frame positions (kept by
        reference: the caller must not change ``xyz`` in place)."""
        if self._targets is not None:
            self._close_hold(t)
        if self._last is None or t > self._last[0]:
            self._prev = self._last
        self._last = (t, ids, xyz)
        self._pose = (pan, tilt)
        if self._targets is not None:
            self._hold(t)

    def report(self, t_end: float) -> dict[str, float] | None:
        """``{"mean", "max"}`` in rad so far (an open dwell counted up to ``t_end``), or
        ``None`` when no dwell was on a moving target."""
        total, time = self._sum, self._time
        dt = t_end - self._t_held
        if self._targets is not None and dt > 0 and len(self._held):
            total += float(self._held.sum()) * dt
            time += len(self._held) * dt
        if self._max is None:
            return None
        return {"mean": total / time if time > 0 else self._max, "max": self._max}
