"""Pursuit: the head follows a walking person over the emulated bus (SimClock), within the
joints' limits, and the tracking error says how closely."""

from __future__ import annotations

import math

import numpy as np
import pytest

from attention.kinematics import HeadModel
from attention.server import ServerListener
from attention.tracking import TrackingError
from attention.trials.random_scenes import walking_person_scene, walking_scene
from attention.trials.scenario_file import bundled_scenarios, load_scenario, parse_scenario
from attention.trials.simulate import Simulation, simulate
from neck_driver.control_table import Reg
from neck_driver.units import RAD_PER_TICK, acceleration_cap_units, velocity_cap_units

# Found on the motor model (XL430 default gains, camera load) and left open: every goal
# re-plans the servo's profile from its lagging horn and drops the following error its
# P-only loop drives with, so pursuit sends plans every 0.15 s or more and each costs about
# 0.04 rad at 0.7 rad/s. Measured: mean 0.035 (paper) and 0.039 (coverage) rad against the
# aim's 0.03; and the dwell's in-place check (0.01 rad of the targets' pose) often fails,
# crediting nothing. With Feedforward 1st Gain 1000 the per-tick law holds 0.028 rad.
MOTOR_PURSUIT = pytest.mark.xfail(strict=True, reason="finding: on motor each goal drops "
                                  "the P loop's following error; pursuit misses 0.03 rad")


def _on_motor_xfail(request, emulator_dynamics):
    if emulator_dynamics == "motor":
        request.applymarker(MOTOR_PURSUIT)


@pytest.mark.parametrize("policy", ["paper", "coverage"])
def test_a_person_walking_at_1_m_s_1_5_m_away_is_held_within_the_aim(policy, request,
                                                                     emulator_dynamics):
    _on_motor_xfail(request, emulator_dynamics)
    r = simulate(walking_person_scene(distance=1.5, speed=1.0, duration=30.0), policy)
    track = r.report.tracking_error_rad
    assert track is not None
    assert track["mean"] < 0.03
    # The reversals at the ends of the walk are the worst moments: 0.67 rad/s turned
    # round at 8 rad/s^2. The person never leaves the fovea for long.
    assert track["max"] < 0.15
    assert r.report.unattended_s["max"] < 1.0
    assert r.summary()["tracking_error_rad"] == track


def test_without_pursuit_the_head_lags_the_person():
    r = simulate(walking_person_scene(distance=1.5, speed=1.0, duration=30.0), "paper",
                 pursuit=False)
    track = r.report.tracking_error_rad
    assert track is not None and track["mean"] > 0.1
    assert r.report.unattended_s["max"] > 1.5


class DwellStarts(ServerListener):
    """The measured pose and the person's position at each dwell on the person."""

    def __init__(self, sim):
        self.sim = sim
        self.starts = []

    def on_dwell(self, targets, t):
        if "person.ann.0" in targets:
            s = self.sim.server.state
            row = self.sim.server.store.index("person.ann.0")
            xyz = self.sim.server.positions()[row]
            self.starts.append((s.pan.position, s.tilt.position, xyz.copy()))


def test_the_dwell_starts_only_once_the_head_is_on_the_person(request, emulator_dynamics):
    _on_motor_xfail(request, emulator_dynamics)
    with Simulation(walking_person_scene(duration=20.0), "paper") as sim:
        starts = DwellStarts(sim)
        sim.server.listeners.append(starts)
        sim.run(20.0)
        head = sim.head
    assert len(starts.starts) > 5
    for pan, tilt, xyz in starts.starts:
        aim = head.aim(xyz)
        # Within the arrival tolerance of the pose centring the person at the reading,
        # plus the tick the person walked since (0.67 rad/s x 25 ms).
        assert abs(pan - aim.pan[0]) < 0.01 + 0.7 * 0.025
        assert abs(tilt - aim.tilt[0]) < 0.01 + 0.7 * 0.025


def test_pursuit_goals_stay_within_the_limits_and_the_motion_within_the_caps(slack):
    # From ahead-left to behind-left: the centring pan passes the limit (1.9 rad) on the way.
    sc = walking_scene((2.0, 1.0), (-1.0, 1.0), speed=1.0, duration=20.0)
    samples = {1: [], 2: []}
    profiles = {1: set(), 2: set()}
    with Simulation(sc, "paper") as sim:
        servos = {s.id: s for s in sim.bus.servos}

        def record(now):
            for sid, s in servos.items():
                samples[sid].append((now, s.physical_position * RAD_PER_TICK))
                profiles[sid].add((s.get(Reg.PROFILE_VELOCITY), s.get(Reg.PROFILE_ACCELERATION)))

        sim.server.tick_hooks.append(record)
        before = len(sim.bus.goal_history)
        sim.run(20.0)
        goals = list(sim.bus.goal_history)[before:]
        limits = {sid: (s.get(Reg.MIN_POSITION_LIMIT), s.get(Reg.MAX_POSITION_LIMIT))
                  for sid, s in servos.items()}
        config = sim.config
    # The head was sent after the person every tick (a plan every few ticks where the
    # servo re-plans from its lagging horn), not once a fixation.
    assert len(goals) > 2 * 20.0 / (0.025 if slack.exact_replan else 0.3) * 0.5
    for g in goals:
        lo, hi = limits[g.servo_id]
        assert lo <= g.goal <= hi
    for sid, joint in ((1, config.pan), (2, config.tilt)):
        t, x = (np.array(v) for v in zip(*samples[sid]))
        keep = np.concatenate([[True], np.diff(t) > 1e-3])   # event wake-ups a hair apart
        t, x = t[keep], x[keep]
        v = np.diff(x) / np.diff(t)
        a = 2.0 * np.diff(v) / (t[2:] - t[:-2])
        # What the head was told: never a profile beyond the caps (0 would be unlimited).
        for pv, pa in profiles[sid]:
            assert 0 < pv <= velocity_cap_units(joint.max_velocity)
            assert 0 < pa <= acceleration_cap_units(joint.max_acceleration)
        assert np.abs(v).max() <= joint.max_velocity * 1.01
        if slack.exact_replan:
            assert np.abs(a).max() <= joint.max_acceleration * 1.05
        # On motor the horn itself brakes harder than its profile when a plan drops the
        # following error its P loop drives with (up to 25 rad/s^2 measured here): the
        # servo's dynamics, which no profile register bounds.
    pan_lo, pan_hi = config.pan.min, config.pan.max
    assert max(x for _, x in samples[1]) > pan_hi - 0.05    # it went to the limit, no further
    assert min(x for _, x in samples[1]) > pan_lo


def test_the_law_follows_what_the_head_does(slack):
    # A head that follows its profile gets a goal every tick; one whose servo re-plans
    # from its lagging horn (the motor model) is seen left behind and gets plans, after
    # which the person is still held (the slower walk of test_server's pursuit test).
    with Simulation(walking_person_scene(distance=2.5, speed=0.25, duration=10.0),
                    "paper") as sim:
        report = sim.run(10.0)
        pursuit = sim.server._pursuit
        assert pursuit.sparse is (not slack.exact_replan)
    track = report.tracking_error_rad
    assert track is not None and track["mean"] < 0.01


def test_tracking_error_is_null_when_nothing_moves():
    static = simulate(bundled_scenarios()["exp2_one_table"], "coverage", duration=6.0)
    assert static.report.tracking_error_rad is None
    assert static.summary()["tracking_error_rad"] is None
    # An object appearing is a jump of its frame, not motion.
    data = {"schema": 1, "duration": 6.0, "robot": "robot",
            "nodes": [{"id": "robot", "type": "robot"}, {"id": "cup", "type": "object"}],
            "edges": [{"source": "robot", "target": "cup", "content": "want_see"}],
            "events": [{"at": 2.0, "action": "add_edge", "source": "robot", "target": "cup",
                        "xyz": [1.0, 0.3, 0.2]}]}
    head = load_scenario(bundled_scenarios()["exp2_one_table"]).head_config()
    sc = parse_scenario(data)
    sc = type(sc)(sc.duration, sc.robot, sc.nodes, sc.edges, sc.events, head, name="cup")
    r = simulate(sc, "paper")
    assert r.report.attended > 0 and r.report.tracking_error_rad is None


def test_tracking_error_is_the_time_weighted_angle_to_moving_targets_in_dwells():
    head = HeadModel()           # camera on the axes: at the origin, looking along +x
    track = TrackingError(head)
    off = 0.1
    ids = ("a", "b")

    def xyz(t):
        d = 2.0 + t            # "a" recedes along a ray 0.1 rad off the axis; "b" stays
        return np.array([[d, d * math.tan(off), 0.0], [3.0, 0.0, 0.0]])

    for k in range(5):                              # before the dwell: not counted
        track.sample(0.1 * k, 0.5, 0.0, ids, xyz(0.1 * k))
    track.dwell(["a", "b"], 0.4)
    for k in range(5, 16):
        track.sample(0.1 * k, 0.0, 0.0, ids, xyz(0.1 * k))
    track.dwell_end(1.5)
    for k in range(16, 20):                         # after it: not counted
        track.sample(0.1 * k, 0.7, 0.0, ids, xyz(0.1 * k))
    out = track.report(2.0)
    # At the dwell's start the latest sample had the head at pan 0.5 (0.4 rad from "a"),
    # for 0.1 s of the 1.1 s; then 0.1 rad.
    assert out is not None
    assert out["max"] == pytest.approx(0.4, abs=1e-9)
    assert out["mean"] == pytest.approx((0.4 * 0.1 + 0.1 * 1.0) / 1.1, abs=1e-9)


def test_the_run_summary_of_the_system_has_the_tracking_error():
    from attention import AttentionSystem
    from kg import Graph
    from neck_driver.clock import SimClock
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus
    from neck_driver.neck import Neck

    graph = Graph()
    graph.add_node("robot", "robot")
    graph.add_node("alice", "person")
    graph.set_transform("robot", "alice", xyz=(1.5, -0.6, 0.0))
    graph.add_edge("robot", "alice", "want_see")

    def walk(t):
        graph.set_transform("robot", "alice", xyz=(1.5, -0.6 + 0.4 * t, 0.0))

    clock = SimClock()
    register_bus("pursuit-system", FakeBus([EmulatedServo(1), EmulatedServo(2)], clock=clock))
    try:
        with Neck.connect("fake://pursuit-system", clock=clock) as neck:
            system = AttentionSystem(graph, neck, clock=clock, hooks=[walk])
            system.run(3.0)
        summary = system.summary()
    finally:
        unregister_bus("pursuit-system")
    track = summary["tracking_error_rad"]
    assert track is not None and 0.0 < track["mean"] < 0.03 and track["max"] >= track["mean"]


def test_neck_simulate_json_reports_the_tracking_error(tmp_path, capsys):
    import json

    from neck_cli.main import main

    scene = tmp_path / "walk.toml"
    scene.write_text("""schema = 1
duration = 6.0
robot = "robot"

[[nodes]]
id = "robot"
type = "robot"

[[nodes]]
id = "ann"
type = "person"

[[edges]]
source = "robot"
target = "ann"
xyz = [1.5, -1.0, 0.0]

[[edges]]
source = "robot"
target = "ann"
content = "want_see"

[[events]]
at = 0.0
action = "set_transform"
source = "robot"
target = "ann"
xyz = [1.5, -1.0, 0.0]
velocity = [0.0, 0.4, 0.0]
""")
    assert main(["simulate", str(scene), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["tracking_error_rad"]) == {"mean", "max"}
    assert out["tracking_error_rad"]["mean"] < 0.03
    assert main(["simulate", str(scene)]) == 0       # the readable summary prints it too
