"""A joint's predicted trajectory: the move the servo makes when a goal is written, also
while it still moves (the e-manual's Velocity Override), as a ``Shape`` in the move's frame
and a ``Motion`` on the clock. The model is the one the emulator implements
(``fake.motion``); ``docs/design.md`` (Driver: velocity override) derives it. Pure.
"""

from __future__ import annotations

import math

from .profile import TIME_BASED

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
    ``math.inf``: rectangular, the velocity jumps), in the four steps of the model
    (``docs/design.md``, Driver: velocity override)."""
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
