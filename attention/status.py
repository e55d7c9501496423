"""The live status of an attention system, and the listener that keeps it.

:class:`SystemStatus` is the snapshot ``AttentionSystem.status()`` returns from any thread;
:class:`StatusRecorder` feeds the run's metrics and remembers what the status shows. The
rule: the metrics are written on the loop's thread and read from others, so every write
and every read of them holds the system's status lock.
"""

from __future__ import annotations

import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .metrics import Metrics
from .policies import Decision
from .server import ServerListener
from .summary import MetricsRecorder

__all__ = ["StatusRecorder", "SystemStatus"]


@dataclass(frozen=True)
class SystemStatus:
    """A snapshot of a running (or finished) system; times in seconds, angles in rad."""

    running: bool
    time_s: float = 0.0                       # since start
    target: tuple[str, ...] = ()              # the points of the current fixation
    target_pose: tuple[float, float] | None = None
    head: tuple[float, float] | None = None   # measured pan, tilt of the latest read
    points: int = 0                           # points held now
    attended: int = 0                         # attend events so far
    max_unattended_s: float = 0.0             # longest unattended interval so far
    cycles: int = 0
    alerts: tuple[dict, ...] = ()
    counters: dict[str, Any] = field(default_factory=dict)
    error: str | None = None


class StatusRecorder(ServerListener):
    """Feeds ``metrics`` under ``lock`` and remembers the target, the head's pose and the
    alerts (their times from :attr:`t0`, the run's start)."""

    def __init__(self, metrics: Metrics, lock: threading.Lock):
        self.inner = MetricsRecorder(metrics)
        self.lock = lock
        self.target: tuple[str, ...] = ()
        self.pose: tuple[float, float] | None = None
        self.head: tuple[float, float] | None = None
        self.alerts: list[dict] = []
        self.t0 = 0.0

    def on_points_added(self, ids: Sequence[str], t: float) -> None:
        with self.lock:
            self.inner.on_points_added(ids, t)

    def on_points_removed(self, ids: Sequence[str], t: float) -> None:
        with self.lock:
            self.inner.on_points_removed(ids, t)

    def on_sample(self, t: float, state: Any, ids: Sequence[str], xyz: np.ndarray) -> None:
        with self.lock:
            self.inner.on_sample(t, state, ids, xyz)
            self.head = (state.pan.position, state.tilt.position)

    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None:
        with self.lock:
            self.inner.on_attend(ids, t, how)

    def on_unreachable(self, pid: str, reason: str, t: float) -> None:
        with self.lock:
            self.inner.on_unreachable(pid, reason, t)

    def on_reachable(self, pid: str, t: float) -> None:
        with self.lock:
            self.inner.on_reachable(pid, t)

    def on_watchdog(self, goal: tuple[float, float], state: Any, t: float) -> None:
        with self.lock:
            self.inner.on_watchdog(goal, state, t)

    def on_fixation(self, decision: Decision, t: float) -> None:
        self.target = tuple(decision.targets)
        if decision.pan is not None and decision.tilt is not None:
            self.pose = (decision.pan, decision.tilt)

    def on_fault(self, kind: str, info: dict, t: float) -> None:
        if kind in ("alert", "voltage"):   # a voltage out of range: action "warn"
            self.alerts.append({**info, "time": info["time"] - self.t0})
