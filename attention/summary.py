"""What a run of the attention loop reports: the listener that feeds the metrics, and the summary.

:class:`MetricsRecorder` forwards the server's hooks to :class:`attention.metrics.Metrics`;
:class:`RunResult` holds the numbers of one run and :meth:`RunResult.summary` is the
``neck simulate --json`` object, the same for a simulated trial and a real run (which adds
its fault counters through ``extra``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .metrics import Metrics, Report
from .server.listeners import ServerListener

__all__ = ["MetricsRecorder", "RunResult"]


class MetricsRecorder(ServerListener):
    """Forwards the server's hooks to a :class:`Metrics`."""

    def __init__(self, metrics: Metrics):
        self.metrics = metrics

    def on_points_added(self, ids: Sequence[str], t: float) -> None:
        self.metrics.add_points(ids, t)

    def on_points_removed(self, ids: Sequence[str], t: float) -> None:
        self.metrics.remove_points(ids, t)

    def on_sample(self, t: float, state: Any, ids: Sequence[str], xyz: np.ndarray) -> None:
        self.metrics.sample(t, state.pan.position, state.tilt.position, state.pan.velocity,
                            state.tilt.velocity, ids, xyz)

    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None:
        self.metrics.attend(ids, t)

    def on_unreachable(self, pid: str, reason: str, t: float) -> None:
        self.metrics.unreachable(pid, reason, t)

    def on_reachable(self, pid: str, t: float) -> None:
        self.metrics.reachable(pid, t)

    def on_watchdog(self, goal: tuple[float, float], state: Any, t: float) -> None:
        self.metrics.watchdog(t)

    def on_dwell(self, targets: Sequence[str], t: float) -> None:
        self.metrics.dwell(targets, t)

    def on_dwell_end(self, t: float, credited: bool) -> None:
        self.metrics.dwell_end(t)


@dataclass
class RunResult:
    """The numbers of one run, simulated or on a real head (:meth:`summary`)."""

    scenario: str
    policy: str
    duration_s: float
    report: Report
    wall_s: float
    cycles: int
    seed: int
    tick_s: float
    dwell_s: float
    moving: bool | None                # None: no scene to tell
    extra: dict[str, Any] = field(default_factory=dict)
    ignored: list[dict[str, str]] = field(default_factory=list)   # want_see giving no point
    # The run's start and end on its clock (not in the summary; a recording keeps them).
    t0: float | None = None
    t_end: float | None = None

    def summary(self) -> dict[str, Any]:
        """The ``neck simulate --json`` object."""
        r = self.report

        def stats(d: dict[str, float]) -> dict[str, float]:
            return {"max": d["max"], "mean": d["mean"], "median": d["median"]}

        out = {
            "scenario": self.scenario,
            "policy": self.policy,
            "duration_s": self.duration_s,
            "points": r.points,
            "attended": r.attended,
            "unattended_s": stats(r.unattended_s),
            "unattended_observed_s": stats(r.unattended_observed_s),
            "unattended_in_reach_max_s": r.in_reach_max_s,
            "epoch_times_s": r.epoch_times_s,
            "epoch_rotation_rad": [e["rotation"] for e in r.epochs],
            "fovea_fraction": r.fovea_fraction,
            "observed_fraction": r.observed_fraction,
            "rotation_rad": r.rotation_rad,
            "tracking_error_rad": (None if r.tracking_error_rad is None
                                   else dict(r.tracking_error_rad)),
            "unreachable": r.unreachable,
            "unreachable_reasons": r.unreachable_reasons,
            "ignored": [dict(e) for e in self.ignored],
            "watchdog": r.watchdog,
            "per_point_max_s": r.per_point_max_s,
            "per_point_max_observed_s": r.per_point_max_observed_s,
            "cycles": self.cycles,
            "samples": r.samples,
            "tick_s": self.tick_s,
            "dwell_s": self.dwell_s,
            "seed": self.seed,
            "moving": self.moving,
            "wall_s": self.wall_s,
        }
        out.update(self.extra)
        return out
