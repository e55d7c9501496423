"""Move timing of the X-series position profiles: the scheduler's clock for move durations.

Owns: the arrival time of a move under a velocity-based or a time-based profile, in the
e-manual's register units and in SI, and the inverse problems: the profile registers that
make a move take a given time, and the registers that make two joints arrive together.

It does not own unit conversion of limits (``units``) nor the bus: the functions are pure.

Velocity-based profile (e-manual, "Profile Velocity (112)", Position mode). With
V = Profile Velocity, A = Profile Acceleration (register units), D = |distance| in pulses,
times in milliseconds::

    t1 = 64 V / A            acceleration time
    t2 = 64 D / V            time at which deceleration starts
    t3 = t1 + t2             arrival (trapezoid)
    t3 = 128 sqrt(D / A)     when sqrt(A D) <= V (triangle: V is never reached)
    A = 0                    rectangular: t3 = t2
    V = 0                    no profile: the servo steps, moving at its Velocity Limit

Example: D = 1024, V = 100, A = 20 gives t1 = 320 ms, t2 = 655 ms, t3 = 975 ms.

The factor 64 is the e-manual's exact ratio of the units (1 velocity unit = 1/64 pulse/ms,
1 acceleration unit = 1/4096 pulse/ms^2, i.e. 0.2289 rpm and 214.577 rpm^2); the register
functions use it as the servo does. The SI functions (t = 2 sqrt(D/a) if D < v^2/a, else
D/v + v/a) use exact SI inputs; they agree with the register ones up to the 0.05 % between
0.229 rpm and 60000/(64*4096) rpm, plus the rounding to whole register units.

Time-based profile (Drive Mode bit 2, firmware >= 42): Profile Velocity holds t3 in ms and
Profile Acceleration holds t1 in ms, the servo capping t1 at t3 / 2. Writing the same t3 to
both joints makes them arrive together. Two joints moving together arrive when the slower
one does; the real servo arrives a little later (jerk limiting, settling) which
``JointConfig.timing_excess_s`` adds.

A goal written while the joint moves (e-manual, Profile Velocity (112): "Dynamixel's profile
creates desired velocity trajectory based on present velocity (initial velocity of the
Profile). When Dynamixel receives updated desired position from a new Goal Position (116)
while it is moving toward the previous Goal Position (116), velocity smoothly varies for the
new desired velocity trajectory ... called Velocity Override"; the t1/t3 formulas above
"assume that the initial velocity of the Profile is 0"). The model (``override_shape``,
``register_shape``, ``Motion``), the one our emulator implements (``fake.motion``): the new
profile starts from the present position and velocity and changes speed only at the new
Profile Acceleration a (velocity continuity), in order:

1. moving away from the new goal: brake at a to rest (then as from rest);
2. moving towards it too fast to stop in the distance left (v^2 / 2a > D): brake at a to
   rest beyond the goal, then come back (an overshoot of v^2 / 2a - D);
3. faster than the new Profile Velocity: brake at a down to it;
4. accelerate at a to the peak (Profile Velocity, or less: a triangle), cruise, brake at a
   to rest at the goal.

The e-manual says no more than velocity continuity from the present velocity; that every
change of speed uses the new Profile Acceleration (the only acceleration the servo is
given) is the model's, and a real servo adds jerk limiting (a little later, as from rest).
So a joint that moves at v when the goal changes overshoots by v^2 / 2a minus what is left:
the smaller the new Profile Acceleration, the further. Nor does the e-manual say how a
time-based profile written mid-move is re-planned; the model derives it from the distance
left at the write: peak = D / (t3 - t1) and a = peak / t1, then the same four steps (its
arrival is then not t3).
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


# ---------------------------------------------------------------------------------------
# Velocity override: a profile that starts while the joint moves (module docstring)

TICKS_PER_S_PER_VELOCITY_UNIT = 1000.0 / 64.0     # Profile Velocity unit in tick/s
TICKS_PER_S2_PER_ACCELERATION_UNIT = 1e6 / 4096.0  # Profile Acceleration unit in tick/s^2
_EPS = 1e-9


class Shape:
    """One joint's move in its own frame: from 0 at time 0 towards ``distance`` (>= 0, ticks),
    starting at ``speed`` (tick/s, negative = away from the goal), then at rest at the goal
    from ``duration`` (s) on. ``phases`` are (start s, position, velocity, acceleration)."""

    __slots__ = ("distance", "speed", "duration", "phases")

    def __init__(self, distance: float, speed: float, duration: float,
                 phases: tuple[tuple[float, float, float, float], ...]):
        self.distance = distance
        self.speed = speed
        self.duration = duration
        self.phases = phases

    def at(self, t: float) -> tuple[float, float]:
        """(position, velocity) ``t`` s into the move."""
        if t >= self.duration:
            return self.distance, 0.0
        phase = self.phases[0]
        for p in self.phases:
            if p[0] > t:
                break
            phase = p
        t0, x, v, a = phase
        dt = max(t - t0, 0.0)
        return x + dt * (v + 0.5 * a * dt), v + a * dt

    def __repr__(self) -> str:
        return (f"Shape(distance={self.distance:g}, speed={self.speed:g}, "
                f"duration={self.duration:g}, phases={self.phases})")


REST = Shape(0.0, 0.0, 0.0, ())


def override_shape(distance: float, speed: float, vmax: float, amax: float) -> Shape:
    """The move to ``distance`` ticks ahead from velocity ``speed`` (tick/s, towards the goal
    if positive) at peak speed ``vmax`` (tick/s) and acceleration ``amax`` (tick/s^2,
    ``math.inf``: rectangular, the velocity jumps): the four steps of the module docstring."""
    d = float(distance)
    if vmax <= 0 or (d == 0 and speed == 0):
        return Shape(d, 0.0, 0.0, ())
    if math.isinf(amax):
        dur = d / vmax
        return Shape(d, speed, dur, ((0.0, 0.0, vmax, 0.0),) if dur > 0 else ())
    a = float(amax)
    phases: list[tuple[float, float, float, float]] = []
    t, x, v = 0.0, 0.0, float(speed)

    def run(acc: float, dur: float) -> None:
        nonlocal t, x, v
        if dur > 0:
            phases.append((t, x, v, acc))
            x += dur * (v + 0.5 * acc * dur)
            v += acc * dur
            t += dur

    for _ in range(6):  # each step removes one obstacle; four at most
        left = d - x
        s = 1.0 if left > 0 or (left == 0 and v < 0) else -1.0
        u = s * v                              # speed towards the goal
        rem = abs(left)
        if u < -_EPS:                          # 1. moving away: brake to rest
            run(s * a, -u / a)
        elif u > _EPS and u * u / (2.0 * a) > rem + 1e-7:   # 2. cannot stop in time
            run(-s * a, u / a)
        elif u > vmax + _EPS:                  # 3. too fast: brake to vmax
            run(-s * a, (u - vmax) / a)
        else:                                  # 4. accelerate, cruise, brake to the goal
            u = max(u, 0.0)
            peak2 = a * rem + 0.5 * u * u
            if peak2 <= vmax * vmax:
                peak = max(math.sqrt(peak2), u)
                run(s * a, (peak - u) / a)
            else:
                peak = vmax
                run(s * a, (vmax - u) / a)
                cruise = rem - (vmax * vmax - u * u) / (2.0 * a) - vmax * vmax / (2.0 * a)
                run(0.0, max(cruise, 0.0) / vmax)
            run(-s * a, peak / a)
            break
    return Shape(d, speed, t, tuple(phases))


def register_shape(mode: str, distance: float, speed: float, velocity: int,
                   acceleration: int, *, velocity_limit: int) -> Shape:
    """The move the servo makes when Profile Velocity ``velocity`` and Profile Acceleration
    ``acceleration`` (register units of ``mode``) and a goal ``distance`` ticks away are
    written while it moves at ``speed`` tick/s towards the goal."""
    if velocity == 0:  # no profile: a step at the Velocity Limit
        return override_shape(distance, speed,
                              velocity_limit * TICKS_PER_S_PER_VELOCITY_UNIT, math.inf)
    if mode == TIME_BASED:
        t3 = velocity / 1000.0
        t1 = min(acceleration, velocity / 2.0) / 1000.0
        span = t3 - t1
        if distance == 0 or span <= 0:
            return Shape(float(distance), speed, 0.0, ())
        peak = distance / span
        return override_shape(distance, speed, peak, peak / t1 if t1 > 0 else math.inf)
    if velocity_limit and velocity > velocity_limit:
        velocity = velocity_limit
    a = acceleration * TICKS_PER_S2_PER_ACCELERATION_UNIT if acceleration else math.inf
    return override_shape(distance, speed, velocity * TICKS_PER_S_PER_VELOCITY_UNIT, a)


class Motion:
    """A joint's predicted motion on the clock: ``shape`` started at ``t0`` from tick ``x0``,
    heading ``sign`` (+1 / -1) in ticks; at rest at its goal from ``end`` on."""

    __slots__ = ("t0", "x0", "sign", "shape", "end", "target")

    def __init__(self, t0: float, x0: float, sign: int, shape: Shape):
        self.t0 = t0
        self.x0 = x0
        self.sign = sign
        self.shape = shape
        self.end = t0 + shape.duration
        self.target = x0 + sign * shape.distance

    @classmethod
    def rest(cls, t: float, x: float) -> Motion:
        return cls(t, x, 1, REST)

    def at(self, t: float) -> tuple[float, float]:
        """(position ticks, velocity tick/s) at clock time ``t``."""
        if t >= self.end:
            return self.target, 0.0
        x, v = self.shape.at(t - self.t0)
        return self.x0 + self.sign * x, self.sign * v

    @property
    def moves(self) -> bool:
        """Whether this is a move at all (not a rest)."""
        return self.shape.duration > 0

    def __repr__(self) -> str:
        return f"Motion(t0={self.t0:g}, x0={self.x0:g}, sign={self.sign}, shape={self.shape})"


def heading(x0: float, goal: float, velocity: float) -> tuple[int, float]:
    """(sign, speed towards the goal) of a move from ``x0`` to ``goal`` started at
    ``velocity``: the sign of goal - x0, or against the velocity when they are equal."""
    if goal > x0:
        return 1, velocity
    if goal < x0:
        return -1, -velocity
    return (-1, -velocity) if velocity > 0 else (1, velocity)
