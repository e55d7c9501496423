"""The move-time metric of a pan/tilt head: how long a rest-to-rest move between two poses takes.

`axis_time` is one joint's rest-to-rest profile time, `ProfileMetric` both joints moving
together, `move_time_matrix` the vectorised form for any metric. Units are SI (rad/s,
rad/s^2), typically the head file's `max_velocity` / `max_acceleration` and the calibrated
`timing_excess_s` (`ProfileMetric.from_model` copies an `attention.movetime.MoveTimeModel`).

Poses are joint coordinates (pan, tilt) in radians. Pan is NOT wrapped: a pan joint with
limits cannot go "the other way round", so the distance between pans is |pan_a - pan_b|.

Why a metric matters: the tour heuristics (2-opt, Or-opt, cheapest insertion) and the lower
bound of `bound.py` use the triangle inequality to collapse a chain of moves into one.

Proof that `ProfileMetric` is a metric on R^2
---------------------------------------------
One joint, velocity limit v > 0, acceleration limit a > 0, distance D >= 0:

    t(D) = 2 sqrt(D / a)          if D < v^2 / a   (triangle: never reaches v)
    t(D) = D / v + v / a          otherwise        (trapezoid)

1. t(0) = 0 and t(D) > 0 for D > 0.
2. t is continuous: at D0 = v^2/a both branches give 2 v / a.
3. t is nondecreasing and concave: t'(D) = 1 / sqrt(a D) on (0, D0), which decreases to 1/v
   at D0, and t'(D) = 1/v beyond; a continuous function whose derivative is nonincreasing
   is concave.
4. Concave with t(0) = 0 implies subadditive: for x, y > 0, by concavity on [0, x + y],
   t(x) >= x/(x+y) t(x+y) and t(y) >= y/(x+y) t(x+y); adding, t(x) + t(y) >= t(x + y).
   A per-joint excess e_i >= 0 paid whenever that joint moves keeps both properties:
   u(D) = t(D) + e_i [D > 0] is nondecreasing, u(0) = 0, and for x, y > 0
   u(x) + u(y) = t(x) + t(y) + 2 e_i >= t(x + y) + e_i = u(x + y) (trivial if x or y is 0).
5. Per axis, d_i(p, q) = u_i(|p_i - q_i|) is a pseudometric: symmetric, zero on equal
   coordinates, and since |p_i - r_i| <= |p_i - q_i| + |q_i - r_i| and u_i is nondecreasing
   and subadditive, d_i(p, r) <= u_i(|p_i - q_i| + |q_i - r_i|) <= d_i(p, q) + d_i(q, r).
6. Both joints start together and the move ends when the slower one arrives, so the profile
   time is m(p, q) = max(d_pan, d_tilt). A max of pseudometrics is a pseudometric
   (max_i d_i(p,r) <= max_i [d_i(p,q) + d_i(q,r)] <= max_i d_i(p,q) + max_i d_i(q,r)), and
   m(p, q) = 0 only when both coordinates agree, so m is a metric.
7. The fixed per-move excess e >= 0 (settling, jerk limiting) is paid by every real move and
   not by standing still: e [p != q] is a scaled discrete metric, and a sum of metrics is a
   metric. Hence move_time(p, q) = m(p, q) + e [p != q] is a metric.  QED

Limits that are infinite are allowed (a = inf: constant velocity D/v; v = inf: pure
triangle 2 sqrt(D/a)); both remain concave with t(0) = 0, so the proof holds.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["axis_time", "ProfileMetric", "move_time_matrix", "MoveTime"]

#: A scalar move-time function: (pose_a (2,), pose_b (2,)) -> seconds.
MoveTime = Callable[[np.ndarray, np.ndarray], float]


def axis_time(distance, v: float, a: float):
    """Rest-to-rest time of one joint over `distance` (radians, scalar or array, >= 0)."""
    d = np.abs(np.asarray(distance, dtype=float))
    if math.isinf(a):
        return d / v
    if math.isinf(v):
        return 2.0 * np.sqrt(d / a)
    d0 = v * v / a
    # np.where evaluates both branches; both are finite for finite v and a.
    return np.where(d < d0, 2.0 * np.sqrt(d / a), d / v + v / a)


class ProfileMetric:
    """Move time of a pan/tilt head whose joints move together, each under its own profile.

    `ProfileMetric(v_pan, a_pan, v_tilt, a_tilt, excess=0.0, *, pan_excess=0.0,
    tilt_excess=0.0)`: velocities in rad/s, accelerations in rad/s^2; `excess` seconds are
    added to every move of nonzero length, `pan_excess` / `tilt_excess` to a joint's time
    when that joint moves. Calling it on two poses gives seconds; `matrix(A, B)` (alias
    `move_time_matrix`) gives the (m, k) matrix. See the module docstring for the proof
    that this is a metric.
    """

    def __init__(self, v_pan: float, a_pan: float, v_tilt: float, a_tilt: float,
                 excess: float = 0.0, *, pan_excess: float = 0.0,
                 tilt_excess: float = 0.0) -> None:
        for name, value in (("v_pan", v_pan), ("a_pan", a_pan),
                            ("v_tilt", v_tilt), ("a_tilt", a_tilt)):
            if not value > 0:
                raise ValueError(f"{name} must be > 0, got {value!r}")
        for v, a, axis in ((v_pan, a_pan, "pan"), (v_tilt, a_tilt, "tilt")):
            if math.isinf(v) and math.isinf(a):
                raise ValueError(f"{axis}: velocity and acceleration cannot both be infinite")
        for name, value in (("excess", excess), ("pan_excess", pan_excess),
                            ("tilt_excess", tilt_excess)):
            if not value >= 0 or math.isinf(value):
                raise ValueError(f"{name} must be finite and >= 0, got {value!r}")
        self.v_pan, self.a_pan = float(v_pan), float(a_pan)
        self.v_tilt, self.a_tilt = float(v_tilt), float(a_tilt)
        self.excess = float(excess)
        self.pan_excess, self.tilt_excess = float(pan_excess), float(tilt_excess)

    @classmethod
    def from_model(cls, model, excess: float = 0.0) -> ProfileMetric:
        """Copy a model with attributes pan_velocity, pan_acceleration, tilt_velocity,
        tilt_acceleration and optionally pan_excess, tilt_excess (e.g. the server's
        `MoveTimeModel`) without importing it."""
        return cls(model.pan_velocity, model.pan_acceleration, model.tilt_velocity,
                   model.tilt_acceleration, excess,
                   pan_excess=float(getattr(model, "pan_excess", 0.0)),
                   tilt_excess=float(getattr(model, "tilt_excess", 0.0)))

    def __repr__(self) -> str:
        return (f"ProfileMetric(v_pan={self.v_pan}, a_pan={self.a_pan}, v_tilt={self.v_tilt},"
                f" a_tilt={self.a_tilt}, excess={self.excess}, pan_excess={self.pan_excess},"
                f" tilt_excess={self.tilt_excess})")

    def profile_time(self, d_pan, d_tilt):
        """Time of a move with these per-axis distances, per-joint excess included, per-move
        excess NOT included; nondecreasing in each argument (the lower bound relies on it)."""
        d_pan = np.abs(np.asarray(d_pan, dtype=float))
        d_tilt = np.abs(np.asarray(d_tilt, dtype=float))
        tp = axis_time(d_pan, self.v_pan, self.a_pan)
        tt = axis_time(d_tilt, self.v_tilt, self.a_tilt)
        if self.pan_excess:
            tp = tp + self.pan_excess * (d_pan > 0)
        if self.tilt_excess:
            tt = tt + self.tilt_excess * (d_tilt > 0)
        return np.maximum(tp, tt)

    def __call__(self, a, b) -> float:
        a = np.asarray(a, dtype=float)
        b = np.asarray(b, dtype=float)
        dp, dt = abs(a[0] - b[0]), abs(a[1] - b[1])
        t = float(self.profile_time(dp, dt))
        return t + self.excess if (dp > 0 or dt > 0) else t

    def matrix(self, A, B) -> np.ndarray:
        """(m, k) move times from every row of A (m, 2) to every row of B (k, 2)."""
        A = np.asarray(A, dtype=float).reshape(-1, 2)
        B = np.asarray(B, dtype=float).reshape(-1, 2)
        dp = np.abs(A[:, None, 0] - B[None, :, 0])
        dt = np.abs(A[:, None, 1] - B[None, :, 1])
        t = self.profile_time(dp, dt)
        if self.excess:
            t = t + self.excess * ((dp > 0) | (dt > 0))
        return t

    move_time_matrix = matrix


def move_time_matrix(metric, A, B) -> np.ndarray:
    """(m, k) matrix of `metric` between rows of A and B.

    Uses `metric.move_time_matrix(A, B)` when the metric has it (vectorised), else calls
    it pair by pair, so a plain `move_time(a, b)` function works too (slowly). The name is
    deliberate: another class's `matrix` may take other arguments."""
    mat = getattr(metric, "move_time_matrix", None)
    if mat is not None:
        return np.asarray(mat(A, B), dtype=float)
    A = np.asarray(A, dtype=float).reshape(-1, 2)
    B = np.asarray(B, dtype=float).reshape(-1, 2)
    return np.array([[float(metric(a, b)) for b in B] for a in A], dtype=float).reshape(
        len(A), len(B))
