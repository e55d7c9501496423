"""Profile motion of one emulated joint, evaluated analytically on the clock.

Owns: the e-manual's profile timing (velocity- and time-based, in register units), the
trajectory planner that turns (start position, start velocity, goal, profile) into a few
constant-acceleration segments, and the ``Joint``: where the horn is at any time, bounded by
mechanical hard stops, and whether it is pushing against one. Nothing is integrated step by
step: every query evaluates closed-form segments, so a simulated clock gives exact, cheap
answers at any time.

It does not own registers, units of the wire, alerts or their timing (``servo`` decides what
an overload does), and it knows nothing of the direction reversal of Drive Mode: a ``Joint``
lives in the servo's own frame of ticks, and the servo converts.

Units inside: ticks and seconds. Register units map to them as the e-manual's formulas do:
``t2 = 64 D / V`` [ms] means one Profile Velocity unit is 1/64 tick per ms (15.625 tick/s,
the 0.229 rev/min of the manual to 0.06 %), and ``t1 = 64 V / A`` means one Profile
Acceleration unit is 1/4096 tick per ms^2 (244.14 tick/s^2, the manual's 214.577 rev/min^2).

Approximation, documented: a goal that arrives mid-move starts a new profile from the present
position *and velocity* (the e-manual: the profile is regenerated from the current state),
decelerating first if the joint moves away from the new goal or too fast to stop before it.
A time-based profile written mid-move keeps its acceleration time but its arrival is then
only approximately Profile Velocity ms. When the horn meets a hard stop it stops dead
(velocity 0); if the goal lies beyond the stop it keeps pushing, otherwise (an overshoot
while reversing) a new profile starts from rest at the stop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TICKS_PER_REV = 4096
CENTRE_TICK = 2048
VELOCITY_UNIT = 1000.0 / 64.0      # tick/s per Profile Velocity / Present Velocity unit
ACCELERATION_UNIT = 1e6 / 4096.0   # tick/s^2 per Profile Acceleration unit

# Moving Status bits 5..4 (e-manual): the kind of profile in use.
PROFILE_STEP = 0          # Profile Velocity 0: no profile, the servo steps at its limit
PROFILE_RECTANGULAR = 1
PROFILE_TRIANGULAR = 2
PROFILE_TRAPEZOIDAL = 3

_EPS = 1e-9


def rad_to_ticks(rad: float) -> float:
    """Radians from the centre (tick 2048) to ticks."""
    return CENTRE_TICK + rad * TICKS_PER_REV / (2.0 * math.pi)


def profile_time(distance: float, velocity: int, acceleration: int, *, time_based: bool = False,
                 velocity_limit: int | None = None) -> float:
    """Arrival time in seconds of a move from rest, straight from the e-manual's formulas.

    Velocity-based (register units): ``t1 = 64 V / A``, ``t2 = 64 D / V``, ``t3 = t1 + t2``;
    triangular when ``sqrt(A D) <= V``: ``t3 = 128 sqrt(D / A)``; ``A = 0`` rectangular;
    ``V = 0`` steps at Velocity Limit. Time-based: Profile Velocity is ``t3`` in ms.
    This is the reference the emulator's trajectories are tested against.
    """
    d = abs(distance)
    if d == 0:
        return 0.0
    if time_based:
        return velocity / 1000.0
    if velocity == 0:
        # No profile: the goal is a step and the servo runs at Velocity Limit, no ramp.
        if not velocity_limit:
            return math.inf
        return 64.0 * d / velocity_limit / 1000.0
    if velocity_limit is not None and velocity > velocity_limit:
        velocity = velocity_limit
    if acceleration == 0:
        return 64.0 * d / velocity / 1000.0
    if math.sqrt(acceleration * d) <= velocity:
        return 128.0 * math.sqrt(d / acceleration) / 1000.0
    return (64.0 * velocity / acceleration + 64.0 * d / velocity) / 1000.0


@dataclass(frozen=True)
class Segment:
    """Constant acceleration ``a`` from time ``t0`` to ``t1``, starting at ``x0``, ``v0``."""

    t0: float
    t1: float
    x0: float
    v0: float
    a: float

    def at(self, t: float) -> tuple[float, float]:
        dt = t - self.t0
        return self.x0 + dt * (self.v0 + 0.5 * self.a * dt), self.v0 + self.a * dt

    @property
    def x1(self) -> float:
        return self.at(self.t1)[0]


class Trajectory:
    """A planned move: segments in time order, then rest at ``target`` from ``end`` on."""

    __slots__ = ("start", "end", "target", "kind", "segments")

    def __init__(self, start: float, target: float, segments: list[Segment], kind: int):
        self.start = start
        self.target = target
        self.segments = segments
        self.kind = kind
        self.end = segments[-1].t1 if segments else start

    @classmethod
    def hold(cls, t: float, x: float) -> Trajectory:
        return cls(t, x, [], PROFILE_STEP)

    def at(self, t: float) -> tuple[float, float]:
        """(position, velocity) at time ``t``."""
        if t >= self.end:
            return self.target, 0.0
        for seg in self.segments:
            if t < seg.t1:
                return seg.at(max(t, seg.t0))
        return self.target, 0.0

    def first_crossing(self, lo: float, hi: float) -> tuple[float, float] | None:
        """The first (time, bound) at which the path leaves [lo, hi], if it does.

        Every segment the planner makes is monotonic, so one root per segment suffices.
        """
        for seg in self.segments:
            x1 = seg.x1
            for bound, outside in ((hi, x1 > hi + _EPS), (lo, x1 < lo - _EPS)):
                if outside:
                    return _root(seg, bound), bound
        return None


def _root(seg: Segment, bound: float) -> float:
    """Earliest time in the segment at which it reaches ``bound``."""
    d = bound - seg.x0
    if abs(seg.a) < 1e-12:
        return seg.t0 + (d / seg.v0 if seg.v0 else 0.0)
    disc = seg.v0 * seg.v0 + 2.0 * seg.a * d
    disc = math.sqrt(max(disc, 0.0))
    roots = [(-seg.v0 + disc) / seg.a, (-seg.v0 - disc) / seg.a]
    valid = [r for r in roots if -_EPS <= r <= seg.t1 - seg.t0 + _EPS]
    return seg.t0 + max(0.0, min(valid) if valid else 0.0)


def plan(t0: float, x0: float, v0: float, target: float, vmax: float, amax: float,
         kind: int | None = None) -> Trajectory:
    """Plan a move to ``target`` from position ``x0`` and velocity ``v0`` (tick, tick/s).

    ``amax`` is the acceleration (tick/s^2, ``math.inf`` for a rectangular profile: the
    velocity jumps) and ``vmax`` the top speed (tick/s). ``kind`` overrides the profile kind
    reported in Moving Status (the step profile is rectangular at Velocity Limit).
    """
    if vmax <= 0 or (target == x0 and v0 == 0):
        return Trajectory.hold(t0, x0 if vmax <= 0 else target)
    segs: list[Segment] = []
    if math.isinf(amax):
        dur = abs(target - x0) / vmax
        if dur > 0:
            segs.append(Segment(t0, t0 + dur, x0, math.copysign(vmax, target - x0), 0.0))
        return Trajectory(t0, target, segs, PROFILE_RECTANGULAR if kind is None else kind)
    reached_vmax = _plan_finite(segs, t0, x0, v0, target, vmax, amax)
    if kind is None:
        kind = PROFILE_TRAPEZOIDAL if reached_vmax else PROFILE_TRIANGULAR
    return Trajectory(t0, target, segs, kind)


def _plan_finite(segs: list[Segment], t: float, x: float, v: float, target: float,
                 vmax: float, a: float) -> bool:
    """Append segments taking (x, v) to rest at target; True if the cruise speed was reached."""
    reached = False
    for _ in range(6):  # each pass removes one obstacle; a from-rest move needs one
        d = target - x
        s = 1.0 if d > 0 or (d == 0 and v < 0) else -1.0
        u = s * v                       # speed towards the target
        rem = abs(d)
        if u < -_EPS:                   # moving away: brake to rest first
            t, x, v = _append(segs, t, x, v, s * a, -u / a)
            continue
        if u > _EPS and u * u / (2 * a) > rem + 1e-7:   # cannot stop in time: brake, overshoot
            t, x, v = _append(segs, t, x, v, -s * a, u / a)
            continue
        if u > vmax + _EPS:             # faster than allowed: brake to vmax
            t, x, v = _append(segs, t, x, v, -s * a, (u - vmax) / a)
            continue
        u = max(u, 0.0)
        peak2 = a * rem + 0.5 * u * u
        if peak2 <= vmax * vmax:
            # Within the braking tolerance above, u may exceed the apex: just brake from u.
            peak = max(math.sqrt(peak2), u)
            t, x, v = _append(segs, t, x, v, s * a, (peak - u) / a)
        else:
            reached = True
            peak = vmax
            t, x, v = _append(segs, t, x, v, s * a, (vmax - u) / a)
            cruise = rem - (vmax * vmax - u * u) / (2 * a) - vmax * vmax / (2 * a)
            t, x, v = _append(segs, t, x, v, 0.0, max(cruise, 0.0) / vmax)
        t, x, v = _append(segs, t, x, v, -s * a, peak / a)
        break
    return reached


def _append(segs: list[Segment], t: float, x: float, v: float, a: float,
            dur: float) -> tuple[float, float, float]:
    if dur <= 0:
        return t, x, v
    seg = Segment(t, t + dur, x, v, a)
    segs.append(seg)
    x1, v1 = seg.at(seg.t1)
    return seg.t1, x1, v1


@dataclass(frozen=True)
class Profile:
    """What the servo's registers say about the next move, already resolved to SI ticks."""

    vmax: float      # tick/s
    amax: float      # tick/s^2, inf = rectangular
    kind: int | None = None
    time_based: bool = False
    t3: float = 0.0  # s, time-based only
    t1: float = 0.0  # s, time-based only


def velocity_profile(velocity: int, acceleration: int, velocity_limit: int) -> Profile:
    """Velocity-based profile: Profile Velocity is capped at Velocity Limit; 0 means none."""
    if velocity == 0:
        return Profile(velocity_limit * VELOCITY_UNIT, math.inf, PROFILE_STEP)
    v = min(velocity, velocity_limit) * VELOCITY_UNIT
    a = acceleration * ACCELERATION_UNIT if acceleration else math.inf
    return Profile(v, a)


def time_profile(velocity: int, acceleration: int, velocity_limit: int) -> Profile:
    """Time-based profile (Drive Mode bit 2): t3 = Profile Velocity ms, t1 = Profile
    Acceleration ms capped at t3 / 2. Profile Velocity 0 means no profile (a step)."""
    if velocity == 0:
        return Profile(velocity_limit * VELOCITY_UNIT, math.inf, PROFILE_STEP)
    t3 = velocity / 1000.0
    t1 = min(acceleration, velocity / 2.0) / 1000.0
    return Profile(0.0, 0.0, None, True, t3, t1)


class Joint:
    """The horn of one servo in its own frame of ticks, between two hard stops.

    With torque off it rests where it was left (or where ``nudge`` puts it). With torque on
    it follows a ``Trajectory``; reaching a stop it stops there, pushing if the goal lies
    beyond. ``advance(t)`` must be called with non-decreasing times before ``state(t)``.
    """

    def __init__(self, position: float, lo: float = -math.inf, hi: float = math.inf):
        self.lo, self.hi = lo, hi
        self.torque = False
        self.traj = Trajectory.hold(0.0, min(max(position, lo), hi))
        self.push: tuple[float, float] | None = None   # (since, bound) while pushing
        self._crossing: tuple[float, float] | None = None

    # -- queries -------------------------------------------------------------------
    def state(self, t: float) -> tuple[float, float]:
        """(position, velocity) at ``t`` (after ``advance(t)``)."""
        if self.push is not None:
            return self.push[1], 0.0
        x, v = self.traj.at(t)
        return min(max(x, self.lo), self.hi), v

    def profile_ongoing(self, t: float) -> bool:
        return self.torque and self.push is None and t < self.traj.end

    @property
    def arrival(self) -> float:
        """Clock time at which the present profile ends (the e-manual's t3)."""
        return self.traj.end

    def push_direction(self) -> int:
        if self.push is None:
            return 0
        return 1 if self.traj.target > self.push[1] else -1

    # -- events --------------------------------------------------------------------
    def next_event(self) -> float | None:
        return self._crossing[0] if self._crossing is not None else None

    def advance(self, t: float) -> None:
        """Handle meeting a hard stop, if that happened by ``t``."""
        while self._crossing is not None and self._crossing[0] <= t:
            tc, bound = self._crossing
            self._crossing = None
            target = self.traj.target
            if (bound == self.hi and target > bound) or (bound == self.lo and target < bound):
                self.push = (tc, bound)
            else:
                # An overshoot met the stop while reversing: start again from rest there.
                self._follow(plan(tc, bound, 0.0, target, self._last_profile.vmax,
                                  self._last_profile.amax, self.traj.kind))

    # -- commands ------------------------------------------------------------------
    def release(self, t: float) -> None:
        """Torque off: the horn stays where it is now (no coasting is modelled)."""
        x, _ = self.state(t)
        self.torque = False
        self.push = None
        self._crossing = None
        self.traj = Trajectory.hold(t, x)

    def hold(self, t: float) -> None:
        """Torque on (or a stop): hold the present position."""
        x, _ = self.state(t)
        self.torque = True
        self.push = None
        self._crossing = None
        self.traj = Trajectory.hold(t, x)

    def move_to(self, t: float, target: float, profile: Profile,
                start: tuple[float, float] | None = None) -> None:
        """Plan a move to ``target`` from the present state, or from ``start`` (x, v)."""
        x, v = self.state(t) if start is None else start
        self.push = None
        self._last_profile = profile
        if profile.time_based:
            d = abs(target - x)
            span = profile.t3 - profile.t1
            if d == 0 or span <= 0:
                traj = Trajectory.hold(t, target)
            elif profile.t1 <= 0:
                traj = plan(t, x, v, target, d / span, math.inf)
            else:
                peak = d / span
                self._last_profile = Profile(peak, peak / profile.t1)
                traj = plan(t, x, v, target, peak, peak / profile.t1)
        else:
            traj = plan(t, x, v, target, profile.vmax, profile.amax, profile.kind)
        self._follow(traj)

    def rest_at(self, t: float, x: float) -> None:
        """Rest at ``x`` from ``t`` on (torque and stops unchanged; nothing is clamped)."""
        self.push = None
        self._crossing = None
        self.traj = Trajectory.hold(t, x)

    def nudge(self, delta: float) -> float:
        """Move the resting horn by hand (torque off); the stops still bound it."""
        x = min(max(self.traj.target + delta, self.lo), self.hi)
        self.traj = Trajectory.hold(self.traj.start, x)
        return x

    def set_bounds(self, lo: float, hi: float) -> None:
        self.lo, self.hi = lo, hi
        x = min(max(self.traj.target, lo), hi)
        self.traj = Trajectory.hold(self.traj.start, x)

    def _follow(self, traj: Trajectory) -> None:
        self.traj = traj
        self._crossing = traj.first_crossing(self.lo, self.hi)

    _last_profile = Profile(0.0, math.inf)
