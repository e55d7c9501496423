"""The paper's policies as its published code ran them (gb_attention 1.0.0), not as its text.

:class:`PaperCodePolicy` (``paper-code``: OptimizedAttentionServerNode),
:class:`RoundRobinCodePolicy` (``round-robin-code``: RoundRobinAttentionServerNode) and
:class:`ScanCodePolicy` (``scan-code``: SimpleAttentionServerNode) model what that code
does differently from section 4's text, each on purpose:

- Aim: yaw = atan2(y, x) and pitch = atan2(z, x) of the point seen from the pan joint's
  origin, unturned: the elevation divides by x, not by the horizontal range, and the tilt
  axis and camera offsets are ignored. Goals are clamped to +-90 deg pan, +-60 deg tilt
  (and here to the head's limits, where the robot's controller would stop).
- No rule 3: every point is commanded, whether or not it is already in the fovea.
- The list: one ``std::list``, new points appended with the head of the list's epoch; at
  each decision the head of the list gets ``epoch++`` (the credit: the point commanded
  last time, but the first stored point at the start and whichever point is first after
  a removal), then the list is stably sorted - by (epoch, |d yaw| + |d pitch| from the
  measured joints) for ``paper-code``, by epoch alone for ``round-robin-code``, which
  makes the code's round robin sweep the stored order back and forth, visiting the end
  points twice in a row - and the new head is commanded.
- Timing: the controller is told to arrive in ``move_time`` (1 s) whatever the distance;
  the next decision comes ``travel + time_in_point`` (1.5 s) after the joints came within
  half the field of view (29 x 22.5 deg) of the goal, with travel the guess max(1 s,
  |d yaw| + |d pitch| rad as seconds) for ``paper-code`` and its initial 1 s, never
  updated, for ``round-robin-code``; ``paper-code`` also moves on 5 s after a command.
- The scan: our sweep (:class:`attention.policies.scan.ScanPolicy`, the same pattern) over
  the box of the code's angles, every stop a 1 s move and no dwell.

The server still waits for the real arrival; the dwell asked for is the rest of the
code's wait after that arrival, on the move's own profile. docs/reproduction.md measures
what each difference does to the paper's claims.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..movetime import joint_time
from .base import Context, Decision, HeadState, PointView, Policy, register
from .scan import ScanPolicy

__all__ = ["PaperCodePolicy", "RoundRobinCodePolicy", "ScanCodePolicy", "code_angles",
           "one_second_velocity", "time_to_reach"]

# AttentionServerNode.hpp / .cpp, OptimizedAttentionServerNode.cpp (gb_attention 1.0.0).
CODE_WINDOW = (math.radians(58.0) / 2.0, math.radians(45.0) / 2.0)   # FOVEA_YAW, _PITCH
MAX_YAW, MAX_PITCH = math.pi / 2.0, math.pi / 3.0
TIME_IN_POINT_S = 1.5
SENT_TIMEOUT_S = 5.0


def time_to_reach(x: float, distance: float, velocity: float, acceleration: float) -> float:
    """When a trapezoidal (or triangular) move of ``distance`` from rest has covered ``x``."""
    d, x = abs(distance), min(max(x, 0.0), abs(distance))
    if d == 0.0:
        return 0.0
    peak = min(velocity, math.sqrt(acceleration * d))
    ramp = peak * peak / (2.0 * acceleration)
    total = float(joint_time(d, velocity, acceleration))
    if x <= ramp:
        return math.sqrt(2.0 * x / acceleration)
    if x <= d - ramp:
        return peak / acceleration + (x - ramp) / peak
    return total - math.sqrt(2.0 * max(d - x, 0.0) / acceleration)


def one_second_velocity(distance: float, duration: float, velocity: float,
                        acceleration: float) -> float:
    """The peak speed that makes a trapezoidal move of ``distance`` take ``duration``
    (capped at ``velocity`` when it cannot be that fast)."""
    d = abs(distance)
    half = acceleration * duration / 2.0
    if d == 0.0 or half * half < acceleration * d:
        return velocity
    return min(velocity, half - math.sqrt(half * half - acceleration * d))


def code_angles(view: PointView, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
    """The code's (yaw, pitch): atan2(y, x) and atan2(z, x) from the pan joint, unturned."""
    rel = view.xyz - np.asarray(ctx.head.pan_axis)
    return np.arctan2(rel[:, 1], rel[:, 0]), np.arctan2(rel[:, 2], rel[:, 0])


def _one_second(pan: float, tilt: float, state: HeadState, ctx: Context,
                duration: float) -> float:
    """The peak speed of the longer joint's move that makes the move take ``duration``."""
    d = (abs(pan - state.pan), abs(tilt - state.tilt))
    mt = ctx.move_time
    j = 0 if d[0] >= d[1] else 1
    return one_second_velocity(d[j], duration, (mt.pan_velocity, mt.tilt_velocity)[j],
                               (mt.pan_acceleration, mt.tilt_acceleration)[j])


@register
class PaperCodePolicy(Policy):
    """See the module docstring. Options: ``time_in_point`` (s, the code's 1.5),
    ``move_time`` (s the controller is told to take; ``None``: the head's full speed),
    ``aim`` (``"code"``: atan2 from the pan joint; ``"exact"``: the head model's pose)."""

    name = "paper-code"
    by_movement = True

    def __init__(self, time_in_point: float = TIME_IN_POINT_S, move_time: float | None = 1.0,
                 aim: str = "code"):
        if aim not in ("code", "exact"):
            raise ValueError(f"aim must be 'code' or 'exact', got {aim!r}")
        if not time_in_point >= 0:
            raise ValueError(f"time_in_point must be >= 0 s, got {time_in_point!r}")
        if move_time is not None and not move_time > 0:
            raise ValueError(f"move_time must be > 0 s or None, got {move_time!r}")
        self.time_in_point = float(time_in_point)
        self.move_time = move_time
        self.aim = aim
        self.reset()

    def reset(self) -> None:
        self._list: list[str] = []          # the code's std::list, in its order
        self._epoch: dict[str, int] = {}

    def _sync(self, view: PointView) -> None:
        present = set(view.ids)
        self._list = [pid for pid in self._list if pid in present]
        self._epoch = {pid: self._epoch[pid] for pid in self._list}
        join = self._epoch[self._list[0]] if self._list else 0
        for pid in view.ids:
            if pid not in self._epoch:
                self._list.append(pid)
                self._epoch[pid] = join

    def _angles(self, view: PointView, ctx: Context) -> tuple[np.ndarray, np.ndarray]:
        return (view.pan, view.tilt) if self.aim == "exact" else code_angles(view, ctx)

    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        self._sync(view)
        credited = self._list[0]
        self._epoch[credited] += 1
        yaw, pitch = self._angles(view, ctx)
        row = {pid: i for i, pid in enumerate(view.ids)}
        if self.by_movement:
            cost = {pid: abs(yaw[row[pid]] - state.pan) + abs(pitch[row[pid]] - state.tilt)
                    for pid in self._list}
            self._list.sort(key=lambda pid: (self._epoch[pid], cost[pid]))
        else:
            self._list.sort(key=lambda pid: self._epoch[pid])
        target = row[self._list[0]]
        (plo, phi), (tlo, thi) = ctx.head.pan_limits, ctx.head.tilt_limits
        pan = min(max(float(yaw[target]), -MAX_YAW, plo), MAX_YAW, phi)
        tilt = min(max(float(pitch[target]), -MAX_PITCH, tlo), MAX_PITCH, thi)
        velocity, dwell = self._timing(pan, tilt, state, ctx)
        return Decision(pan, tilt, credit_now=(credited,), velocity=velocity, dwell=dwell,
                        note=f"{self._list[0]} (code order), credited {credited}")

    def _timing(self, pan: float, tilt: float, state: HeadState, ctx: Context
                ) -> tuple[float | None, float]:
        """The move's peak speed and the dwell after its arrival that end the code's wait."""
        d = (abs(pan - state.pan), abs(tilt - state.tilt))
        mt = ctx.move_time
        longer = 0 if d[0] >= d[1] else 1
        vmax = (mt.pan_velocity, mt.tilt_velocity)[longer]
        acc = (mt.pan_acceleration, mt.tilt_acceleration)[longer]
        dist = d[longer]
        velocity = vmax if self.move_time is None else _one_second(
            pan, tilt, state, ctx, self.move_time)
        arrival = float(joint_time(dist, velocity, acc)) if dist > 0 else 0.0
        # Both joints follow one normalised path: inside the window once the remaining
        # fraction of the move is below every joint's window / distance.
        left = min((w / x for w, x in zip(CODE_WINDOW, d) if x > 0), default=1.0)
        entered = 0.0 if left >= 1.0 else time_to_reach(dist * (1.0 - left), dist, velocity, acc)
        travel = max(1.0, d[0] + d[1]) if self.by_movement else 1.0
        done = entered + travel + self.time_in_point
        if self.by_movement:
            done = min(done, SENT_TIMEOUT_S)
        return (None if self.move_time is None else velocity), max(0.0, done - arrival)


@register
class RoundRobinCodePolicy(PaperCodePolicy):
    """The code's round robin: the same list, sorted by epoch alone (see the module)."""

    name = "round-robin-code"
    by_movement = False


@register
class ScanCodePolicy(ScanPolicy):
    """The code's scan: the sweep over the code's angles, 1 s moves, no dwell."""

    name = "scan-code"

    def __init__(self, move_time: float = 1.0, step_fraction: float = 0.5):
        super().__init__(dwell=0.0, step_fraction=step_fraction)
        self.move_time = float(move_time)

    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        yaw, pitch = code_angles(view, ctx)
        (plo, phi), (tlo, thi) = ctx.head.pan_limits, ctx.head.tilt_limits
        d = super().select(replace(view, pan=np.clip(yaw, max(-MAX_YAW, plo), min(MAX_YAW, phi)),
                                   tilt=np.clip(pitch, max(-MAX_PITCH, tlo),
                                                min(MAX_PITCH, thi))), state, ctx)
        assert d.pan is not None and d.tilt is not None     # the sweep always moves
        return replace(d, velocity=_one_second(d.pan, d.tilt, state, ctx, self.move_time))
