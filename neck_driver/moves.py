"""Planning a move of both joints: the profile registers each gets, and when both arrive.

Given each joint's caps and distance and an optional peak velocity or duration (checked:
``LimitError``, nothing sent), both joints arrive together; a joint still moving when the
goal changes always gets its max_acceleration, so it never brakes softer than the profile
it was on (``docs/design.md``, Driver: moves of both joints). Pure: no bus, no clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from . import profile as prof
from . import trajectory as tr
from .errors import LimitError
from .units import RAD_PER_TICK, RAD_S_PER_VELOCITY_UNIT, velocity_cap_units

Registers = dict[str, tuple[int, int]]  # joint -> (Profile Acceleration, Profile Velocity)


@dataclass(frozen=True)
class JointCaps:
    """A joint's motion limits, in SI and in register units."""

    name: str
    servo_id: int
    max_velocity: float       # rad/s
    max_acceleration: float   # rad/s^2
    v_cap: int                # velocity units of max_velocity (= Velocity Limit written)
    a_cap: int                # acceleration units of max_acceleration
    timing_excess_s: float = 0.0


def _positive(value) -> bool:
    return (not isinstance(value, bool) and isinstance(value, (int, float))
            and math.isfinite(value) and value > 0)


def check_request(caps: dict[str, JointCaps], velocity, duration) -> None:
    if velocity is not None and duration is not None:
        raise LimitError("give velocity or duration, not both")
    if velocity is not None:
        if not _positive(velocity):
            raise LimitError(f"velocity {velocity!r} must be a positive number of rad/s",
                             allowed=(0.0, min(c.max_velocity for c in caps.values())))
        for c in caps.values():
            if velocity > c.max_velocity:
                raise LimitError(f"velocity {velocity:g} rad/s exceeds the {c.name} joint's "
                                 f"max_velocity {c.max_velocity:g} rad/s", servo_id=c.servo_id,
                                 joint=c.name, value=velocity, allowed=(0.0, c.max_velocity))
    if duration is not None and not _positive(duration):
        raise LimitError(f"duration {duration!r} must be a positive number of seconds",
                         allowed=(0.0, math.inf))


def plan_move(mode: str, caps: dict[str, JointCaps], dist: dict[str, int],
              velocity: float | None = None, duration: float | None = None
              ) -> tuple[Registers, float]:
    """Registers per joint and the arrival delay in ms (timing excess included)."""
    check_request(caps, velocity, duration)
    if mode == prof.TIME_BASED:
        regs = _time_based(caps, dist, velocity, duration)
    else:
        regs = _velocity_based(caps, dist, velocity, duration)
    t_ms = 0.0
    for n, c in caps.items():
        if dist[n]:
            a, v = regs[n]
            t = prof.arrival_ms(mode, dist[n], v, a, velocity_limit=c.v_cap)
            t_ms = max(t_ms, t + c.timing_excess_s * 1000.0)
    return regs, t_ms


def _velocity_based(caps, dist, velocity, duration) -> Registers:
    lim = {n: (c.a_cap, velocity_cap_units(velocity) if velocity else c.v_cap)
           for n, c in caps.items()}
    if duration is not None:
        want = duration * 1000.0
        regs = {}
        for n, c in caps.items():
            a, vmax = lim[n]
            fastest = prof.velocity_profile_ms(dist[n], vmax, a)
            # No move is slower than V = A = 1: asking longer gets that one (and a huge
            # duration would overflow the arithmetic).
            slowest = prof.velocity_profile_ms(dist[n], 1, 1) if dist[n] else want
            r = prof.velocity_profile_for_duration(dist[n], min(want, slowest), a)
            if fastest > want + 0.5 or r is None:
                raise LimitError(f"the {n} joint needs at least {fastest / 1000:.3f} s for "
                                 f"this move at its max_velocity and max_acceleration",
                                 servo_id=c.servo_id, joint=n, value=duration,
                                 allowed=(fastest / 1000.0, math.inf))
            regs[n] = (r.acceleration, min(r.velocity, vmax))
        return regs
    times = {n: prof.velocity_profile_ms(dist[n], lim[n][1], lim[n][0]) for n in caps}
    slow = max(caps, key=lambda n: times[n])
    regs = {slow: lim[slow]}
    a_s, v_s = lim[slow]
    for n in caps:
        if n == slow:
            continue
        k = dist[n] / dist[slow] if dist[slow] else 1.0
        a, v = max(1, round(a_s * k)), max(1, round(v_s * k))
        ok = a <= lim[n][0] and v <= lim[n][1]
        t = prof.velocity_profile_ms(dist[n], v, a) if ok else math.inf
        if abs(t - times[slow]) > 0.01 * times[slow] + 1.0:
            # Too hard for this joint's caps, or small registers rounded too coarsely:
            # fit the slower joint's time directly instead of its shape.
            r = prof.velocity_profile_for_duration(dist[n], times[slow], lim[n][0])
            if r is not None and r.velocity <= lim[n][1]:
                t_fit = prof.velocity_profile_ms(dist[n], r.velocity, r.acceleration)
                if abs(t_fit - times[slow]) < abs(t - times[slow]):
                    a, v, ok = r.acceleration, r.velocity, True
            if not ok:
                a, v = lim[n]
        regs[n] = (a, v)
    return regs


def _time_based(caps, dist, velocity, duration) -> Registers:
    rad = {n: dist[n] * RAD_PER_TICK for n in caps}
    vel = {n: velocity or c.max_velocity for n, c in caps.items()}
    if duration is None:
        duration = max(prof.move_time(rad[n], vel[n], c.max_acceleration)
                       for n, c in caps.items())
    regs = {}
    for n, c in caps.items():
        r = prof.time_profile_for_duration(rad[n], duration, c.max_acceleration)
        if r and rad[n]:
            span = (r.velocity - r.acceleration) / 1000.0
            peak = rad[n] / span if span > 0 else math.inf   # a duration under 1 ms
        else:
            peak = 0.0
        # 1 % slack: t1 and t3 are whole milliseconds
        if r is None or peak > vel[n] * 1.01 + 1e-9:
            fastest = prof.move_time(rad[n], vel[n], c.max_acceleration)
            why = (f"needs at least {fastest:.3f} s for this move at its velocity and "
                   f"acceleration limits" if duration * 1000.0 <= prof.TIME_REGISTER_MAX else
                   f"cannot take longer than {prof.TIME_REGISTER_MAX / 1000.0:.3f} s under a "
                   f"time-based profile")
            raise LimitError(f"the {n} joint {why}", servo_id=c.servo_id,
                             joint=n, value=duration,
                             allowed=(fastest, prof.TIME_REGISTER_MAX / 1000.0))
        regs[n] = (r.acceleration, r.velocity)
    return regs


# ---------------------------------------------------------------------------------------
# Moves that start while a joint still moves

@dataclass(frozen=True)
class MovePlan:
    """Registers per joint, the arrival delay in ms (timing excess included) and each joint's
    predicted motion (``profile.Shape``, in its own frame)."""

    registers: Registers
    arrival_ms: float
    shapes: dict[str, tr.Shape]


def plan(mode: str, caps: dict[str, JointCaps], dist: dict[str, float],
         speed: dict[str, float] | None = None, velocity: float | None = None,
         duration: float | None = None, spread: dict[str, float] | None = None) -> MovePlan:
    """Plan a move of every joint in ``caps`` to a goal ``dist[n]`` ticks away.

    ``speed`` holds the present velocity towards its goal (tick/s, negative = away from it)
    of each joint still moving; joints not in it are at rest, and their distance counts in
    whole ticks. With no moving joint this is ``plan_move`` exactly. ``spread`` says how far
    (ticks) a moving joint's horn may be from where ``dist`` counts from: a time-based
    profile then brakes at max_acceleration even if the servo sees the goal that much closer.
    """
    if not speed:
        whole = {n: int(round(dist[n])) for n in caps}
        at_rest, t_ms = plan_move(mode, caps, whole, velocity, duration)
        return MovePlan(at_rest, t_ms, {n: _rest_shape(mode, c, whole[n], at_rest[n])
                                        for n, c in caps.items()})
    check_request(caps, velocity, duration)
    regs: Registers = {}
    shapes: dict[str, tr.Shape] = {}
    for n, u in speed.items():
        regs[n], shapes[n] = _moving(mode, caps[n], float(dist[n]), u, velocity, duration,
                                     (spread or {}).get(n, 0.0))
    rest = {n: c for n, c in caps.items() if n not in speed}
    if rest:
        whole = {n: int(round(dist[n])) for n in rest}
        r_regs, t_rest = plan_move(mode, rest, whole, velocity, duration)
        t_moving = max(sh.duration for sh in shapes.values()) * 1000.0
        if duration is None and t_rest < t_moving and any(whole.values()):
            # Arrive with the moving joints rather than before them, if the caps allow.
            try:
                r_regs = plan_move(mode, rest, whole, velocity, t_moving / 1000.0)[0]
            except LimitError:
                pass
        for n, c in rest.items():
            regs[n] = r_regs[n]
            shapes[n] = _rest_shape(mode, c, whole[n], r_regs[n])
    t_ms = 0.0
    for n, c in caps.items():
        sh = shapes[n]
        if sh.duration > 0 or n in speed:
            t_ms = max(t_ms, sh.duration * 1000.0 + c.timing_excess_s * 1000.0)
    return MovePlan(regs, t_ms, shapes)


def _rest_shape(mode: str, c: JointCaps, d: int, reg: tuple[int, int]) -> tr.Shape:
    if d == 0:
        return tr.REST
    return tr.register_shape(mode, d, 0.0, reg[1], reg[0], velocity_limit=c.v_cap)


def _moving(mode: str, c: JointCaps, d: float, u: float, velocity: float | None,
            duration: float | None, spread: float = 0.0) -> tuple[tuple[int, int], tr.Shape]:
    """Registers and motion of a joint moving at ``u`` tick/s towards a goal ``d`` ticks away:
    full acceleration, the peak speed asked for (or that meets ``duration``). Time-based,
    the acceleration is the servo's D / ((t3 - t1) t1) for the distance D it sees: it is
    planned for D = d - ``spread``, so no horn within ``spread`` of ``d`` brakes softer."""
    vel = velocity or c.max_velocity
    if mode == prof.TIME_BASED:
        a_t = c.max_acceleration / RAD_PER_TICK / 1e6          # tick/ms^2
        near = max(d - spread, 0.0)

        def make(peak_rad_s: float):
            t1, t3 = _time_registers(c, d, a_t, peak_rad_s / RAD_PER_TICK / 1000.0, near)
            return (t1, t3), tr.register_shape(mode, d, u, t3, t1, velocity_limit=c.v_cap)
    else:
        def make(peak_rad_s: float):
            v = max(1, min(c.v_cap, math.floor(peak_rad_s / RAD_S_PER_VELOCITY_UNIT + 1e-9)))
            return (c.a_cap, v), tr.register_shape(mode, d, u, v, c.a_cap,
                                                     velocity_limit=c.v_cap)
    reg, shape = make(vel)
    if duration is None:
        return reg, shape
    want = duration
    if shape.duration > want + 0.0005:
        way = "away from" if u < 0 else "towards"
        raise LimitError(f"the {c.name} joint, moving at {abs(u) * RAD_PER_TICK:.2f} rad/s "
                         f"{way} its goal, needs at least {shape.duration:.3f} s for this "
                         f"move at its max_velocity and max_acceleration", servo_id=c.servo_id,
                         joint=c.name, value=duration, allowed=(shape.duration, math.inf))
    # The slowest peak speed that still arrives in time: arrival falls as the peak rises.
    lo, hi = 0.0, vel
    best = (abs(shape.duration - want), reg, shape)
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if mid < RAD_S_PER_VELOCITY_UNIT * 0.5 or hi - lo < 1e-4 * vel:
            break
        try:
            r, sh = make(mid)
        except LimitError:
            lo = mid
            continue
        if abs(sh.duration - want) < best[0]:
            best = (abs(sh.duration - want), r, sh)
        if sh.duration > want:
            lo = mid
        else:
            hi = mid
    return best[1], best[2]


def _time_registers(c: JointCaps, d: float, a_t: float, peak_t: float,
                    near: float | None = None) -> tuple[int, int]:
    """Time-based (t1, t3) in ms for a joint ``d`` ticks from its goal, whose derived
    acceleration near / ((t3 - t1) t1) is ``a_t`` tick/ms^2 rounded up (never softer) and peak
    d / (t3 - t1) at most ``peak_t`` tick/ms (1 % slack for the whole milliseconds).
    ``near`` (default ``d``) is the closest the servo may see the goal."""
    need = (d if near is None else near) / a_t   # (t3 - t1) * t1 in ms^2 at exactly a_t
    if need < 1.0:
        # A few thousandths of a tick away (or maybe, as the servo sees it): no whole-ms
        # profile brakes that hard. t1 = 0 is the rectangular profile (the servo stops at
        # once and creeps the rest of the way).
        return 0, max(1, min(prof.TIME_REGISTER_MAX, math.ceil(d / peak_t - 1e-9)))
    top = max(1, math.floor(min(math.sqrt(need), peak_t / a_t) + 1e-9))
    best = None
    for t1 in range(top, 0, -1):
        # span * t1 <= need: the derived acceleration is a_t or a little more
        span = math.floor(need / t1 + 1e-9)
        if span >= t1 and d / span <= peak_t * 1.01 and (best is None or span * t1 > best[0]):
            best = (span * t1, t1, span)
        if best is not None and t1 <= top - 3:
            break   # a few candidates below the ideal t1 suffice to round well
    if best is None:
        # A peak below a_t * 1 ms (a few hundredths of a rad/s) takes sub-ms t1: brake no
        # softer and cruise a little faster than asked.
        t1, span = 1, math.floor(need + 1e-9)
    else:
        _, t1, span = best
    if t1 + span > prof.TIME_REGISTER_MAX:
        raise LimitError(f"the {c.name} joint cannot take longer than "
                         f"{prof.TIME_REGISTER_MAX / 1000.0:.3f} s under a time-based profile",
                         servo_id=c.servo_id, joint=c.name,
                         allowed=(0.0, prof.TIME_REGISTER_MAX / 1000.0))
    return t1, t1 + span
