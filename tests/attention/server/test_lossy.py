"""The server on a lossy line: a lost reply is a missing sample, not a failed cycle.

Every test is the whole stack (``Simulation``: a real Neck on fake:// over emulated servos
on a SimClock). Replies are lost deterministically by a tick hook that, for the ticks it
is told to, makes the bus drop every reply of that tick's state read (the bus's retries
included); a fault-free run of the same scene gives the times to compare with.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest
from system_rig import scene  # on sys.path: tests/attention/conftest.py

from attention.faults import FaultPolicy
from attention.server import STALLED, ServerListener
from attention.trials.simulate import Simulation
from neck_driver.control_table import HW_OVERLOAD

TWO_OBJECTS = (("a", (2.0, 1.0, 1.0)), ("b", (2.0, -1.0, 0.5)))
TWO_TABLES = (("t1", (1.0, 0.0, 0.0)), ("t2", (2.0, 0.5, 0.0)))


def _lost(packet, ready):
    return None


class LoseTicks:
    """A tick hook: the state read of every tick at which ``lose(t)`` holds (``t`` from
    the run's start) loses all its replies; ``lost`` lists those times."""

    def __init__(self, sim: Any, lose: Callable[[float], bool]) -> None:
        self.sim, self.lose = sim, lose
        self.lost: list[float] = []

    def __call__(self, now):
        t = now - self.sim.t0
        if self.lose(t):
            self.lost.append(t)
            self.sim.bus.reply_filter = _lost
        else:
            self.sim.bus.reply_filter = None


class Log(ServerListener):
    def __init__(self, sim: Any) -> None:
        self.sim = sim
        self.fixations: list[tuple[float, tuple[str, ...]]] = []
        self.attends: list[tuple[float, str, str]] = []
        self.unreachable: list[tuple[float, str, str]] = []
        self.watchdogs: list[float] = []
        self.faults: list[tuple[float, str, dict]] = []

    def on_fixation(self, decision, t):
        self.fixations.append((t - self.sim.t0, tuple(decision.targets)))

    def on_attend(self, ids, t, how):
        self.attends.extend((t - self.sim.t0, pid, how) for pid in ids)

    def on_unreachable(self, pid, reason, t):
        self.unreachable.append((t - self.sim.t0, pid, reason))

    def on_watchdog(self, goal, state, t):
        self.watchdogs.append(t - self.sim.t0)

    def on_fault(self, kind, info, t):
        self.faults.append((t - self.sim.t0, kind, dict(info)))


def trial(sc, policy, duration, lose=None, events=(), **options):
    """Run ``sc``; returns (log, goals written after connecting, fault counters, hook)."""
    with Simulation(sc, policy, **options) as sim:
        log = Log(sim)
        sim.server.listeners.append(log)
        hook = None
        if lose is not None:
            hook = LoseTicks(sim, lose)
            sim.server.tick_hooks.insert(0, hook)
        if events:
            todo = sorted(events)

            def fire(now):
                while todo and now - sim.t0 >= todo[0][0] - 1e-9:
                    todo.pop(0)[1](sim)
            sim.server.tick_hooks.insert(0, fire)
        before = len(sim.bus.goal_history)
        sim.run(duration)
        goals = [(g.time - sim.t0, g.servo_id, g.goal) for g in list(sim.bus.goal_history)[before:]]
        counters = sim.server.faults.counters()
        counters["unreachable"] = dict(sim.server.unreachable)
        counters["alerts_seen"] = list(sim.server.faults.alerts)
        return log, goals, counters, hook


def target_credits(log, pid):
    return [t for t, p, how in log.attends if p == pid and how == "target"]


# -- a dwell with lost replies --------------------------------------------------------------

def test_a_dwell_with_lost_replies_is_credited_on_time(emulator_dynamics):
    # Round robin between a and b: the head arrives at a at 0.508 s and dwells to 1.508 s.
    sc = scene(10.0, tables=(), objects=TWO_OBJECTS)
    clean, _, _, _ = trial(sc, "round-robin", 4.0)
    t_credit = target_credits(clean, "object.a.0")[0]
    ticks = iter(range(10**6))
    # Every fourth read of the dwell's middle is lost (about a quarter of its samples).
    log, _, f, hook = trial(sc, "round-robin", 4.0,
                            lose=lambda t: 0.6 <= t < 1.4 and next(ticks) % 4 == 0)
    assert len(hook.lost) >= 6
    # On time: exactly on ideal; on motor to a server tick, as the horn creeps into the
    # arrive tolerance between reads and the lost replies' timeouts shift the reads.
    on_time = 1e-9 if emulator_dynamics == "ideal" else 0.025
    assert target_credits(log, "object.a.0")[0] == pytest.approx(t_credit, abs=on_time)
    assert f["missed_samples"] == len(hook.lost) and f["cycles_ended"] == 0
    assert f["extended_dwells"] == 0
    # Nothing re-decided: the same fixations at the same times (as the credit, above).
    assert [tg for _, tg in log.fixations[:3]] == [tg for _, tg in clean.fixations[:3]]
    assert [t for t, _ in log.fixations[:3]] == pytest.approx(
        [t for t, _ in clean.fixations[:3]], abs=on_time)
    assert log.watchdogs == []


def test_a_dwell_that_saw_too_little_is_extended_by_the_missing_time_then_credited():
    sc = scene(10.0, tables=(), objects=TWO_OBJECTS)
    clean, _, _, _ = trial(sc, "round-robin", 4.0)
    t_credit = target_credits(clean, "object.a.0")[0]
    ticks = iter(range(10**6))
    # Three reads of every four lost through most of the dwell (never 0.5 s in a row: that
    # is an outage): far less than half of it is seen.
    log, _, f, hook = trial(sc, "round-robin", 4.0,
                            lose=lambda t: 0.55 <= t < 1.45 and next(ticks) % 4 != 3)
    assert len(hook.lost) >= 12
    late = target_credits(log, "object.a.0")[0]
    need = FaultPolicy().dwell_seen * 1.0
    # Extended by what was missing of the half it must see (about 0.26 s), not by a dwell.
    assert t_credit + 0.1 < late < t_credit + need
    assert f["extended_dwells"] == 1 and f["cycles_ended"] == 0
    assert log.fixations[1][1] == ("object.b.0",) and log.fixations[1][0] == late


# -- a lost reply during a move -----------------------------------------------------------

def test_a_lost_reply_mid_move_is_ridden_out_without_re_planning_the_move():
    sc = scene(10.0, tables=(), objects=TWO_OBJECTS)
    clean, clean_goals, _, _ = trial(sc, "round-robin", 1.6)
    log, goals, f, hook = trial(sc, "round-robin", 1.6, lose=lambda t: 0.15 <= t < 0.3)
    assert len(hook.lost) >= 3
    # The same goals at the same times: no hold, no second goal for the same fixation.
    assert goals == clean_goals
    assert len([g for g in goals if g[0] < 1.0]) == 2        # one goal per joint
    assert target_credits(log, "object.a.0") == target_credits(clean, "object.a.0")
    assert f["cycles_ended"] == 0 and f["missed_samples"] == len(hook.lost)


# -- a failed cycle -----------------------------------------------------------------------

def vanish(servo_id, seconds):
    def fn(sim):
        sim.bus.vanish(servo_id, seconds)
    return fn


def test_after_a_failed_cycle_the_coverage_tour_goes_on_with_the_fixation_it_was_on(
        emulator_dynamics):
    # The tour's second fixation (t1.3, t1.7) dwells from about 1.67 s to 2.67 s; the pan
    # servo vanishes for 0.7 s at 2.0 s: an outage, which ends the cycle.
    sc = scene(15.0, tables=TWO_TABLES)
    clean, _, _, _ = trial(sc, "coverage", 12.0)
    log, _, f, _ = trial(sc, "coverage", 12.0, events=[(2.0, vanish(1, 0.7))])
    failed = [i for i, (t, _) in enumerate(log.fixations) if t < 2.0][-1]
    assert log.fixations[failed][1] == clean.fixations[1][1]
    # The next fixation is the one the tour was on, and its targets are credited by it as
    # the clean run's were (all on ideal; on motor a target at the fovea's edge of the
    # first plan is missed where the head comes to rest, and not credited, in both runs).
    t_next, targets = log.fixations[failed + 1]
    assert targets == log.fixations[failed][1] and t_next > 2.7
    t_after = log.fixations[failed + 2][0]
    (t_clean, _), (t_clean_after, _) = clean.fixations[1:3]
    credited = {pid for pid in targets
                if any(t_next < t <= t_after for t in target_credits(log, pid))}
    assert credited == {pid for pid in targets if any(
        t_clean < t <= t_clean_after for t in target_credits(clean, pid))}
    assert credited == set(targets) or emulator_dynamics == "motor"
    assert credited
    assert f["cycles_ended"] == 1 and f["resumed"] == 1
    # Then the tour goes on exactly as it would have.
    order = [tg for _, tg in log.fixations]
    del order[failed + 1]
    n = min(len(order), len(clean.fixations))
    assert order[:n] == [tg for _, tg in clean.fixations][:n]


def test_an_overload_while_the_head_holds_its_goal_blocks_nothing_and_the_fixation_resumes():
    # The head dwells at a from 0.508 s to 1.508 s; the pan servo overloads at 1.0 s (a
    # load, not a stop: the joint is at its goal). Recovered, the same fixation goes on.
    def overload(sim):
        sim.bus.servo(sim.config.pan.id).trip_alert(HW_OVERLOAD)

    sc = scene(10.0, tables=(), objects=TWO_OBJECTS)
    log, _, f, _ = trial(sc, "round-robin", 4.0, events=[(1.0, overload)])
    assert f["recoveries"] == 1 and f["blocked"] == 0 and f["unreachable"] == {}
    assert [i["names"] for _, k, i in log.faults if k == "alert"] == [["overload"]]
    assert not [u for u in log.unreachable]
    assert f["resumed"] == 1
    t_alert = next(t for t, k, _ in log.faults if k == "alert")
    t_next, targets = next((t, tg) for t, tg in log.fixations if t > t_alert)
    assert targets == ("object.a.0",)
    assert [t for t in target_credits(log, "object.a.0") if t > t_next]


# -- a stall short of an overload ---------------------------------------------------------

# The near table's two near points (tilt -0.94 rad) lie beyond a tilt hard stop at -0.7
# rad, well inside the joint limits; every other point is above it. The stop never
# overloads the servo: each new goal starts its overload timer (2 s) again.
HARD_STOP_TABLES = (("t1", (1.0, 0.0, 0.0)), ("t2", (2.0, 0.0, 0.0)))
LOW = {"table.t1.4", "table.t1.5"}
TILT_STOP = {"tilt": {"stops": (-0.7, 1.0)}}
COOL = 25.0


def test_a_target_the_head_stalls_short_of_twice_is_blocked_and_retried_after_the_cool_down():
    # The cool-down ends about 33 s in; the blocked points rejoin the round then, and
    # come up again within it.
    sc = scene(55.0, tables=HARD_STOP_TABLES)
    log, _, f, _ = trial(sc, "paper", 55.0, servo_options=TILT_STOP,
                         faults=FaultPolicy(blocked_s=COOL))
    assert f["alerts_seen"] == [] and f["recoveries"] == 0       # no overload ever
    stalled = [(t, pid) for t, pid, why in log.unreachable if why == STALLED]
    assert {pid for _, pid in stalled} == LOW
    t_block = min(t for t, _ in stalled)
    # Blocked after the second failed arrival, not the first, nor after forty seconds.
    assert len([t for t in log.watchdogs if t <= t_block + 1e-9]) == 2
    first_try = min(t for t, tg in log.fixations if set(tg) & LOW)
    assert t_block - first_try < 2.5
    (kind, info) = next((k, i) for _, k, i in log.faults if k == "blocked")
    assert info["reason"] == STALLED and info["joint"] == "tilt" and info["side"] == -1.0
    assert math.isclose(info["beyond"], -0.7, abs_tol=0.01)
    # Not targeted during the cool-down; tried again after it.
    during = [t for t, tg in log.fixations if set(tg) & LOW and t_block < t < t_block + COOL]
    assert during == []
    assert [t for t, tg in log.fixations if set(tg) & LOW and t >= t_block + COOL - 1e-6]
    # Every other point is attended while they are blocked.
    others = {f"table.{t}.{k}" for t in ("t1", "t2") for k in range(10)} - LOW
    seen = {pid for t, pid, _ in log.attends if t_block < t < t_block + COOL}
    assert others <= seen
    assert f["stalls"] >= 2 and f["blocked"] >= 1
