"""The move-time metric between head poses, vectorised for policies and planners.

:class:`MoveTimeModel` gives the seconds for the head to go from one (pan, tilt) to others,
both joints starting together under their velocity-based trapezoidal profiles, the slower
one deciding, plus each joint's ``timing_excess_s``: the formula of
:func:`neck_driver.profile.move_time` on numpy arrays (the tests hold the two equal). It
is a metric on poses (proof in :mod:`attention.planning.metric`), so tours and bounds may
use the triangle inequality. It only ranks and plans: the server waits for the arrival
time the head predicts.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["MoveTimeModel", "joint_time"]


def joint_time(distance: Any, velocity: float, acceleration: float) -> np.ndarray:
    """Trapezoid/triangle move time (s) of ``|distance|`` rad, vectorised."""
    d = np.abs(np.asarray(distance, dtype=float))
    if math.isinf(acceleration):
        return d / velocity
    knee = velocity * velocity / acceleration
    with np.errstate(invalid="ignore"):
        return np.where(d < knee, 2.0 * np.sqrt(d / acceleration), d / velocity + velocity / acceleration)


@dataclass(frozen=True)
class MoveTimeModel:
    pan_velocity: float
    pan_acceleration: float
    tilt_velocity: float
    tilt_acceleration: float
    pan_excess: float = 0.0
    tilt_excess: float = 0.0

    @classmethod
    def from_config(cls, config: Any) -> MoveTimeModel:
        p, t = config.pan, config.tilt
        return cls(p.max_velocity, p.max_acceleration, t.max_velocity, t.max_acceleration,
                   float(getattr(p, "timing_excess_s", 0.0)), float(getattr(t, "timing_excess_s", 0.0)))

    def time(self, from_pan: Any, from_tilt: Any, to_pan: Any, to_tilt: Any) -> np.ndarray:
        """Seconds from (from_pan, from_tilt) to (to_pan, to_tilt); broadcasts."""
        dp = np.abs(np.asarray(to_pan, dtype=float) - from_pan)
        dt = np.abs(np.asarray(to_tilt, dtype=float) - from_tilt)
        tp = joint_time(dp, self.pan_velocity, self.pan_acceleration) + np.where(dp > 0, self.pan_excess, 0.0)
        tt = joint_time(dt, self.tilt_velocity, self.tilt_acceleration) + np.where(dt > 0, self.tilt_excess, 0.0)
        return np.maximum(tp, tt)

    def matrix(self, pans: Any, tilts: Any) -> np.ndarray:
        """``(N, N)`` move times between every pair of poses (for tour planners)."""
        pans = np.asarray(pans, dtype=float)
        tilts = np.asarray(tilts, dtype=float)
        return self.time(pans[:, None], tilts[:, None], pans[None, :], tilts[None, :])
