"""The attention server over a real Neck on fake:// with emulated servos on a SimClock."""

from __future__ import annotations

import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from attention.points import make_points
from attention.server import AttentionServer, ServerListener
from attention.trials.scenario_file import parse_scenario
from attention.trials.simulate import Simulation, build_fake_neck
from kg import Graph
from neck_driver.clock import SimClock
from neck_driver.config import default_config
from neck_driver.fake import unregister_bus
from neck_driver.units import ticks_to_rad


class Log(ServerListener):
    def __init__(self):
        self.attends, self.fixations, self.unreachable, self.watchdogs = [], [], [], []
        self.added, self.removed = [], []

    def on_attend(self, ids, t, how):
        self.attends.extend((t, pid, how) for pid in ids)

    def on_fixation(self, d, t):
        self.fixations.append((t, d))

    def on_unreachable(self, pid, reason, t):
        self.unreachable.append((pid, reason))

    def on_watchdog(self, goal, state, t):
        self.watchdogs.append((t, goal))

    def on_points_added(self, ids, t):
        self.added.extend(ids)

    def on_points_removed(self, ids, t):
        self.removed.extend(ids)


def scene(objects=(), tables=(), persons=(), events=(), duration=20.0, head=None):
    nodes = [{"id": "robot", "type": "robot"}]
    edges = []
    for kind, items in (("object", objects), ("table", tables), ("person", persons)):
        for name, xyz in items:
            nodes.append({"id": name, "type": kind})
            edges.append({"source": "robot", "target": name, "xyz": list(xyz)})
            edges.append({"source": "robot", "target": name, "content": "want_see"})
    d = {"schema": 1, "duration": duration, "robot": "robot", "nodes": nodes, "edges": edges,
         "events": list(events)}
    if head is not None:
        d["head"] = head
    return parse_scenario(d)


def run(scenario, policy="paper", duration=None, **kw):
    log = Log()
    with Simulation(scenario, policy, **kw) as sim:
        sim.server.listeners.append(log)
        before = len(sim.bus.goal_history)     # connecting writes hold goals
        report = sim.run(scenario.duration if duration is None else duration)
        goals = list(sim.bus.goal_history)[before:]
        ever = dict(sim.server.ever_unreachable)
        log.added = list(sim.server.store.ids)
    return report, log, goals, ever


def check_rounds(log: Log, reachable: set[str]) -> None:
    """No point attended twice before every other (reachable) point was: the attend counts
    of points present throughout never differ by more than one."""
    counts = {pid: 0 for pid in reachable}
    for _, pid, _ in log.attends:
        assert pid in counts, f"{pid} was attended but is not reachable"
        assert counts[pid] == min(counts.values()), (pid, counts)
        counts[pid] += 1


table_xy = st.tuples(st.floats(-1.0, 3.0), st.floats(-3.0, 3.0))


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(policy=st.sampled_from(["paper", "round-robin"]),
       tables=st.lists(table_xy, min_size=1, max_size=2),
       objects=st.lists(st.tuples(st.floats(-2.0, 3.0), st.floats(-3.0, 3.0),
                                  st.floats(0.0, 2.0)), max_size=4))
def test_paper_invariant_over_random_scenes(policy, tables, objects):
    sc = scene(objects=[(f"o{i}", xyz) for i, xyz in enumerate(objects)],
               tables=[(f"t{i}", (x, y, 0.0)) for i, (x, y) in enumerate(tables)],
               duration=12.0)
    report, log, goals, ever = run(sc, policy)
    everyone = set(log.added)
    check_rounds(log, everyone - set(ever))
    assert set(report.unreachable) == set(ever)
    assert not any(pid in ever for _, pid, _ in log.attends)


class Rounds(ServerListener):
    """Checks live that every attend event is of a point in the current (lowest) round; a
    point that arrives joins the current round."""

    def __init__(self, ids):
        self.counts = {pid: 0 for pid in ids}
        self.events = 0

    def on_points_added(self, ids, t):
        for pid in ids:
            self.counts[pid] = min(self.counts.values(), default=0)

    def on_points_removed(self, ids, t):
        for pid in ids:
            del self.counts[pid]

    def on_attend(self, ids, t, how):
        for pid in ids:
            assert self.counts[pid] == min(self.counts.values()), (t, pid, self.counts)
            self.counts[pid] += 1
            self.events += 1


def test_rounds_hold_when_points_come_and_go():
    # exp1-like: the second table leaves and comes back; it joins the current round.
    ev = [{"at": 6.0, "action": "remove_edge", "source": "robot", "target": "t2",
           "content": "want_see"},
          {"at": 12.0, "action": "add_edge", "source": "robot", "target": "t2",
           "content": "want_see"}]
    sc = scene(tables=[("t1", (1.0, 0.0, 0.0)), ("t2", (1.5, 2.0, 0.0))], events=ev, duration=30)
    for policy in ("paper", "round-robin"):
        with Simulation(sc, policy) as sim:
            check = Rounds(sim.server.store.ids)
            sim.server.listeners.append(check)
            report = sim.run(30.0)
        assert check.events == report.attended > 20


def test_point_in_the_fovea_is_credited_without_a_move():
    # Two objects 5 cm apart at 2 m: one fixation holds both.
    sc = scene(objects=[("a", (2.0, 1.5, 1.0)), ("b", (2.0, 1.55, 1.0))], duration=6.0)
    report, log, goals, _ = run(sc, "paper")
    first = [(pid, how) for _, pid, how in log.attends[:2]]
    assert first == [("object.a.0", "target"), ("object.b.0", "fovea")]
    # After the first move the head never needs to move again (goals of the first command only).
    assert len({g.time for g in goals}) == 1
    assert report.unattended_s["max"] < 1.0


def test_unreachable_points_are_reported_never_attended_nor_commanded():
    sc = scene(objects=[("front", (2.0, 0.0, 1.0)), ("behind", (-2.0, 0.1, 1.0)),
                        ("above", (0.3, 0.0, 5.0))], duration=5.0)
    report, log, goals, ever = run(sc, "round-robin")
    assert set(ever) == {"object.behind.0", "object.above.0"}
    assert "pan" in ever["object.behind.0"] and "tilt" in ever["object.above.0"]
    assert set(report.unreachable) == set(ever)
    assert {pid for _, pid, _ in log.attends} == {"object.front.0"}
    cfg = default_config()
    for g in goals:
        j = cfg.pan if g.servo_id == cfg.pan.id else cfg.tilt
        assert j.min - 1e-3 <= ticks_to_rad(g.goal, reverse=j.reverse, zero_offset=j.zero_offset) <= j.max + 1e-3


def test_server_waits_the_profile_time_checks_arrival_and_dwells(slack):
    sc = scene(objects=[("a", (2.0, 1.0, 1.0)), ("b", (2.0, -1.0, 0.5))], duration=8.0)
    with Simulation(sc, "round-robin") as sim:
        log = Log()
        sim.server.listeners.append(log)
        arrivals = []
        real_move = sim.neck.move_to

        def move_to(pan, tilt, **kw):
            t = real_move(pan, tilt, **kw)
            arrivals.append((sim.clock.now(), t, pan, tilt))
            return t

        sim.neck.move_to = move_to
        sim.run(8.0)
    # Each new command comes one dwell (1.0 s) after the predicted arrival, to a tick; on
    # motor after the arrival the server sees: In-Position (the settle slack) and then the
    # creep into its 0.01 rad arrive_tolerance (measured: up to 0.175 s in all).
    late = 2.5 * slack.settle_s
    for (t0, arr, *_), (t1, *_) in zip(arrivals, arrivals[1:]):
        assert arr > t0
        assert 1.0 - 1e-9 <= t1 - arr <= 1.0 + 0.05 + late
    # The credited target is the one commanded, when the head is there.
    for (_t, d), (_, _arr, pan, tilt) in zip(log.fixations, arrivals):
        assert (d.pan, d.tilt) == (pan, tilt)
    assert [pid for _, pid, how in log.attends if how == "target"][:2] == ["object.a.0", "object.b.0"]


def test_watchdog_when_the_head_is_blocked():
    # A hard stop at 0.5 rad of pan: the head cannot reach the object at ~0.8 rad.
    sc = scene(objects=[("far", (1.0, 1.0, 1.2))], duration=6.0)
    report, log, goals, _ = run(sc, "paper", servo_options={"pan": {"stops": (-0.5, 0.5)}})
    assert log.watchdogs and report.watchdog == len(log.watchdogs)
    assert log.attends == []                       # never credited
    assert report.attended == 0


def test_no_points_holds_still_or_goes_to_rest(slack):
    sc = scene(duration=3.0)
    _, _, goals, _ = run(sc, "paper", rest=None)
    assert goals == []                             # nothing commanded at all
    report, _, goals, _ = run(sc, "paper", rest=(0.4, -0.2))
    assert goals and report.rotation_rad == pytest.approx(0.6, abs=0.01 + 2 * slack.rest_rad)


def test_new_point_joins_the_current_round():
    g = Graph()
    g.add_node("robot", "robot")
    clock = SimClock()
    cfg = default_config()
    neck, name = build_fake_neck(cfg, clock)
    try:
        server = AttentionServer(g, neck, config=cfg, clock=clock, policy="round-robin")
        g.add_node("a", "object")
        g.set_transform("robot", "a", xyz=(2.0, 0.5, 1.0))
        g.add_node("b", "object")
        g.set_transform("robot", "b", xyz=(2.0, -0.5, 1.0))
        server.add_points(make_points("object", "a", "a", [(0, 0, 0)]))
        server.add_points(make_points("object", "b", "b", [(0, 0, 0)]))
        server.start()
        for _ in range(5):
            server.cycle()
        epochs = dict(zip(server.store.ids, server.store.epoch.tolist()))
        g.add_node("c", "object")
        g.set_transform("robot", "c", xyz=(2.0, 0.0, 2.0))
        server.add_points(make_points("object", "c", "c", [(0, 0, 0)]))
        assert server.store.epoch_of("object.c.0") == min(epochs.values())
        # Removal by selector takes whole components only.
        server.add_points(make_points("object", "c0", "c", [(0, 0, 0)]))
        assert server.remove_selector("object.c") == ["object.c.0"]
        assert "object.c0.0" in server.store
        server.close()
    finally:
        neck.close()
        unregister_bus(name)


@pytest.mark.parametrize("pursuit", [True, False])
def test_a_walking_person_is_followed(pursuit, slack):
    # Ann walks from the robot's right to its left at 0.25 m/s, 2.5 m ahead.
    ev = [{"at": 0.0, "action": "set_transform", "source": "robot", "target": "ann",
           "xyz": [2.5, -1.5, 0.0], "velocity": [0.0, 0.25, 0.0]}]
    sc = scene(persons=[("ann", (2.5, -1.5, 0.0))], events=ev, duration=12.0)
    report, log, goals, _ = run(sc, "paper", pursuit=pursuit)
    if pursuit:
        # The head goes after her every tick: she stays in the fovea nearly all along,
        # near the optical axis, and the head's goals walk left with her.
        assert report.fovea_fraction > 0.95
        assert report.tracking_error_rad is not None
        assert report.tracking_error_rad["mean"] < 0.01
        pans = [ticks_to_rad(g.goal) for g in goals if g.servo_id == 1]
        # A goal every tick on a head that follows them (the exact model); where the servo
        # re-plans from its lagging horn, a plan at least every few ticks.
        assert len(pans) > (200 if slack.exact_replan else 12.0 / 0.3)
        assert pans[0] < -0.4 and pans[-1] > 0.2
        return
    pans = [d.pan for _, d in log.fixations if d.moves]
    assert len(pans) >= 4
    assert all(b > a for a, b in zip(pans, pans[1:]))   # each fixation aims further left
    assert pans[0] < -0.4 and pans[-1] > 0.2
    # The face stays near the fovea: seen most of the time.
    assert report.fovea_fraction > 0.6


def test_policies_see_how_fast_a_target_moves():
    ev = [{"at": 0.0, "action": "set_transform", "source": "robot", "target": "ann",
           "xyz": [2.5, 0.0, 0.0], "velocity": [0.0, 0.25, 0.0]}]
    sc = scene(persons=[("ann", (2.5, 0.0, 0.0))], objects=[("cup", (2.0, -0.5, 1.0))],
               events=ev, duration=5.0)
    with Simulation(sc, "paper") as sim:
        sim.run(3.0)
        _, v1, s1 = sim.server.decide()
        sim.clock.advance(0.5)
        sim.pump(sim.clock.now())
        _, v2, s2 = sim.server.decide()
    i = v2.index("person.ann.0")
    expected = (v2.pan[i] - v1.pan[v1.index("person.ann.0")]) / (s2.time - s1.time)
    assert v2.pan_rate[i] == pytest.approx(expected) and expected > 0.05
    j = v2.index("object.cup.0")
    assert v2.pan_rate[j] == 0.0 and v2.tilt_rate[j] == 0.0


def test_point_changes_from_other_threads_wait_for_the_servers_tick():
    import threading

    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("a", "object")
    g.set_transform("robot", "a", xyz=(2.0, 0.5, 1.0))
    clock = SimClock()
    cfg = default_config()
    neck, name = build_fake_neck(cfg, clock)
    try:
        server = AttentionServer(g, neck, config=cfg, clock=clock)
        t = threading.Thread(target=server.add_points,
                             args=(make_points("object", "a", "a", [(0, 0, 0)]),))
        t.start()
        t.join()
        assert len(server.store) == 0          # queued, not applied on the foreign thread
        server.start()
        server.cycle()
        assert server.store.ids == ("object.a.0",)
        t = threading.Thread(target=server.remove_points, args=("object", "a"))
        t.start()
        t.join()
        assert len(server.store) == 1
        server.cycle()
        assert len(server.store) == 0
        server.close()
    finally:
        neck.close()
        unregister_bus(name)


class AimAtFirst:
    """A policy that aims at the first point's centring pose and names every point its
    target, asking (or not) for the fovea test: the second point is far outside it."""

    name = "aim-at-first"

    def __init__(self, credit_fovea):
        self.credit_fovea = credit_fovea
        self.rest_errors = []

    def select(self, view, state, ctx):
        from attention.policies import Decision
        self.rest_errors.append(ctx.rest_error)
        return Decision(float(view.pan[0]), float(view.tilt[0]), targets=tuple(view.ids),
                        credit_fovea=self.credit_fovea)

    def points_changed(self, added, removed):
        pass

    def attended(self, ids):
        pass

    def reset(self):
        pass


@pytest.mark.parametrize("credit_fovea", [False, "dwell"])
def test_a_fovea_tested_decision_credits_only_the_targets_seen(credit_fovea):
    sc = scene(objects=[("a", (2.0, 0.3, 0.5)), ("b", (2.0, -1.5, 0.5))])
    policy = AimAtFirst(credit_fovea)
    report, log, _, _ = run(sc, policy, 3.0)
    credited = {pid for _, pid, how in log.attends if how == "target"}
    # The paper's rule credits a target after the dwell; a decision that asks for the
    # fovea test gets it for its targets too, and b never was in the fovea.
    assert credited == ({"object.a.0", "object.b.0"} if not credit_fovea else {"object.a.0"})
    assert report.per_point_max_s["object.b.0"] == pytest.approx(3.0)


def test_the_policy_is_told_the_rest_error_known_and_measured(slack):
    sc = scene(objects=[("a", (2.0, 0.3, 0.5)), ("b", (2.0, -0.6, 0.2))])
    policy = AimAtFirst(False)
    run(sc, policy, 6.0)
    # Nothing measured before the first dwell; then how far off its goal the head rested:
    # within a step on ideal, a few steps on motor (its horn stops short), never more
    # than the arrive tolerance (it would not have dwelt).
    tick = 2 * math.pi / 4096
    assert policy.rest_errors[0] == 0.0
    assert max(policy.rest_errors) <= (tick if slack.rest_ticks == 0 else 0.01)
    if slack.rest_ticks:
        assert max(policy.rest_errors) > 2 * tick
    known = AimAtFirst(False)
    run(sc, known, 6.0, rest_error=0.004)
    assert known.rest_errors[0] == 0.004 and min(known.rest_errors) == 0.004
    with pytest.raises(ValueError):
        run(sc, AimAtFirst(False), 1.0, rest_error=0.02)
