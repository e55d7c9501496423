"""Online metrics of an attention trial: how long points go unattended, epochs, rotation.

:class:`Metrics` is fed while a run goes (point lifetimes, samples of the measured state
with the points' robot-frame positions, attend events, unreachable points) and
:meth:`Metrics.report` gives the numbers so far without changing them. *Seen* means inside
the fovea of the measured camera pose, *observed* seen with both joints settled. A
sample's state holds until the next (zero-order hold), so every time is exact to one
sample period. The tracking error of the dwells on moving targets is
:class:`attention.tracking.TrackingError`'s. docs/design.md ("Crediting") defines each number.
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .kinematics import HeadModel
from .tracking import TrackingError

__all__ = ["Metrics", "Report", "summarize"]


def summarize(values: Sequence[float]) -> dict[str, float]:
    """``{"max", "mean", "median", "count"}`` of a list (zeros when empty)."""
    if not values:
        return {"max": 0.0, "mean": 0.0, "median": 0.0, "count": 0}
    return {"max": float(max(values)), "mean": float(statistics.fmean(values)),
            "median": float(statistics.median(values)), "count": len(values)}


class _Track:
    """Interval bookkeeping of one kind (seen or observed) for every live point."""

    def __init__(self) -> None:
        self.open: dict[str, float] = {}          # id -> start of its open unattended interval
        self.intervals: list[float] = []
        self.per_point: dict[str, float] = {}

    def close(self, pid: str, t: float) -> None:
        start = self.open.pop(pid, None)
        if start is not None and t > start:
            d = t - start
            self.intervals.append(d)
            if d > self.per_point.get(pid, -1.0):
                self.per_point[pid] = d


@dataclass
class Report:
    duration_s: float
    points: int                        # most points held at once
    attended: int                      # attend events
    unattended_s: dict[str, float]
    unattended_observed_s: dict[str, float]
    per_point_max_s: dict[str, float]
    per_point_max_observed_s: dict[str, float]
    epoch_times_s: list[float]
    epochs: list[dict[str, float]]     # start, end, time, rotation (per epoch)
    fovea_fraction: float
    observed_fraction: float
    rotation_rad: float
    unreachable: list[str]
    watchdog: int
    samples: int
    timeline: list[tuple[float, bool, float, float, float]] = field(default_factory=list)
    unreachable_reasons: dict[str, str] = field(default_factory=dict)   # id -> first reason
    tracking_error_rad: dict[str, float] | None = None   # mean, max; None: nothing moved

    def to_dict(self) -> dict[str, Any]:
        d = {k: v for k, v in self.__dict__.items() if k != "timeline"}
        return d

    @property
    def in_reach_max_s(self) -> float:
        """The longest unattended (seen) interval of the points never out of reach: what a
        schedule can be judged by (a point no pose holds is unattended all along)."""
        out = set(self.unreachable)
        return max((v for pid, v in self.per_point_max_s.items() if pid not in out),
                   default=0.0)


class Metrics:
    """Online accumulator; see the module docstring for the definitions.

    ``sample(t, pan, tilt, pan_velocity, tilt_velocity, ids, xyz)`` must be called with
    non-decreasing ``t``; ``ids`` and the rows of ``xyz`` (robot frame, NaN when a
    frame does not resolve) name the current points. Reusing the same ``ids`` object
    while the point set is unchanged lets the sampler skip re-indexing.
    """

    def __init__(self, head: HeadModel, *, settle_velocity: float = 0.05,
                 record_timeline: bool = False):
        self.head = head
        self.settle_velocity = float(settle_velocity)
        self.record_timeline = record_timeline
        self._seen = _Track()
        self._obs = _Track()
        self._live: dict[str, float] = {}       # id -> creation time
        self._max_points = 0
        self._attended = 0
        self._unreachable: dict[str, str] = {}  # id -> first reason, ever
        self._out: set[str] = set()             # unreachable now: holds no epoch open
        self._watchdog = 0
        self._tracking = TrackingError(head)
        # sampling state
        self._t0: float | None = None
        self._t_last: float | None = None
        self._last_pose: tuple[float, float] | None = None
        self._any_seen = False
        self._any_obs = False
        self._seen_time = 0.0
        self._obs_time = 0.0
        self._rotation = 0.0
        self._samples = 0
        self._ids_ref: Sequence[str] | None = None
        self._prev_seen = np.zeros(0, dtype=bool)
        self._prev_obs = np.zeros(0, dtype=bool)
        # epochs
        self._epoch_start: float | None = None
        self._epoch_rot0 = 0.0
        self._pending: set[str] = set()
        self._epochs: list[dict[str, float]] = []
        self.timeline: list[tuple[float, bool, float, float, float]] = []

    # -- lifecycle of points ----------------------------------------------------

    def start(self, t: float) -> None:
        if self._t0 is None:
            self._t0 = self._t_last = float(t)

    def add_points(self, ids: Iterable[str], t: float) -> None:
        self.start(t)
        for pid in ids:
            if pid in self._live:
                continue
            self._live[pid] = t
            self._seen.open[pid] = t
            self._obs.open[pid] = t
            if self._epoch_start is None:
                self._epoch_start, self._epoch_rot0 = t, self._rotation
            self._pending.add(pid)
        self._max_points = max(self._max_points, len(self._live))
        self._ids_ref = None

    def remove_points(self, ids: Iterable[str], t: float) -> None:
        for pid in ids:
            if self._live.pop(pid, None) is None:
                continue
            self._seen.close(pid, t)
            self._obs.close(pid, t)
            self._pending.discard(pid)
            self._out.discard(pid)
        self._ids_ref = None
        if not self._live:
            self._epoch_start = None
            self._pending.clear()
        else:
            self._maybe_end_epoch(t)

    # -- events from the server -------------------------------------------------

    def attend(self, ids: Iterable[str], t: float) -> None:
        n = 0
        for pid in ids:
            if pid in self._live:
                n += 1
                self._pending.discard(pid)
        self._attended += n
        if n:
            self._maybe_end_epoch(t)

    def unreachable(self, pid: str, reason: str, t: float) -> None:
        """``pid`` is out of reach: reported with its (first) reason, and it no longer holds
        the epoch open."""
        self._unreachable.setdefault(pid, reason)
        if pid in self._live:
            self._out.add(pid)
            if pid in self._pending:
                self._pending.discard(pid)
                self._maybe_end_epoch(t)

    def reachable(self, pid: str, t: float) -> None:
        """``pid`` is in reach again: the current epoch waits for it."""
        if pid in self._out:
            self._out.discard(pid)
            if self._epoch_start is not None:
                self._pending.add(pid)

    def watchdog(self, t: float) -> None:
        self._watchdog += 1

    def dwell(self, targets: Sequence[str], t: float) -> None:
        """A dwell on ``targets`` starts (for the tracking error of moving ones)."""
        self._tracking.dwell(targets, t)

    def dwell_end(self, t: float) -> None:
        self._tracking.dwell_end(t)

    def _maybe_end_epoch(self, t: float) -> None:
        # An epoch needs a point to attend: one of only unreachable points never ends.
        if (self._epoch_start is not None and not self._pending
                and len(self._live) > len(self._out)):
            self._epochs.append({"start": self._epoch_start, "end": t,
                                 "time": t - self._epoch_start,
                                 "rotation": self._rotation - self._epoch_rot0})
            self._epoch_start, self._epoch_rot0 = t, self._rotation
            self._pending = set(self._live) - self._out

    # -- samples ----------------------------------------------------------------

    def sample(self, t: float, pan: float, tilt: float, pan_velocity: float, tilt_velocity: float,
               ids: Sequence[str], xyz: Any) -> None:
        self.start(t)
        dt = t - self._t_last  # type: ignore[operator]
        if dt < 0:
            raise ValueError(f"samples must not go back in time ({t} < {self._t_last})")
        # The previous sample's state held over (t_last, t].
        if self._any_seen:
            self._seen_time += dt
        if self._any_obs:
            self._obs_time += dt
        if self._last_pose is not None:
            self._rotation += abs(pan - self._last_pose[0]) + abs(tilt - self._last_pose[1])
        self._last_pose = (pan, tilt)
        self._t_last = t
        self._samples += 1
        self._tracking.sample(t, pan, tilt, ids, xyz)

        n = len(ids)
        if n:
            seen = self.head.in_fovea(pan, tilt, xyz)
        else:
            seen = np.zeros(0, dtype=bool)
        settled = abs(pan_velocity) < self.settle_velocity and abs(tilt_velocity) < self.settle_velocity
        obs = seen if settled else np.zeros(n, dtype=bool)
        if ids is not self._ids_ref or len(self._prev_seen) != n:
            # Point set changed: recompute the previous state for these ids.
            self._ids_ref = ids
            self._prev_seen = np.array([pid not in self._seen.open for pid in ids], dtype=bool)
            self._prev_obs = np.array([pid not in self._obs.open for pid in ids], dtype=bool)
        self._transitions(self._seen, ids, self._prev_seen, seen, t)
        self._transitions(self._obs, ids, self._prev_obs, obs, t)
        self._prev_seen, self._prev_obs = seen, obs
        self._any_seen = bool(seen.any())
        self._any_obs = bool(obs.any())
        if self.record_timeline:
            self.timeline.append((t, self._any_seen, pan, tilt, self._rotation))

    @staticmethod
    def _transitions(track: _Track, ids: Sequence[str], prev: np.ndarray, now: np.ndarray,
                     t: float) -> None:
        for i in np.flatnonzero(prev != now).tolist():
            pid = ids[i]
            if now[i]:
                track.close(pid, t)
            else:
                track.open[pid] = t

    # -- results ----------------------------------------------------------------

    def report(self, t_end: float, *, points_ever_unreachable: Iterable[str] = ()) -> Report:
        """The numbers of the trial so far, open intervals counted up to ``t_end``;
        ``points_ever_unreachable`` adds ids (a mapping: with their reasons).

        Does not change the accumulator (it can be called mid-run).
        """
        t0 = self._t0 if self._t0 is not None else t_end
        # The last sample's state holds up to t_end.
        extra = max(0.0, t_end - (self._t_last if self._t_last is not None else t_end))
        duration = t_end - t0

        def closed(track: _Track) -> tuple[list[float], dict[str, float]]:
            vals = list(track.intervals)
            per = dict(track.per_point)
            for pid, start in track.open.items():
                if t_end > start:
                    d = t_end - start
                    vals.append(d)
                    per[pid] = max(per.get(pid, 0.0), d)
            for pid in self._live:
                per.setdefault(pid, 0.0)
            return vals, per

        seen_vals, seen_per = closed(self._seen)
        obs_vals, obs_per = closed(self._obs)
        seen_time = self._seen_time + (extra if self._any_seen else 0.0)
        obs_time = self._obs_time + (extra if self._any_obs else 0.0)
        unreachable = dict(self._unreachable)
        reasons = getattr(points_ever_unreachable, "get", None)
        for pid in points_ever_unreachable:
            unreachable.setdefault(pid, reasons(pid, "") if reasons is not None else "")
        return Report(
            duration_s=duration,
            points=self._max_points,
            attended=self._attended,
            unattended_s=summarize(seen_vals),
            unattended_observed_s=summarize(obs_vals),
            per_point_max_s=seen_per,
            per_point_max_observed_s=obs_per,
            epoch_times_s=[e["time"] for e in self._epochs],
            epochs=[dict(e) for e in self._epochs],
            fovea_fraction=seen_time / duration if duration > 0 else 0.0,
            observed_fraction=obs_time / duration if duration > 0 else 0.0,
            rotation_rad=self._rotation,
            unreachable=sorted(unreachable),
            watchdog=self._watchdog,
            samples=self._samples,
            timeline=list(self.timeline),
            unreachable_reasons=dict(sorted(unreachable.items())),
            tracking_error_rad=self._tracking.report(t_end),
        )

    @property
    def live_points(self) -> int:
        return len(self._live)

    @property
    def rotation(self) -> float:
        return self._rotation
