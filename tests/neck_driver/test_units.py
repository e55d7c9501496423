"""Unit conversions: exact in both directions, with direction (reverse) and zero offset."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from neck_driver import units as u

pytestmark = pytest.mark.ideal_only("builds no servo")

ticks = st.integers(0, 4095)
offsets = st.integers(-2047, 2047)
reverse = st.booleans()


def test_unit_constants_match_the_e_manual():
    assert u.RAD_PER_TICK == pytest.approx(math.radians(0.087890625))
    assert u.RAD_S_PER_VELOCITY_UNIT == pytest.approx(0.229 * 2 * math.pi / 60)
    assert u.RAD_S_PER_VELOCITY_UNIT == pytest.approx(0.02398, abs=1e-5)
    assert u.RAD_S2_PER_ACCELERATION_UNIT == pytest.approx(214.577 * 2 * math.pi / 3600)
    assert u.RAD_S2_PER_ACCELERATION_UNIT == pytest.approx(0.3745, abs=1e-4)


def test_centre_is_zero_and_direction_and_offset_apply():
    assert u.ticks_to_rad(2048) == 0.0
    assert u.ticks_to_rad(3072) == pytest.approx(math.pi / 2)
    assert u.ticks_to_rad(3072, reverse=True) == pytest.approx(-math.pi / 2)
    assert u.ticks_to_rad(2148, zero_offset=100) == 0.0
    assert u.rad_to_ticks(math.pi / 2) == 3072
    assert u.rad_to_ticks(math.pi / 2, reverse=True) == 1024
    assert u.rad_to_ticks(0.0, reverse=True, zero_offset=-50) == 1998


@given(ticks, reverse, offsets)
def test_ticks_to_rad_to_ticks_is_exact(t, rev, off):
    assert u.rad_to_ticks(u.ticks_to_rad(t, reverse=rev, zero_offset=off),
                          reverse=rev, zero_offset=off) == t


@given(st.floats(-3.0, 3.0), reverse, offsets)
def test_rad_to_ticks_to_rad_within_half_a_tick(q, rev, off):
    back = u.ticks_to_rad(u.rad_to_ticks(q, reverse=rev, zero_offset=off),
                          reverse=rev, zero_offset=off)
    assert abs(back - q) <= u.RAD_PER_TICK / 2 + 1e-12


@given(st.integers(-1023, 1023), reverse)
def test_velocity_round_trip_and_sign(v, rev):
    rad_s = u.velocity_to_rad_s(v, reverse=rev)
    assert u.rad_s_to_velocity(rad_s, reverse=rev) == v
    assert math.copysign(1, rad_s) == math.copysign(1, -v if rev else v) or v == 0


@given(st.integers(0, 32767))
def test_acceleration_round_trip(a):
    assert u.rad_s2_to_acceleration(u.acceleration_to_rad_s2(a)) == a


@given(st.integers(1, 32767))
def test_caps_are_exact_on_multiples_and_never_exceed(n):
    assert u.velocity_cap_units(n * u.RAD_S_PER_VELOCITY_UNIT) == n
    assert u.acceleration_cap_units(n * u.RAD_S2_PER_ACCELERATION_UNIT) == n
    x = (n + 0.5) * u.RAD_S_PER_VELOCITY_UNIT
    assert u.velocity_cap_units(x) * u.RAD_S_PER_VELOCITY_UNIT <= x


def test_caps_never_round_to_zero_which_means_unlimited():
    assert u.velocity_cap_units(1e-6) == 1
    assert u.acceleration_cap_units(1e-6) == 1
    with pytest.raises(ValueError):
        u.velocity_cap_units(0.0)
    with pytest.raises(ValueError):
        u.acceleration_cap_units(float("nan"))


def test_non_finite_inputs_are_refused():
    for bad in (float("nan"), float("inf"), -float("inf")):
        with pytest.raises(ValueError):
            u.rad_to_ticks(bad)
        with pytest.raises(ValueError):
            u.rad_s_to_velocity(bad)


@given(st.floats(-3.0, 0.0), st.floats(0.01, 3.0), reverse, st.integers(-900, 900))
def test_tick_range_is_ordered_and_inside_the_joint_range(lo, span, rev, off):
    hi = min(lo + span, 3.0)
    j = u.JointUnits(rev, off)
    tlo, thi = j.tick_range(lo, hi)
    assert tlo <= thi
    for t in (tlo, thi):
        assert lo - 1e-9 <= j.to_rad(t) <= hi + 1e-9
    # and nothing more than one tick of the range is given away at either end
    ends = sorted((j.to_rad(tlo), j.to_rad(thi)))
    assert ends[0] - lo < u.RAD_PER_TICK + 1e-9 and hi - ends[1] < u.RAD_PER_TICK + 1e-9


def test_joint_units_bind_direction_and_zero():
    j = u.JointUnits(reverse=True, zero_offset=10)
    assert j.to_ticks(0.0) == 2058
    assert j.to_rad(2058) == 0.0
    assert j.velocity(10) == pytest.approx(-10 * u.RAD_S_PER_VELOCITY_UNIT)


def test_load_voltage_scaling():
    assert u.load_fraction(500, has_current=False) == pytest.approx(0.5)
    assert u.load_fraction(500, has_current=False, reverse=True) == pytest.approx(-0.5)
    assert u.load_fraction(1193, has_current=True) == pytest.approx(1.0)
    assert u.voltage_volts(120) == pytest.approx(12.0)
