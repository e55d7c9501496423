"""The coverage policy in the running server: the tour's invariants (every point covered
once per cycle, one direction), repair when want_see edges come and go mid-run, moving
points aimed ahead, unreachable points never credited, and its exact camera test."""

from __future__ import annotations

import copy
import sys

import numpy as np
import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the backport (a dependency there)
    import tomli as tomllib

from attention.kinematics import HeadModel
from attention.policies import make_policy, policy_names
from attention.policies.coverage import CoveragePolicy, camera_covers
from attention.server import ServerListener
from attention.trials.scenario_file import bundled_scenarios, parse_scenario
from attention.trials.simulate import Simulation, simulate


def scene_data(name: str = "exp2_two_tables") -> dict:
    with open(bundled_scenarios()[name], "rb") as f:
        return tomllib.load(f)


def want(at, action, target):
    return {"at": at, "action": action, "source": "robot", "target": target,
            "content": "want_see"}


class Log(ServerListener):
    """Every fixation with the policy's view of it, and every credit."""

    def __init__(self, policy):
        self.policy = policy
        self.fixations = []   # (t, key, cycle, targets, tour order, plan)
        self.credits = []     # (t, ids, how)

    def on_fixation(self, decision, t):
        tgt = self.policy.last_target
        plan = self.policy.plan
        self.fixations.append((t, tgt.fixation.key, tgt.cycle, decision.targets, plan.order, plan))

    def on_attend(self, ids, t, how):
        self.credits.append((t, tuple(ids), how))


def run(data_or_name, duration, policy=None, **kw):
    sc = parse_scenario(data_or_name) if isinstance(data_or_name, dict) else None
    if sc is None:
        from attention.trials.scenario_file import load_scenario
        sc = load_scenario(bundled_scenarios()[data_or_name])
    pol = policy or make_policy("coverage", **kw)
    with Simulation(sc, pol) as sim:
        log = Log(pol)
        sim.server.listeners.append(log)
        report = sim.run(duration)
        live = list(sim.server.store.ids)
        t0 = sim.t0
    return pol, log, report, live, t0


def test_registered_and_selectable_by_name():
    assert "coverage" in policy_names()
    assert isinstance(make_policy("coverage"), CoveragePolicy)
    with pytest.raises(ValueError):
        CoveragePolicy(join="sometimes")


def test_camera_covers_is_the_heads_fovea_test():
    sc = parse_scenario(scene_data())
    head = HeadModel.from_config(sc.head_config())
    rng = np.random.default_rng(4)
    xyz = np.column_stack([rng.uniform(0.3, 3, 40), rng.uniform(-2, 2, 40), rng.uniform(0, 2, 40)])
    poses = np.column_stack([rng.uniform(-1.9, 1.9, 60), rng.uniform(-1.3, 0.6, 60)])
    idx = np.arange(40)
    exact = camera_covers(head, xyz)(poses, idx)
    assert exact.any() and (exact == head.in_fovea_many(poses[:, 0], poses[:, 1], xyz)).all()
    inner = camera_covers(head, xyz, margin=0.02)(poses, idx)
    assert not (inner & ~exact).any() and inner.sum() < exact.sum()
    # On the optical axis a point is held whatever the margin.
    aim = head.aim(xyz)
    ok = np.flatnonzero(aim.reachable)
    on_axis = camera_covers(head, xyz, margin=0.05)(np.column_stack([aim.pan, aim.tilt])[ok], ok)
    assert np.diagonal(on_axis).all()


def test_static_tour_invariants_in_the_running_server(emulator_dynamics):
    pol, log, report, live, t0 = run("exp2_two_tables", 45.0)
    assert report.unreachable == [] and report.watchdog == 0
    # A static scene: one tour, kept - once the plan allows for how far off its goals the
    # head rests. The ideal head rests on them; the motor head misses an edge point of the
    # first plan once, and the plan is rebuilt for the rest error measured then.
    orders = [f[4] for f in log.fixations]
    changes = [i for i in range(1, len(orders)) if orders[i] != orders[i - 1]]
    if emulator_dynamics == "ideal":
        assert changes == [] and pol.missed == 0 and pol.rest_margin == 0.0
    assert len(changes) == (1 if pol.missed else 0)
    if changes:
        assert pol.rest_margin > 0 and log.fixations[changes[0]][0] < 10.0
    fixations = log.fixations[changes[-1]:] if changes else log.fixations
    (order,) = {f[4] for f in fixations}
    k = len(order)
    assert 2 <= k < 20                                   # grouping: fewer fixations than points
    keys = [f[1] for f in fixations]
    # Fixed direction: each fixation is the tour successor of the one before.
    for a, b in zip(keys, keys[1:]):
        assert order.index(b) == (order.index(a) + 1) % k
    # Every point is covered once per complete cycle: a target at most once, and credited
    # (as a target, or seen in the fovea during another fixation's dwell) at least once.
    # (From the first cycle that starts on the kept tour: the missed points are targets
    # twice in the cycle that missed them.)
    cycles = sorted({f[2] for f in fixations} - ({fixations[0][2]} if changes else set()))
    assert len(cycles) >= 3
    for c in cycles[:-1]:
        targets = [pid for f in log.fixations if f[2] == c for pid in f[3]]
        assert len(targets) == len(set(targets)) and set(targets) <= set(live)
        ts = [f[0] for f in log.fixations if f[2] == c]
        nxt = min(f[0] for f in log.fixations if f[2] == c + 1)
        credited = {pid for t, ids, _ in log.credits if ts[0] < t <= nxt for pid in ids}
        assert credited == set(live)
    # The steady max gap is about one cycle minus a dwell, well under the paper's policy.
    # The plan's cycle is the profiles'; a real one is up to a tick longer per arrival, and
    # on motor up to 0.175 s, the horn creeping into the arrive tolerance after the profile
    # (docs/design.md, "The stack on motor"): it is measured, visit to visit of a fixation.
    cycle_s = log.fixations[-1][5].cycle_time_s
    visits: dict = {}
    for f in fixations:
        visits.setdefault(f[1], []).append(f[0])
    real_s = max(b - a for ts in visits.values() for a, b in zip(ts, ts[1:]))
    late_s = 0.025 if emulator_dynamics == "ideal" else 0.175
    assert real_s <= cycle_s + k * late_s
    assert report.unattended_s["max"] <= max(cycle_s, real_s)
    paper = simulate(bundled_scenarios()["exp2_two_tables"], "paper", duration=45.0).report
    assert report.unattended_s["max"] < 0.6 * paper.unattended_s["max"]


def test_repair_when_want_see_edges_come_and_go_mid_run(emulator_dynamics):
    data = scene_data("exp2_three_tables")
    data["events"] = [want(10.0, "remove_edge", "t2"), want(21.0, "remove_edge", "t3"),
                      want(28.0, "add_edge", "t2"), want(37.0, "add_edge", "t3")]
    pol, log, report, live, t0 = run(data, 62.0)
    assert len(live) == 30 and report.points == 30
    plan = pol.plan
    assert not plan.rebuilt                               # repaired, not rebuilt
    planned = sorted(pid for f in plan.fixations for pid in f.point_ids)
    assert planned == sorted(live)                        # every point in exactly one fixation
    for f in plan.fixations:                              # ... which really holds it
        assert set(f.point_ids) <= set(f.holds)
    # Within every cycle no point is credited as a target twice (the paper's fairness),
    # across repairs. (A target the head, come to rest, missed is not credited and is a
    # target again; only on motor, whose head rests off its goals.)
    ends = [f[0] for f in log.fixations[1:]] + [np.inf]
    for c in sorted({f[2] for f in log.fixations}):
        targets = [pid for f, end in zip(log.fixations, ends) if f[2] == c
                   for t, ids, how in log.credits if how == "target" and f[0] < t <= end
                   for pid in ids]
        assert len(targets) == len(set(targets))
    assert pol.missed == 0 or emulator_dynamics == "motor"
    # Between changes the walk keeps one direction over the current tour.
    for a, b in zip(log.fixations, log.fixations[1:]):
        if a[4] == b[4]:
            order = b[4]
            step = (order.index(b[1]) - order.index(a[1])) % len(order)
            assert step >= 1
    # After the last change every point is credited again within a cycle or two.
    last_change = t0 + 37.0
    tail = {pid for t, ids, _ in log.credits
            if last_change < t <= last_change + 2 * plan.cycle_time_s for pid in ids}
    assert tail == set(live)
    assert report.unattended_s["max"] < 2.0 * plan.cycle_time_s


@pytest.mark.parametrize("join", ["current", "next"])
def test_joining_choice_is_no_worse_than_either_fixed_rule(join):
    best = run("exp1", 70.0)[2].unattended_s["max"]
    fixed = run("exp1", 70.0, join=join)[2].unattended_s["max"]
    assert best <= fixed + 0.3


def test_unreachable_points_are_reported_and_never_credited():
    data = scene_data("exp2_one_table")
    data["nodes"].append({"id": "back", "type": "table"})
    data["edges"] += [{"source": "robot", "target": "back", "xyz": [-2.5, 0.0, 0.0]},
                      {"source": "robot", "target": "back", "content": "want_see"}]
    pol, log, report, live, t0 = run(data, 20.0)
    back = {f"table.back.{k}" for k in range(10)}
    assert back <= set(report.unreachable)
    assert not back & {pid for _, ids, _ in log.credits for pid in ids}
    assert not back & {pid for f in log.fixations for pid in f[3]}
    assert {f"table.t1.{k}" for k in range(10)} <= {pid for _, ids, _ in log.credits for pid in ids}


@pytest.mark.parametrize("pursuit", [False, True])
def test_moving_person_is_aimed_ahead_or_followed(pursuit):
    data = scene_data("exp2_one_table")
    data["nodes"].append({"id": "ann", "type": "person"})
    data["edges"] += [{"source": "robot", "target": "ann", "xyz": [2.5, -1.0, 0.0]},
                      {"source": "robot", "target": "ann", "content": "want_see"}]
    data["events"] = [{"at": 0.5, "action": "set_transform", "source": "robot",
                       "target": "ann", "xyz": [2.5, -1.0, 0.0], "velocity": [0.0, 0.08, 0.0]}]
    sc = parse_scenario(copy.deepcopy(data))
    pol = make_policy("coverage")
    aims = []

    class Aims(ServerListener):
        def on_fixation(self, decision, t):
            fx = pol.last_target.fixation
            if any(p.startswith("person.") for p in fx.point_ids):
                aims.append((decision.pan, fx.pose[0]))

    with Simulation(sc, pol, pursuit=pursuit) as sim:
        sim.server.listeners.append(Aims())
        report = sim.run(40.0)
    ahead = [a - p for a, p in aims[2:]]
    assert ahead
    if pursuit:
        # The server follows the person: the fixation is where the person is now, and the
        # camera holds the person during the dwells.
        assert max(abs(a) for a in ahead) < 1e-9
        assert report.tracking_error_rad is not None
        assert report.tracking_error_rad["mean"] < 0.01
    else:
        # The person walks to the robot's left (pan grows): the head aims ahead of the
        # pose that centres the person now, once the motion is known.
        assert min(ahead) > 0
    assert report.per_point_max_s["person.ann.0"] < 12.0
    s = simulate(sc, "coverage", duration=5.0,
                 reporters=[__import__("attention.trials.bounds").trials.bounds.lower_bound_reporter]).summary()
    assert s["lower_bound_s"] is None


def test_a_rest_error_known_up_front_is_planned_for_and_nothing_is_missed(slack):
    # Told how far off its goals the head rests (its In-Position window, up to the arrive
    # tolerance), the first plan allows for it: no target is missed at rest, no re-plan,
    # and every point is seen within a cycle of the tour.
    from attention.trials.scenario_file import load_scenario
    sc = load_scenario(bundled_scenarios()["exp2_two_tables"])
    rest = min(slack.rest_rad, 0.01) or 0.004
    pol = make_policy("coverage")
    with Simulation(sc, pol, rest_error=rest) as sim:
        log = Log(pol)
        sim.server.listeners.append(log)
        report = sim.run(30.0)
    assert pol.missed == 0 and pol.rest_margin == rest
    assert len({f[4] for f in log.fixations}) == 1
    assert report.unattended_s["max"] < 1.2 * log.fixations[-1][5].cycle_time_s
