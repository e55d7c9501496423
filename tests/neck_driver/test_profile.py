"""Profile timing: the e-manual's formulas, their inverses, and the emulator's own copy."""

from __future__ import annotations

import math

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from neck_driver import profile as pr
from neck_driver import units as u

pytestmark = pytest.mark.ideal_only("builds no servo")

D = st.integers(1, 4095)
V = st.integers(1, 1023)
A = st.integers(1, 32767)


def test_the_e_manual_example():
    t1, t2, t3 = pr.velocity_profile_times_ms(1024, 100, 20)
    assert (t1, t2) == (320.0, 655.36)
    assert t3 == pytest.approx(975.36)
    assert round(pr.velocity_profile_ms(1024, 100, 20)) == 975


def test_triangular_rectangular_and_no_profile():
    # sqrt(A D) = sqrt(2000) = 44.7 <= V = 100: triangle, t3 = 128 sqrt(D / A)
    assert pr.velocity_profile_ms(100, 100, 20) == pytest.approx(128 * math.sqrt(5))
    assert pr.velocity_profile_ms(1000, 50, 0) == pytest.approx(64 * 1000 / 50)
    assert pr.velocity_profile_ms(1000, 0, 20, velocity_limit=265) == pytest.approx(
        64 * 1000 / 265)
    with pytest.raises(ValueError):
        pr.velocity_profile_ms(1000, 0, 20)
    assert pr.velocity_profile_ms(0, 100, 20) == 0.0
    # the servo caps Profile Velocity at the Velocity Limit
    assert pr.velocity_profile_ms(4000, 500, 0, velocity_limit=100) == pytest.approx(2560)


def test_time_based_profile_is_t3_and_joints_arrive_with_the_slowest():
    assert pr.time_profile_ms(1234, 800, 200) == 800.0
    assert pr.time_profile_ms(0, 800, 200) == 0.0
    assert pr.arrival_ms("time", 10, 500, 100) == 500.0
    assert pr.joint_arrival_ms("velocity", [(1024, 100, 20), (100, 100, 20)]) == \
        pytest.approx(975.36)
    with pytest.raises(ValueError):
        pr.arrival_ms("bogus", 1, 1, 1)


@given(D, V, A)
def test_register_formulas_agree_with_the_emulator(d, v, a):
    from neck_driver.fake.motion import profile_time
    assert pr.velocity_profile_ms(d, v, a) == pytest.approx(profile_time(d, v, a) * 1000)
    assert pr.time_profile_ms(d, v, a) == pytest.approx(
        profile_time(d, v, a, time_based=True) * 1000)


@given(D, V, A)
def test_trapezoid_and_triangle_meet_at_the_boundary(d, v, a):
    t1, t2, t3 = pr.velocity_profile_times_ms(d, v, a)
    assert t3 >= 128 * math.sqrt(d / a) - 1e-6  # a triangle is the fastest at this A
    assert t3 >= 64 * d / v - 1e-6               # nothing beats cruising at V throughout


@given(D, D, V, A)
def test_synchronized_velocity_profiles_arrive_together(d1, d2, v, a):
    regs = pr.synchronize_velocity_based([d1, d2], v, a)
    times = [pr.velocity_profile_ms(d, r.velocity, r.acceleration) for d, r in zip((d1, d2), regs)]
    longest = max(times)
    # rounding the scaled registers to whole units costs at most a few percent (or ~1 unit)
    assume(min(r.velocity for r in regs) >= 10 and min(r.acceleration for r in regs) >= 10)
    assert abs(times[0] - times[1]) <= 0.06 * longest + 1.0


@given(D, A, st.floats(1.0, 5.0))
def test_velocity_for_duration_inverts_the_formula(d, a, factor):
    fastest = 128 * math.sqrt(d / a)
    want = fastest * factor
    r = pr.velocity_profile_for_duration(d, want, a)
    assert r is not None and 1 <= r.acceleration <= a and r.velocity >= 1
    got = pr.velocity_profile_ms(d, r.velocity, r.acceleration)
    # whole register units: within 2 % (or a few ms) of the asked time, wherever the
    # registers have the resolution (one unit of A moves t1 by t1 / A)
    assume(r.acceleration >= 10 and r.velocity >= 10)
    assert abs(got - want) <= 0.02 * want + 3.0


@pytest.mark.parametrize("d,want,a", [(261, 1500.0, 21), (1024, 975.36, 20), (4000, 3000, 21),
                                      (50, 600.0, 21), (10, 300.0, 5)])
def test_velocity_for_duration_examples(d, want, a):
    r = pr.velocity_profile_for_duration(d, want, a)
    assert pr.velocity_profile_ms(d, r.velocity, r.acceleration) == pytest.approx(want, rel=0.035,
                                                                                  abs=2.0)


def test_velocity_for_duration_refuses_the_impossible():
    assert pr.velocity_profile_for_duration(1024, 100.0, 20) is None


@given(st.floats(0.001, 3.0), st.floats(0.05, 5.0), st.floats(0.5, 50.0))
def test_time_based_registers_respect_the_acceleration(dist, duration, amax):
    r = pr.time_profile_for_duration(dist, duration, amax)
    if r is None:
        assert duration < 2 * math.sqrt(dist / amax) + 0.002
        return
    t1, t3 = r.acceleration / 1000, r.velocity / 1000
    assert 0 < t1 <= t3 / 2 + 1e-9 and t3 >= duration - 1e-9
    peak = dist / (t3 - t1)
    assert peak / t1 <= amax * (1 + 1e-6)


@given(st.floats(1e-3, 3.0), st.floats(0.1, 6.0), st.floats(0.4, 50.0))
def test_si_move_time_and_its_inverse(dist, v, a):
    t = pr.move_time(dist, v, a)
    if dist < v * v / a:
        assert t == pytest.approx(2 * math.sqrt(dist / a))
    else:
        assert t == pytest.approx(dist / v + v / a)
    peak = pr.peak_velocity_for_duration(dist, t, a)
    assert peak == pytest.approx(min(v, math.sqrt(dist * a)), rel=1e-6, abs=1e-9)


def test_si_and_register_formulas_agree_after_conversion():
    dist, v, a = 1.5, 2.0, 8.0
    d = round(dist / u.RAD_PER_TICK)
    vu, au = v / u.RAD_S_PER_VELOCITY_UNIT, a / u.RAD_S2_PER_ACCELERATION_UNIT
    reg = pr.velocity_profile_ms(d, round(vu), round(au)) / 1000
    assert reg == pytest.approx(pr.move_time(dist, v, a), rel=0.02)
    assert pr.move_time(1.0, 2.0, math.inf) == 0.5


def test_covered_fraction_shape():
    assert pr.covered_fraction(0, 100, 500) == 0.0
    assert pr.covered_fraction(500, 100, 500) == 1.0
    assert pr.covered_fraction(250, 100, 500) == pytest.approx(0.5)
    assert pr.covered_fraction(50, 0, 100) == pytest.approx(0.5)
    xs = [pr.covered_fraction(t, 120, 400) for t in range(0, 401, 5)]
    assert all(b >= a for a, b in zip(xs, xs[1:]))
    assert pr.profile_shape_ms("velocity", 1024, 100, 20) == (320.0, pytest.approx(975.36))
    assert pr.profile_shape_ms("time", 1024, 800, 500) == (400.0, 800.0)
