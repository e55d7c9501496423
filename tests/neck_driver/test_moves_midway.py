"""Moves commanded while the head still moves: no overshoot, no limit crossed, right arrival.

A goal written mid-move makes the servo re-plan from its present position *and velocity*
(the e-manual's "Velocity Override"; the emulator models it, ``fake.motion``). The driver
once planned every move as if from rest: the shorter joint of the new plan got its Profile
Acceleration scaled far down to arrive with the other, so a joint still moving fast braked
gently and swung far past its goal (beyond the joint limits), seconds later than predicted.

Each case: a first move, then, before it ends, a new goal that reverses or shortens the fast
joint's move (sometimes a third one). The head's trajectory, sampled through ``Neck.state()``
every few ms of simulated time, must stay within (a) the span of the start position and the
goals (a small tolerance: Present Position is whole ticks) and (b) the joint limits, and
(c) the arrival ``move_to`` returns must be the emulator's. On the motor model (a) and (b)
allow for the In-Position window and (c) does not hold: the servo re-plans from where its
lagging horn is, which the host does not know (``slack`` in tests/conftest.py); the
arrivals of single re-plans are then checked within the settle slack.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

from neck_driver import profile as prof
from neck_driver import protocol as p
from neck_driver import trajectory as tr
from neck_driver.config import default_config
from neck_driver.control_table import Reg
from neck_driver.errors import LimitError
from neck_driver.fake import EmulatedServo
from neck_driver.fake.motion import plan as emulated_plan
from neck_driver.neck import Neck
from neck_driver.units import RAD_PER_TICK

RANGE_TOL = 2 * RAD_PER_TICK      # rad: Present Position is whole ticks
LIMIT_TOL = RAD_PER_TICK
ARRIVAL_TOL = 0.003               # s


def _cfg(profile="velocity", **pan_changes):
    cfg = default_config()
    return dataclasses.replace(cfg, pan=dataclasses.replace(cfg.pan, **pan_changes),
                               bus=dataclasses.replace(cfg.bus, profile=profile))


def _sample(neck, clock, until, trace, step):
    t = clock.now()
    while t < until:
        clock.set(max(t, clock.now()))
        trace.append(neck.state())
        t += step


def _run(emulated, cfg, goals, times, *, velocity=None, durations=None, start=None,
         step=0.002, poll=True):
    """Command ``goals[0]``, then ``goals[k]`` at ``times[k - 1]`` s after the first command,
    sampling every ``step`` s (before the last command too if ``poll``). Returns (trace,
    start pose, goals accepted, predicted arrival, emulated arrival, final state). A goal
    refused (``LimitError``: a duration it cannot meet) must have sent nothing."""
    url, fake, clock = emulated()
    durations = durations or [None] * len(goals)
    with Neck.connect(url, cfg, clock=clock) as neck:
        if start is not None:
            neck.move_to(*start)
            neck.wait()
        t0 = clock.now()
        begin = tuple(cfg.joint(n).units.to_rad(fake.servo(cfg.joint(n).id).get(
            Reg.PRESENT_POSITION)) for n in ("pan", "tilt"))
        trace, accepted, arrival = [], [], clock.now()
        for k, goal in enumerate(goals):
            if k:
                if poll:
                    _sample(neck, clock, t0 + times[k - 1], trace, step)
                clock.set(max(t0 + times[k - 1], clock.now()))
            n = len(fake.history)
            try:
                arrival = neck.move_to(*goal, velocity=velocity, duration=durations[k])
            except LimitError:
                assert len(fake.history) == n, "a refused move sent something"
                continue
            accepted.append(goal)
            sent = [h.instruction.instruction for h in list(fake.history)[n:]]
            if cfg.bus.profile == "velocity":
                # one Sync Write, no read: a mid-move command costs no extra round trip
                assert sent == [p.SYNC_WRITE]
            else:
                # time-based: one state read first while a joint may move (the servo plans
                # from where its horn is), at rest none
                assert sent in ([p.SYNC_WRITE], [p.FAST_SYNC_READ, p.SYNC_WRITE],
                                [p.SYNC_READ, p.SYNC_WRITE])
        _sample(neck, clock, max(arrival, clock.now()) + 0.5, trace, step)
        emulated_arrival = max(fake.servo(i).arrival_time for i in (1, 2))
        _sample(neck, clock, max(arrival, emulated_arrival) + 0.3, trace, step)
        final = neck.state()
    return trace, begin, accepted, arrival, emulated_arrival, final


def _check(cfg, trace, start, goals, arrival, emulated_arrival, final, arrival_tol,
           slack):
    for k, name in enumerate(("pan", "tilt")):
        span = [start[k]] + [g[k] for g in goals]
        lo, hi = min(span), max(span)
        seen = [s.position[k] for s in trace]
        low, high = min(seen), max(seen)
        joint = cfg.joint(name)
        # (b) never beyond the joint limits
        assert joint.min - LIMIT_TOL - slack.rest_rad <= low \
            and high <= joint.max + LIMIT_TOL + slack.rest_rad, \
            f"{name} left its limits [{joint.min}, {joint.max}]: reached [{low:.4f}, {high:.4f}]"
        # (a) never beyond the span of the start and the goals
        assert lo - RANGE_TOL - slack.rest_rad <= low and high <= hi + RANGE_TOL + slack.rest_rad, \
            f"{name} overshot: went over [{low:.4f}, {high:.4f}], span [{lo:.4f}, {hi:.4f}]"
        if goals:
            assert final.position[k] == pytest.approx(goals[-1][k],
                                                      abs=RAD_PER_TICK + slack.rest_rad)
    assert not final.moving
    if goals:
        # (c) the arrival move_to predicted is the emulated servo's
        assert arrival == pytest.approx(emulated_arrival, abs=arrival_tol) \
            or not slack.exact_replan, \
            f"predicted arrival {arrival:.4f} s, emulated {emulated_arrival:.4f} s"


CASES = {
    # pan runs long and fast; mid-move it gets a goal just ahead (too close to stop at
    # full speed) while tilt gets the long move: pan becomes the "shorter" joint
    "shorten": ([(1.8, 0.1), (1.3, -1.2)], [0.7], {}),
    "shorten_early": ([(1.8, 0.1), (0.9, -1.2)], [0.5], {}),
    # pan reverses mid-move while tilt moves a little further
    "reverse": ([(1.8, 0.1), (0.6, 0.5)], [0.6], {}),
    # tilt runs up towards its upper limit (0.6); mid-move it is sent back a little while
    # pan starts a long move: tilt must not swing past 0.6 (the report: +1.05 rad)
    "towards_limit": ([(0.1, 0.6), (1.5, 0.3)], [0.7], {"start": (0.0, -1.2)}),
    # a user's velocity, two interruptions (the second while still braking)
    "twice": ([(-1.8, 0.0), (-0.5, -1.0), (0.2, 0.5)], [0.7, 0.9], {"velocity": 1.5}),
    # the fast joint keeps its goal, the other changes
    "same_goal": ([(1.5, 0.0), (1.5, -1.0)], [0.3], {}),
    # interrupted while still accelerating, back towards the start
    "early": ([(1.0, 0.4), (0.0, 0.0)], [0.1], {}),
    # no state() read at all between the commands: the driver knows only what it sent
    "unpolled": ([(1.8, 0.1), (1.3, -1.2)], [0.7], {"poll": False}),
    # a duration asked of a move sent mid-move
    "duration": ([(1.8, 0.1), (0.6, -0.5)], [0.6], {"durations": [None, 2.5]}),
}


@pytest.mark.parametrize("profile", ["velocity", "time"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_a_goal_sent_mid_move_neither_overshoots_nor_mispredicts(emulated, profile, case, slack):
    goals, times, kwargs = CASES[case]
    cfg = _cfg(profile)
    trace, start, accepted, arrival, emulated_arrival, final = _run(emulated, cfg, goals,
                                                                    times, **kwargs)
    assert accepted == goals
    _check(cfg, trace, start, goals, arrival, emulated_arrival, final, ARRIVAL_TOL, slack)


@pytest.mark.parametrize("profile", ["velocity", "time"])
def test_a_reversed_joint_with_a_zero_offset(emulated, profile, slack):
    cfg = _cfg(profile, reverse=True, zero_offset=150, min=-1.5, max=1.5)
    goals = [(1.5, 0.1), (1.0, -1.2), (-0.2, 0.0)]
    trace, start, accepted, arrival, emulated_arrival, final = _run(
        emulated, cfg, goals, [0.6, 0.8])
    _check(cfg, trace, start, goals, arrival, emulated_arrival, final, ARRIVAL_TOL, slack)


def test_the_reported_repro_arrives_when_predicted(emulated, slack):
    # The report: 7.7 s against 0.6 s predicted. Here: pan at full speed, 0.75 rad out,
    # sent to 0.9 (too close to stop at full acceleration) while tilt gets a long move.
    # Before the fix: 6.9 s against 0.88 s, and pan swung to 2.06 rad (max 1.9).
    trace, start, accepted, arrival, emulated_arrival, final = _run(
        emulated, _cfg(), [(1.8, 0.1), (0.9, -1.2)], [0.5], poll=False)
    assert emulated_arrival < 0.5 + 1.5
    assert arrival == pytest.approx(emulated_arrival, abs=ARRIVAL_TOL + slack.settle_s)
    assert max(s.pan.position for s in trace) <= 1.8


def test_a_duration_a_moving_joint_cannot_meet_is_refused(emulated, slack):
    url, fake, clock = emulated()
    with Neck.connect(url, clock=clock) as neck:
        neck.move_to(1.8, 0.0)
        clock.advance(0.6)
        n = len(fake.history)
        with pytest.raises(LimitError, match="pan joint, moving at 1.99 rad/s away from its goal"):
            neck.move_to(-1.0, 0.0, duration=0.5)   # it needs 0.25 s just to stop
        assert len(fake.history) == n
        arrival = neck.move_to(-1.0, 0.0, duration=2.0)
        assert arrival - clock.now() == pytest.approx(2.0, abs=0.02)
        assert arrival == pytest.approx(fake.servo(1).arrival_time,
                                        abs=ARRIVAL_TOL + slack.settle_s)


@pytest.mark.parametrize("profile", ["velocity", "time"])
def test_stop_mid_move_then_a_new_goal(emulated, profile, slack):
    url, fake, clock = emulated()
    with Neck.connect(url, _cfg(profile), clock=clock) as neck:
        neck.move_to(1.8, 0.0)
        clock.advance(0.5)
        held = neck.stop()
        # stop() holds where it read the head: a joint still moving brakes and comes back
        assert neck.arrival == pytest.approx(fake.servo(1).arrival_time, abs=ARRIVAL_TOL + slack.settle_s)
        clock.advance(0.05)     # still braking
        arrival = neck.move_to(held.pan.position - 0.05, -1.0)
        assert arrival == pytest.approx(max(fake.servo(i).arrival_time for i in (1, 2)),
                                        abs=ARRIVAL_TOL + slack.settle_s)
        trace = []
        _sample(neck, clock, arrival + 0.3 + slack.settle_s, trace, 0.002)
        assert max(s.pan.position for s in trace) <= 1.8
        assert trace[-1].pan.position == pytest.approx(held.pan.position - 0.05,
                                                       abs=RAD_PER_TICK + slack.rest_rad)


def test_at_rest_moves_are_still_synchronised(emulated, slack):
    url, fake, clock = emulated()
    with Neck.connect(url, clock=clock) as neck:
        a1 = neck.move_to(1.0, 0.3)
        clock.set(a1 + 0.01)
        a2 = neck.move_to(-0.5, -0.2)
        ends = [fake.servo(i).arrival_time for i in (1, 2)]
        assert max(ends) == pytest.approx(a2, abs=ARRIVAL_TOL + slack.settle_s)
        assert abs(ends[0] - ends[1]) < 0.03 * (a2 - clock.now()) + 0.003
        # the shorter joint kept its scaled acceleration: same normalised trajectory
        assert fake.servo(2).get(Reg.PROFILE_ACCELERATION) < \
            fake.servo(1).get(Reg.PROFILE_ACCELERATION)


def test_a_time_based_reversal_sent_to_a_lagging_horn_stays_in_range(emulated, slack):
    # Found by the random test below on the motor model: tilt runs down at 1.9 rad/s when
    # it is sent back up 80 ticks from where the host's plan puts it - 7 ticks from where
    # the lagging horn is. A time-based profile takes its acceleration from the distance
    # the servo sees: planned from the host's estimate it brakes about eleven times too
    # gently and swings to -2.53 rad, far past its -1.3 limit. Planned from a fresh read
    # of the horn (the driver's rule for time-based goals that may reach a joint moving),
    # it stays in range.
    goals = [(0.885, 0.30174913548574334), (0.3394015285736107, -0.4543509780838927),
             (0.0, -0.08380274707728574)]
    cfg = _cfg("time")
    trace, start, accepted, arrival, emulated_arrival, final = _run(
        emulated, cfg, goals, [0.724689188603413, 1.1051697710876334], poll=False)
    _check(cfg, trace, start, accepted, arrival, emulated_arrival, final, ARRIVAL_TOL, slack)


def test_a_time_based_goal_reads_the_joints_first_only_while_they_may_move(emulated):
    url, fake, clock = emulated()
    with Neck.connect(url, _cfg("time"), clock=clock) as neck:
        neck.move_to(1.0, 0.3)
        clock.advance(0.3)
        n = len(fake.history)
        neck.move_to(0.2, -0.3)
        sent = [h.instruction.instruction for h in list(fake.history)[n:]]
        assert sent[-1] == p.SYNC_WRITE and len(sent) == 2
        assert sent[0] in (p.FAST_SYNC_READ, p.SYNC_READ)
        neck.wait()
        n = len(fake.history)
        neck.move_to(0.5, 0.0)   # seen at rest: planned from rest, nothing read
        assert [h.instruction.instruction for h in list(fake.history)[n:]] == [p.SYNC_WRITE]


# -- the driver's model of a re-planned profile, against the emulator's -------------------

@settings(max_examples=300, deadline=None)
@given(d=st.floats(0.0, 3000.0), u=st.floats(-1500.0, 1500.0),
       vmax=st.floats(5.0, 1300.0), a=st.floats(50.0, 30000.0))
def test_the_override_model_is_the_emulators(d, u, vmax, a):
    shape = tr.override_shape(d, u, vmax, a)
    traj = emulated_plan(0.0, 0.0, u, d, vmax, a)
    assert shape.duration == pytest.approx(traj.end, rel=1e-9, abs=1e-9)
    motion = tr.Motion(10.0, 100.0, 1, shape)
    for k in range(11):
        t = traj.end * k / 10
        x, v = traj.at(t)
        mx, mv = motion.at(10.0 + t)
        assert mx - 100.0 == pytest.approx(x, abs=1e-6)
        assert mv == pytest.approx(v, abs=1e-6)


def test_the_override_model_from_rest_is_the_e_manuals():
    for d, v, a in ((1024, 100, 20), (300, 83, 21), (5, 83, 21), (2000, 10, 3)):
        shape = tr.register_shape(prof.VELOCITY_BASED, d, 0.0, v, a, velocity_limit=83)
        assert shape.duration * 1000.0 == pytest.approx(
            prof.velocity_profile_ms(d, v, a, velocity_limit=83), rel=1e-9)


# -- random goals, interruption times, velocities and durations ----------------------------

def _poses(cfg):
    return st.tuples(st.floats(cfg.pan.min, cfg.pan.max), st.floats(cfg.tilt.min, cfg.tilt.max))


@settings(max_examples=80, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data(), profile=st.sampled_from(["velocity", "time"]))
def test_random_goals_sent_mid_move_never_overshoot(emulated, data, profile, slack):
    cfg = _cfg(profile)
    goals = data.draw(st.lists(_poses(cfg), min_size=2, max_size=3), label="goals")
    # interruption k comes after a fraction of the time the previous move needs from rest
    fractions = data.draw(st.lists(st.floats(0.02, 1.1), min_size=len(goals) - 1,
                                   max_size=len(goals) - 1), label="fractions")
    velocity = data.draw(st.one_of(st.none(), st.floats(0.3, 2.0)), label="velocity")
    durations = data.draw(st.lists(st.one_of(st.none(), st.none(), st.floats(0.1, 4.0)),
                                   min_size=len(goals), max_size=len(goals)),
                          label="durations")
    if velocity is not None:
        durations = [None] * len(goals)     # one or the other
    poll = data.draw(st.booleans(), label="poll")
    times, t, here = [], 0.0, (0.0, 0.0)
    for goal, f in zip(goals, fractions):
        t += f * max(0.05, math.hypot(goal[0] - here[0], goal[1] - here[1]) / 2.0 + 0.25)
        times.append(t)
        here = goal
    note(f"times {times}")
    trace, start, accepted, arrival, emulated_arrival, final = _run(
        emulated, cfg, goals, times, velocity=velocity, durations=durations, step=0.005,
        poll=poll)
    _check(cfg, trace, start, accepted, arrival, emulated_arrival, final, ARRIVAL_TOL, slack)


# -- random goals at the limits, on the motor model: the horn never leaves them -------------

HORN_TOL_TICKS = 2    # Present Position is whole ticks (measured: the horn stays >= 3.6 inside)


def _limit_goal(joint):
    lo, hi = joint.min, joint.max
    return st.one_of(st.sampled_from([lo, hi, lo + 0.02, hi - 0.02]), st.floats(lo, hi))


@pytest.mark.ideal_only("builds its own motor-model servos")
@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data(), profile=st.sampled_from(["time", "time", "velocity"]))
def test_goals_at_the_limits_sent_mid_move_keep_a_lagging_horn_in_range(emulated, data,
                                                                         profile):
    # XL430s with the camera load on the motor model: the horn lags its profile by tens of
    # ticks at speed. Each goal after the first lands while the head still moves (at a
    # random time): at or near a limit, or a reversal to just behind where the horn is (the
    # servo then sees the goal closer than the host's plan). The emulator's own Present
    # Position, sampled every 5 ms, must stay within each joint's limits but for
    # HORN_TOL_TICKS.
    cfg = _cfg(profile)
    first = data.draw(st.tuples(_limit_goal(cfg.pan), _limit_goal(cfg.tilt)), label="first")
    later = data.draw(st.lists(st.tuples(st.floats(0.05, 0.9),
                                         st.one_of(st.none(), st.floats(0.0, 0.15)),
                                         _limit_goal(cfg.pan), _limit_goal(cfg.tilt)),
                               min_size=1, max_size=2),
                      label="later (gap s, reversal rad or None, limit goals)")
    servos = [EmulatedServo(i, dynamics="motor", load="camera") for i in (1, 2)]
    url, fake, clock = emulated(servos)
    seen = {n: [math.inf, -math.inf] for n in ("pan", "tilt")}

    def horn(n):
        j = cfg.joint(n)
        s = fake.servo(j.id)
        return (j.units.to_rad(s.get(Reg.PRESENT_POSITION)),
                j.units.velocity(s.get(Reg.PRESENT_VELOCITY)))

    def sample(until):
        while clock.now() < until:
            for n in seen:
                x = horn(n)[0]
                seen[n] = [min(seen[n][0], x), max(seen[n][1], x)]
            clock.advance(0.005)

    with Neck.connect(url, cfg, clock=clock) as neck:
        arrival = neck.move_to(*first)
        for gap, back, *at_limits in later:
            sample(clock.now() + gap)
            goal = list(at_limits)
            if back is not None:
                for k, n in enumerate(("pan", "tilt")):
                    x, v = horn(n)
                    j = cfg.joint(n)
                    goal[k] = min(max(x - math.copysign(back, v), j.min), j.max)
            note(f"at {clock.now():.3f} s: goal {goal}")
            arrival = neck.move_to(*goal)
        sample(max(arrival, clock.now()) + 0.5)
    for n, (low, high) in seen.items():
        j = cfg.joint(n)
        tol = HORN_TOL_TICKS * RAD_PER_TICK
        assert j.min - tol <= low and high <= j.max + tol, \
            f"{n} left its limits [{j.min}, {j.max}]: reached [{low:.4f}, {high:.4f}]"
