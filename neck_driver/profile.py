"""Move timing of the X-series position profiles, from rest: the arrival of a move under a
velocity-based or time-based profile, in register units and in SI, and the inverse (the
registers that make a move take a given time). Pure functions of the e-manual's formulas;
``docs/design.md`` (Driver: profile timing) has them and the units. Moves that start while a
joint moves are ``trajectory``'s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

VELOCITY_BASED = "velocity"
TIME_BASED = "time"
PROFILE_MODES = (VELOCITY_BASED, TIME_BASED)

# Profile Velocity / Acceleration registers are 0..32767 (e-manual); as the times of a
# time-based profile (ms) the e-manual allows 0..32737 only.
REGISTER_MAX = 32767
TIME_REGISTER_MAX = 32737


@dataclass(frozen=True)
class ProfileRegisters:
    """The pair written to Profile Acceleration (108) and Profile Velocity (112)."""

    acceleration: int
    velocity: int


# ---------------------------------------------------------------------------------------
# Register units

def velocity_profile_times_ms(distance: int, velocity: int, acceleration: int, *,
                              velocity_limit: int = 0) -> tuple[float, float, float]:
    """(t1, t2, t3) in ms of a velocity-based move of ``distance`` pulses.

    ``velocity_limit`` (register 44) caps Profile Velocity and is the speed used when
    Profile Velocity is 0.
    For a triangular profile t1 = t2 = t3 / 2 is returned (the apex time).
    """
    d = abs(int(distance))
    v, a = int(velocity), int(acceleration)
    if v < 0 or a < 0:
        raise ValueError(f"profile registers must be >= 0, got V={v}, A={a}")
    if d == 0:
        return 0.0, 0.0, 0.0
    if velocity_limit > 0 and v > velocity_limit:
        v = int(velocity_limit)  # the servo caps Profile Velocity at Velocity Limit (44)
    if v == 0:
        if velocity_limit <= 0:
            raise ValueError("Profile Velocity 0 steps at the Velocity Limit: give "
                             "velocity_limit > 0 to time it")
        v, a = int(velocity_limit), 0
    t2 = 64.0 * d / v
    if a == 0:
        return 0.0, t2, t2
    t1 = 64.0 * v / a
    if math.sqrt(a * d) <= v:
        t3 = 128.0 * math.sqrt(d / a)
        return t3 / 2.0, t3 / 2.0, t3
    return t1, t2, t1 + t2


def velocity_profile_ms(distance: int, velocity: int, acceleration: int, *,
                        velocity_limit: int = 0) -> float:
    """Arrival time t3 in ms of a velocity-based move (the e-manual formulas)."""
    return velocity_profile_times_ms(distance, velocity, acceleration,
                                     velocity_limit=velocity_limit)[2]


def time_profile_ms(distance: int, velocity: int, acceleration: int = 0) -> float:
    """Arrival time t3 in ms of a time-based move: Profile Velocity is t3 itself."""
    if int(velocity) < 0 or int(acceleration) < 0:
        raise ValueError("profile registers must be >= 0")
    return 0.0 if distance == 0 else float(velocity)


def arrival_ms(mode: str, distance: int, velocity: int, acceleration: int, *,
               velocity_limit: int = 0) -> float:
    """Arrival time in ms of one joint's move under ``mode`` ("velocity" or "time")."""
    if mode == VELOCITY_BASED:
        return velocity_profile_ms(distance, velocity, acceleration,
                                   velocity_limit=velocity_limit)
    if mode == TIME_BASED:
        return time_profile_ms(distance, velocity, acceleration)
    raise ValueError(f"profile mode must be one of {PROFILE_MODES}, got {mode!r}")


def joint_arrival_ms(mode: str, moves: list[tuple[int, int, int]], *,
                     velocity_limit: int = 0) -> float:
    """Arrival of joints moving together ([(distance, V, A), ...]): when the slowest does."""
    return max((arrival_ms(mode, d, v, a, velocity_limit=velocity_limit)
                for d, v, a in moves), default=0.0)


def synchronize_velocity_based(distances: list[int], velocity: int,
                               acceleration: int) -> list[ProfileRegisters]:
    """Velocity-based profiles that make every joint arrive with the longest move.

    The longest move keeps (V, A); each shorter move gets V and A scaled by its distance
    ratio k = D / D_max. Then t1 = 64 kV / kA and t2 = 64 kD / kV are unchanged, so every
    joint follows the same normalised trajectory (a straight line in joint space). Scaled
    values round to the nearest unit, never below 1 (0 would mean "unlimited").
    """
    dmax = max((abs(d) for d in distances), default=0)
    out = []
    for d in distances:
        if dmax == 0 or abs(d) == dmax:
            out.append(ProfileRegisters(acceleration, velocity))
            continue
        k = abs(d) / dmax
        out.append(ProfileRegisters(max(1, round(acceleration * k)), max(1, round(velocity * k))))
    return out


def velocity_profile_for_duration(distance: int, duration_ms: float, acceleration: int
                                  ) -> ProfileRegisters | None:
    """Velocity-based registers that make a move of ``distance`` pulses take ``duration_ms``
    accelerating no harder than ``acceleration`` units, or ``None`` if it cannot be that fast.

    The smallest Profile Velocity that makes it at full acceleration solves
    t3 = 64 V / A + 64 D / V (the smaller root). Velocity units are coarse at low speed
    (0.024 rad/s), so V is rounded up and A then lowered to stretch the move back to the
    asked time: A = 64 V / (t3 - 64 D / V); the integer pair closest to ``duration_ms`` wins.
    """
    d = abs(int(distance))
    amax = int(acceleration)
    if d == 0:
        return ProfileRegisters(amax, 1)
    if amax <= 0:
        return ProfileRegisters(0, max(1, math.ceil(64.0 * d / duration_ms - 1e-9)))
    disc = (duration_ms * amax) ** 2 - 4.0 * 64.0 * 64.0 * d * amax
    if disc < -1e-9 * (duration_ms * amax) ** 2:
        return None
    v0 = max(1, math.ceil((duration_ms * amax - math.sqrt(max(disc, 0.0))) / 128.0 - 1e-9))
    best: tuple[float, ProfileRegisters] | None = None
    for v in (v0, v0 + 1):
        candidates = {amax}
        t2 = 64.0 * d / v
        if t2 < duration_ms:
            a_exact = 64.0 * v / (duration_ms - t2)
            candidates |= {math.floor(a_exact), math.ceil(a_exact)}
        a_tri = 16384.0 * d / (duration_ms * duration_ms)  # 128 sqrt(D/A) = t3
        candidates |= {math.floor(a_tri), math.ceil(a_tri)}
        for a in candidates:
            if not 1 <= a <= amax:
                continue
            err = abs(velocity_profile_ms(d, v, a) - duration_ms)
            if best is None or err < best[0] - 1e-9:
                best = (err, ProfileRegisters(a, v))
    return best[1] if best else ProfileRegisters(amax, v0)


def time_profile_for_duration(distance_rad: float, duration_s: float, max_acceleration: float
                              ) -> ProfileRegisters | None:
    """Time-based registers (t1 ms, t3 ms) for a move taking ``duration_s``, accelerating
    no harder than ``max_acceleration`` (rad/s^2); ``None`` if that needs more.

    With peak speed v = D / (t3 - t1) and a = v / t1, the smallest t1 with a <= a_max
    solves t1 (t3 - t1) = D / a_max.
    """
    # Compare before rounding: a huge finite duration times 1000 is inf, and ceil(inf) raises.
    if not duration_s * 1000.0 - 1e-9 <= TIME_REGISTER_MAX:
        return None
    t3 = math.ceil(duration_s * 1000.0 - 1e-9)
    d = abs(distance_rad)
    if d == 0 or t3 <= 0:
        return ProfileRegisters(0, max(t3, 0))
    need = d / max_acceleration * 1e6  # ms^2
    disc = t3 * t3 - 4.0 * need
    if disc < -1e-9 * t3 * t3:
        return None
    disc = max(disc, 0.0)
    t1 = math.ceil((t3 - math.sqrt(disc)) / 2.0 - 1e-9)
    return ProfileRegisters(min(t1, t3 // 2), t3)


def covered_fraction(t_ms: float, t1_ms: float, t3_ms: float) -> float:
    """Fraction of the distance covered ``t_ms`` into a symmetric profile that accelerates
    for ``t1_ms`` (0 = rectangular, t3 / 2 = triangular) and arrives at ``t3_ms``."""
    if t3_ms <= 0 or t_ms >= t3_ms:
        return 1.0
    if t_ms <= 0:
        return 0.0
    t1 = min(max(t1_ms, 0.0), t3_ms / 2.0)
    span = t3_ms - t1                      # peak speed = 1 / span (fraction per ms)
    if t1 == 0:
        return t_ms / t3_ms
    if t_ms < t1:
        return 0.5 * t_ms * t_ms / (t1 * span)
    if t_ms <= t3_ms - t1:
        return (t_ms - 0.5 * t1) / span
    rest = t3_ms - t_ms
    return 1.0 - 0.5 * rest * rest / (t1 * span)


def profile_shape_ms(mode: str, distance: int, velocity: int, acceleration: int, *,
                     velocity_limit: int = 0) -> tuple[float, float]:
    """(t1, t3) in ms of one joint's move from rest, for ``covered_fraction`` (the neck now
    keeps a ``Motion``, which also covers moves started mid-move)."""
    if mode == TIME_BASED:
        if distance == 0 or velocity == 0:
            return 0.0, 0.0
        return min(float(acceleration), velocity / 2.0), float(velocity)
    t1, _, t3 = velocity_profile_times_ms(distance, velocity, acceleration,
                                          velocity_limit=velocity_limit)
    return t1, t3


# ---------------------------------------------------------------------------------------
# SI units

def move_time(distance: float, velocity: float, acceleration: float) -> float:
    """Seconds for a trapezoidal/triangular move of ``distance`` (rad) at peak ``velocity``
    (rad/s) and ``acceleration`` (rad/s^2): 2 sqrt(D/a) if D < v^2/a, else D/v + v/a.

    ``acceleration`` = inf gives the rectangular profile D/v.
    """
    d = abs(distance)
    if d == 0:
        return 0.0
    if not (velocity > 0 and acceleration > 0):
        raise ValueError(f"velocity and acceleration must be positive, got {velocity}, "
                         f"{acceleration}")
    if math.isinf(acceleration):
        return d / velocity
    if d < velocity * velocity / acceleration:
        return 2.0 * math.sqrt(d / acceleration)
    return d / velocity + velocity / acceleration


def peak_velocity_for_duration(distance: float, duration: float, acceleration: float
                               ) -> float | None:
    """Peak speed (rad/s) that makes ``move_time`` equal ``duration`` at ``acceleration``,
    ``None`` if even a triangle at that acceleration is slower."""
    d = abs(distance)
    if d == 0:
        return 0.0
    if duration <= 0:
        return None
    disc = (duration * acceleration) ** 2 - 4.0 * d * acceleration
    if disc < -1e-9 * (duration * acceleration) ** 2:
        return None
    disc = max(disc, 0.0)
    return (duration * acceleration - math.sqrt(disc)) / 2.0
