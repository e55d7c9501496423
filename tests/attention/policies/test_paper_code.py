"""The published code's policies on hand-made views: its list, its credit, its aim, its
timing (gb_attention 1.0.0's Optimized and RoundRobin attention servers)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from attention.kinematics import HeadModel
from attention.movetime import MoveTimeModel, joint_time
from attention.policies import Context, HeadState, PointView, make_policy
from attention.policies.paper_code import one_second_velocity, time_to_reach

HEAD = HeadModel(pan_axis=(0.0, 0.0, 1.0), pan_limits=(-2.0, 2.0), tilt_limits=(-1.3, 1.3))
CTX = Context(HEAD, MoveTimeModel(2.0, 8.0, 2.0, 8.0), dwell=1.0)


def view(xyz, ids=None):
    xyz = np.asarray(xyz, float)
    n = len(xyz)
    aim = HEAD.aim(xyz)
    return PointView(ids=tuple(ids or (f"t.a.{k}" for k in range(n))), seq=np.arange(n),
                     epoch=np.zeros(n, int), xyz=xyz, pan=aim.pan, tilt=aim.tilt,
                     in_fovea=np.ones(n, bool))


def run(policy, v, steps):
    """Decisions on a static view, the head arriving at each goal: (goal, credit) pairs."""
    state = HeadState(0.0, 0.0)
    out = []
    for _ in range(steps):
        d = policy.select(v, state, CTX)
        goal = min(range(len(v)), key=lambda i: abs(math.atan2(v.xyz[i, 1], v.xyz[i, 0]) - d.pan))
        out.append((v.ids[goal], d.credit_now))
        state = HeadState(d.pan, d.tilt)
    return out


# Three points left to right at 2 m, far apart in pan, all "in the fovea" (no rule 3).
LINE = [(2.0, 0.6, 1.0), (2.0, 0.0, 1.0), (2.0, -0.6, 1.0)]


def test_round_robin_code_sweeps_the_stored_order_back_and_forth():
    steps = run(make_policy("round-robin-code"), view(LINE), 9)
    goals = [g[-1] for g, _ in steps]
    credits = [c[0][-1] for _, c in steps]
    # The first stored point is credited unvisited; the ends are commanded twice in a row.
    assert goals == ["1", "2", "2", "1", "0", "0", "1", "2", "2"]
    assert credits == ["0", "1", "2", "2", "1", "0", "0", "1", "2"]


def test_paper_code_orders_by_epoch_then_angle_and_credits_the_head_of_the_list():
    steps = run(make_policy("paper-code"), view(LINE), 7)
    goals = [g[-1] for g, _ in steps]
    credits = [c[0][-1] for _, c in steps]
    # The list starts in stored order, so point 0 is credited unvisited; then nearest
    # first. When a round completes the nearest point is the one the head is on: it is
    # commanded (and credited) again, so both ends get two waits in a row.
    assert goals == ["1", "2", "2", "1", "0", "0", "1"]
    assert credits == ["0", "1", "2", "2", "1", "0", "0"]


def test_aim_divides_by_x_and_ignores_the_offsets():
    v = view([(0.5, 2.0, 0.5)])
    d = make_policy("paper-code").select(v, HeadState(0.0, 0.0), CTX)
    assert d.pan == pytest.approx(math.atan2(2.0, 0.5))
    assert d.tilt == pytest.approx(math.atan2(-0.5, 0.5))          # not atan2(-0.5, 2.06)
    exact = make_policy("paper-code", aim="exact").select(v, HeadState(0.0, 0.0), CTX)
    assert exact.tilt == pytest.approx(float(v.tilt[0]))
    # clamps: the code's +-60 deg tilt (and the head's limits)
    low = make_policy("paper-code").select(view([(0.2, 0.0, 0.0)]), HeadState(0.0, 0.0), CTX)
    assert low.tilt == pytest.approx(-math.pi / 3)


def test_moves_take_one_second_and_the_wait_ends_travel_plus_time_in_point_after_the_window():
    v = view([(2.0, 0.0, 0.6)])                        # pitch -0.197 rad: inside the window
    d = make_policy("paper-code").select(v, HeadState(0.0, 0.0), CTX)
    dist = abs(d.tilt)
    assert float(joint_time(dist, d.velocity, 8.0)) == pytest.approx(1.0)
    # window entered at once; travel guess max(1, L1) = 1; 1 + 1.5 s from the command
    assert d.dwell == pytest.approx(2.5 - 1.0)
    # a long move: window entered late, and the 5 s timeout of the Optimized server
    far = make_policy("paper-code", move_time=None, time_in_point=4.0)
    d = far.select(view([(0.3, 2.0, 1.0)]), HeadState(-1.3, 0.0), CTX)
    arrival = float(joint_time(abs(d.pan + 1.3), 2.0, 8.0))
    assert d.velocity is None and d.dwell == pytest.approx(5.0 - arrival)
    rr = make_policy("round-robin-code", move_time=None, time_in_point=4.0)
    d = rr.select(view([(0.3, 2.0, 1.0)]), HeadState(-1.3, 0.0), CTX)
    assert d.dwell > 5.0 - arrival                     # no timeout; travel stays 1 s


@pytest.mark.parametrize("dist", [0.05, 0.4, 1.2, 3.0])
def test_profile_helpers_agree_with_the_move_time(dist):
    v, a = 2.0, 8.0
    total = float(joint_time(dist, v, a))
    assert time_to_reach(dist, dist, v, a) == pytest.approx(total)
    assert time_to_reach(0.0, dist, v, a) == 0.0
    ts = [time_to_reach(x, dist, v, a) for x in np.linspace(0, dist, 30)]
    assert all(b >= t for t, b in zip(ts, ts[1:]))
    w = one_second_velocity(dist, 1.0, v, a)
    if dist < 2.0:    # a 1 s trapezoid at 8 rad/s^2 covers up to 2 rad (then 4 rad/s)
        assert w < v and float(joint_time(dist, w, a)) == pytest.approx(1.0)
    else:
        assert w == v


def test_points_join_with_the_head_of_the_lists_epoch_and_leave_it():
    p = make_policy("paper-code")
    v3 = view(LINE)
    for _ in range(4):
        p.select(v3, HeadState(0.0, 0.0), CTX)
    v4 = view(LINE + [(2.0, 0.3, 1.0)], ids=list(v3.ids) + ["t.b.0"])
    p.select(v4, HeadState(0.0, 0.0), CTX)
    assert p._epoch["t.b.0"] <= max(p._epoch[i] for i in v3.ids)
    p.select(view(LINE[:2], ids=v3.ids[:2]), HeadState(0.0, 0.0), CTX)
    assert set(p._list) == set(v3.ids[:2])


def test_scan_code_sweeps_the_code_angles_in_one_second_moves_without_dwell():
    v = view([(2.0, 0.6, 0.4), (2.0, -0.6, 1.2)])
    d = make_policy("scan-code").select(v, HeadState(0.0, 0.0), CTX)
    yaw = np.arctan2(v.xyz[:, 1], v.xyz[:, 0])
    pitch = np.arctan2(v.xyz[:, 2] - 1.0, v.xyz[:, 0])
    assert d.dwell == 0.0 and d.credit_mode == "sweep"
    assert min(yaw) <= d.pan <= max(yaw)             # a column of the code angles' box
    assert d.tilt == pytest.approx(min(pitch)) or d.tilt == pytest.approx(max(pitch))
    longer = max(abs(d.pan), abs(d.tilt))
    assert float(joint_time(longer, d.velocity, 8.0)) == pytest.approx(1.0)
