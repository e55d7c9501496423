"""Two-joint move planning: both joints arrive together, within each joint's caps."""

from __future__ import annotations

import pytest
from hypothesis import given
from hypothesis import strategies as st

from neck_driver import moves as m
from neck_driver import profile as pr
from neck_driver.errors import LimitError
from neck_driver.units import RAD_PER_TICK

pytestmark = pytest.mark.ideal_only("builds no servo")

SAME = {"pan": m.JointCaps("pan", 1, 2.0, 8.0, 83, 21),
        "tilt": m.JointCaps("tilt", 2, 2.0, 8.0, 83, 21)}
UNEQUAL = {"pan": m.JointCaps("pan", 1, 2.0, 8.0, 83, 21),
           "tilt": m.JointCaps("tilt", 2, 0.5, 2.0, 20, 5)}


def _arrivals(mode, caps, dist, regs):
    return {n: pr.arrival_ms(mode, dist[n], regs[n][1], regs[n][0], velocity_limit=caps[n].v_cap)
            for n in caps}


@pytest.mark.parametrize("caps", [SAME, UNEQUAL], ids=["same", "unequal"])
@pytest.mark.parametrize("mode", ["velocity", "time"])
@given(st.integers(0, 2000), st.integers(0, 2000))
def test_both_joints_arrive_together_within_their_caps(caps, mode, dp, dt):
    dist = {"pan": dp, "tilt": dt}
    regs, t_ms = m.plan_move(mode, caps, dist)
    arr = _arrivals(mode, caps, dist, regs)
    assert t_ms == pytest.approx(max(arr.values()))  # the prediction is the slower joint
    # together, where whole register units can say it: velocity-based, a slow short move
    # needs a Profile Velocity of a few units, and V = 5, A = 1 already means t1 = 320 ms
    if min(dp, dt) >= 100 and (mode == "time" or min(v for _, v in regs.values()) >= 10):
        assert abs(arr["pan"] - arr["tilt"]) <= 0.05 * t_ms + 5.0
    if mode == "velocity":
        for n, c in caps.items():
            assert 1 <= regs[n][0] <= c.a_cap and 1 <= regs[n][1] <= c.v_cap


def test_velocity_and_duration_requests_are_checked():
    for kwargs in ({"velocity": 2.5}, {"velocity": -1}, {"velocity": float("nan")},
                   {"velocity": True}, {"duration": 0}, {"duration": float("inf")},
                   {"velocity": 1.0, "duration": 1.0}):
        with pytest.raises(LimitError):
            m.plan_move("velocity", SAME, {"pan": 100, "tilt": 100}, **kwargs)
    with pytest.raises(LimitError) as e:
        m.plan_move("velocity", UNEQUAL, {"pan": 100, "tilt": 100}, velocity=1.0)
    assert e.value.joint == "tilt" and e.value.allowed == (0.0, 0.5)


def test_timing_excess_is_added_only_to_joints_that_move():
    caps = {"pan": m.JointCaps("pan", 1, 2.0, 8.0, 83, 21, timing_excess_s=0.1),
            "tilt": m.JointCaps("tilt", 2, 2.0, 8.0, 83, 21)}
    _, t_ms = m.plan_move("velocity", caps, {"pan": 0, "tilt": 500})
    assert t_ms == pytest.approx(pr.velocity_profile_ms(500, 83, 21))
    _, t_ms = m.plan_move("velocity", caps, {"pan": 500, "tilt": 0})
    assert t_ms == pytest.approx(pr.velocity_profile_ms(500, 83, 21) + 100.0)


@given(d=st.floats(0.0, 2000.0), spread=st.floats(0.0, 50.0), u=st.floats(-1300.0, 1300.0))
def test_a_time_based_moving_joint_brakes_hard_enough_wherever_the_horn_is_within_spread(
        d, spread, u):
    # The servo derives a = D / ((t3 - t1) t1) from the distance D it sees; any D within
    # ``spread`` of the planned one gives max_acceleration or more (t1 = 0: a dead stop).
    c = SAME["tilt"]
    plan = m.plan("time", {"tilt": c}, {"tilt": d}, {"tilt": u}, spread={"tilt": spread})
    t1, t3 = plan.registers["tilt"]
    a_max = c.max_acceleration / RAD_PER_TICK / 1e6          # tick/ms^2
    assert 0 <= t1 <= t3 // 2 + 1 and t3 >= 1
    for seen in (d - spread, d, d + spread):
        if t1 and seen > 0:
            assert seen / ((t3 - t1) * t1) >= a_max * (1 - 1e-9)
