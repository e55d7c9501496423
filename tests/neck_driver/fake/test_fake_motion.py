"""Motion of the emulated servo: the e-manual's profile timing, mid-move goals, hard stops,
overload, moving by hand. Everything runs on a SimClock through the wire (SDK writes)."""

from __future__ import annotations

import math

import pytest
from dynamixel_sdk import COMM_SUCCESS

from neck_driver.control_table import (
    HW_OVERLOAD,
    MS_FOLLOWING_ERROR,
    MS_IN_POSITION,
    MS_PROFILE_ONGOING,
)
from neck_driver.fake import EmulatedServo, ServoFault, profile_time
from neck_driver.fake.motion import Joint, Profile, plan

TORQUE, GOAL, PRESENT = 64, 116, 132
PROFILE_ACC, PROFILE_VEL, DRIVE_MODE = 108, 112, 10


def write(ph, port, servo_id, address, size, value):
    fn = {1: ph.write1ByteTxRx, 2: ph.write2ByteTxRx, 4: ph.write4ByteTxRx}[size]
    result, error = fn(port, servo_id, address, value & ((1 << (8 * size)) - 1))
    assert (result, error) == (COMM_SUCCESS, 0)


def read(ph, port, servo_id, address, size, signed=False):
    fn = {1: ph.read1ByteTxRx, 2: ph.read2ByteTxRx, 4: ph.read4ByteTxRx}[size]
    value, result, error = fn(port, servo_id, address)
    assert result == COMM_SUCCESS
    if signed and value >= 1 << (8 * size - 1):
        value -= 1 << (8 * size)
    return value


def test_manual_example_975_ms():
    assert profile_time(1024, 100, 20) == pytest.approx(0.97536, abs=1e-12)
    # 64 V / A = 320 ms, 64 D / V = 655.36 ms: t3 = t1 + t2.
    assert profile_time(1024, 100, 20) == pytest.approx((320 + 655.36) / 1000)


@pytest.mark.parametrize("d,v,a", [
    (1024, 100, 20),    # the manual's example, trapezoid
    (1000, 200, 50),    # trapezoid
    (100, 300, 10),     # triangular: sqrt(A D) = 31.6 <= V
    (2000, 50, 0),      # A = 0: rectangular
    (1500, 0, 20),      # V = 0: no profile, steps at Velocity Limit (265)
    (1500, 500, 30),    # V above Velocity Limit: capped at 265
    (7, 1, 1),          # tiny triangle
])
def test_velocity_profile_arrival_matches_the_manual(dxl, clock, d, v, a):
    bus, port, ph = dxl
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, PROFILE_ACC, 4, a)
    write(ph, port, 1, PROFILE_VEL, 4, v)
    t0 = clock.now()
    write(ph, port, 1, GOAL, 4, 2048 + d)
    expected = profile_time(d, v, a, velocity_limit=265)
    assert bus[1].arrival_time - t0 == pytest.approx(expected, rel=1e-9, abs=1e-9)
    # Observed on the wire: profile ongoing just before t3, in position just after.
    clock.set(t0 + expected - 1e-4)
    status = read(ph, port, 1, 123, 1)
    assert status & MS_PROFILE_ONGOING and not status & MS_IN_POSITION
    clock.set(t0 + expected + 1e-4)
    status = read(ph, port, 1, 123, 1)
    assert status & MS_IN_POSITION and not status & MS_PROFILE_ONGOING
    assert read(ph, port, 1, PRESENT, 4) == 2048 + d
    assert read(ph, port, 1, 122, 1) == 0


@pytest.mark.parametrize("d,t3,t1", [(1024, 1000, 300), (500, 400, 400), (2000, 750, 0),
                                     (100, 2000, 1000)])
def test_time_based_profile_arrives_after_profile_velocity_ms(dxl, clock, d, t3, t1):
    bus, port, ph = dxl
    write(ph, port, 1, DRIVE_MODE, 1, 0x04)
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, PROFILE_ACC, 4, t1)
    write(ph, port, 1, PROFILE_VEL, 4, t3)
    t0 = clock.now()
    write(ph, port, 1, GOAL, 4, 2048 - d // 2)
    assert bus[1].arrival_time - t0 == pytest.approx(t3 / 1000, rel=1e-9)
    assert profile_time(d, t3, t1, time_based=True) == t3 / 1000


def test_two_axes_with_the_same_time_based_t3_arrive_together(dxl, clock):
    bus, port, ph = dxl
    for sid, _goal in ((1, 3000), (2, 1900)):
        ph.write1ByteTxRx(port, sid, DRIVE_MODE, 4)
        ph.write1ByteTxRx(port, sid, TORQUE, 1)
        ph.write4ByteTxRx(port, sid, PROFILE_ACC, 200)
        ph.write4ByteTxRx(port, sid, PROFILE_VEL, 800)
    t0 = clock.now()
    ph.write4ByteTxRx(port, 1, GOAL, 3000)
    ph.write4ByteTxRx(port, 2, GOAL, 1900)
    assert bus[1].arrival_time == pytest.approx(t0 + 0.8)
    assert bus[2].arrival_time == pytest.approx(t0 + 0.8)


def test_cruise_velocity_and_moving_flag(dxl, clock):
    bus, port, ph = dxl
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, PROFILE_ACC, 4, 50)
    write(ph, port, 1, PROFILE_VEL, 4, 120)
    write(ph, port, 1, GOAL, 4, 4000)
    clock.advance(0.5)
    assert read(ph, port, 1, 128, 4, signed=True) == 120
    assert read(ph, port, 1, 122, 1) == 1
    assert read(ph, port, 1, 123, 1) >> 4 == 3  # trapezoidal profile
    assert read(ph, port, 1, 126, 2) != 0       # some load while moving


def test_reverse_drive_mode_mirrors_the_direction(dxl, clock):
    bus, port, ph = dxl
    write(ph, port, 1, DRIVE_MODE, 1, 0x01)
    bus[1].move_by_hand(100)
    assert read(ph, port, 1, PRESENT, 4) == 2048 - 100
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, GOAL, 4, 2548)
    clock.advance(2)
    assert bus[1].physical_position == pytest.approx(2048 - 500)


def test_homing_offset_adds_to_present_position(dxl, clock):
    bus, port, ph = dxl
    write(ph, port, 1, 20, 4, 300)
    assert read(ph, port, 1, PRESENT, 4) == 2048 + 300
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, GOAL, 4, 3000)
    clock.advance(3)
    assert read(ph, port, 1, PRESENT, 4) == 3000
    assert bus[1].physical_position == pytest.approx(2700)


def test_new_goal_mid_move_continues_from_present_position_and_velocity():
    prof = Profile(1000.0, 2000.0)
    j = Joint(0.0)
    j.hold(0.0)
    j.move_to(0.0, 3000.0, prof)
    x_before, v_before = j.state(0.8)
    j.move_to(0.8, 500.0, prof)          # reverse while moving fast
    x_after, v_after = j.state(0.8)
    assert (x_after, v_after) == pytest.approx((x_before, v_before))
    for t in (0.801, 1.0, 1.5):          # velocity changes at most at the acceleration
        assert abs(j.state(t)[1] - v_before) <= 2000.0 * (t - 0.8) + 1e-6
    assert j.state(j.arrival + 1e-6) == (500.0, 0.0)


def test_planner_from_rest_matches_formula_in_si():
    # t = D/v + v/a when D >= v^2/a, else 2 sqrt(D/a).
    for d, v, a in ((1000, 100, 50), (10, 100, 50), (5000, 400, 100)):
        traj = plan(0.0, 0.0, 0.0, d, v, a)
        expected = d / v + v / a if d >= v * v / a else 2 * math.sqrt(d / a)
        assert traj.end == pytest.approx(expected, rel=1e-12)


def stopped_servo(make_bus, sdk, **kwargs):
    bus, url = make_bus(EmulatedServo(1, return_delay=0, stops=(-1.0, 1.0), **kwargs))
    port, ph = sdk(url)
    return bus, port, ph


def stop_tick(rad):
    return 2048 + rad * 4096 / (2 * math.pi)


def test_hard_stop_holds_position_with_high_load(make_bus, sdk, clock):
    bus, port, ph = stopped_servo(make_bus, sdk)
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, GOAL, 4, 4000)         # beyond the stop at +1 rad (tick 2700)
    clock.advance(1.0)
    assert read(ph, port, 1, PRESENT, 4) == round(stop_tick(1.0))
    assert read(ph, port, 1, 126, 2, signed=True) >= 900   # ~100 % load
    assert read(ph, port, 1, 123, 1) & MS_FOLLOWING_ERROR
    assert read(ph, port, 1, 128, 4) == 0
    assert read(ph, port, 1, 64, 1) == 1


def test_pushing_trips_overload_after_two_seconds_and_reboot_clears_it(make_bus, sdk, clock):
    bus, port, ph = stopped_servo(make_bus, sdk)
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, GOAL, 4, 100)           # beyond the stop at -1 rad
    clock.advance(0.5)
    t_hit = bus[1].pushing_since
    # Profile Velocity 0 steps at Velocity Limit 265: 651.9 ticks to the stop in 157 ms.
    assert t_hit == pytest.approx(0.0 + (2048 - stop_tick(-1.0)) / (265 * 15.625), abs=1e-3)
    clock.set(t_hit + 1.99)
    _, result, error = ph.ping(port, 1)
    assert (result, error) == (COMM_SUCCESS, 0)
    clock.set(t_hit + 2.01)
    _, result, error = ph.ping(port, 1)
    assert result == COMM_SUCCESS and error == 0x80               # the alert bit
    value, result, error = ph.read1ByteTxRx(port, 1, 70)
    assert (value, error) == (HW_OVERLOAD, 0x80)
    assert ph.read1ByteTxRx(port, 1, 64)[0] == 0                  # torque dropped
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0x80)
    assert ph.read1ByteTxRx(port, 1, 64)[0] == 0                  # and stays off
    assert ph.reboot(port, 1) == (COMM_SUCCESS, 0x80)             # reply sent before reboot
    assert ph.ping(port, 1)[1:] == (COMM_SUCCESS, 0)
    assert ph.read1ByteTxRx(port, 1, 70)[0] == 0
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)


def test_no_overload_when_shutdown_bit_is_clear(make_bus, sdk, clock):
    bus, port, ph = stopped_servo(make_bus, sdk)
    write(ph, port, 1, 63, 1, 0x14)            # overheating + shock, not overload
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, GOAL, 4, 4000)
    clock.advance(30)
    assert ph.ping(port, 1)[1:] == (COMM_SUCCESS, 0)
    assert read(ph, port, 1, 126, 2, signed=True) == 1000


def test_goal_back_inside_releases_the_push(make_bus, sdk, clock):
    bus, port, ph = stopped_servo(make_bus, sdk)
    write(ph, port, 1, TORQUE, 1, 1)
    write(ph, port, 1, GOAL, 4, 4000)
    clock.advance(1.5)
    write(ph, port, 1, GOAL, 4, 2048)
    clock.advance(1.0)                          # 2.5 s after the hit, but no longer pushing
    assert ph.ping(port, 1)[1:] == (COMM_SUCCESS, 0)
    assert read(ph, port, 1, PRESENT, 4) == 2048


def test_move_by_hand_needs_torque_off_and_respects_stops(make_bus, sdk, clock):
    bus, port, ph = stopped_servo(make_bus, sdk)
    servo = bus[1]
    assert servo.move_by_hand(-10_000) == round(stop_tick(-1.0))
    assert read(ph, port, 1, PRESENT, 4) == round(stop_tick(-1.0))
    assert servo.move_by_hand(to=2100) == 2100
    write(ph, port, 1, TORQUE, 1, 1)
    with pytest.raises(ServoFault):
        servo.move_by_hand(5)
    assert read(ph, port, 1, GOAL, 4) == 2100   # torque on holds where it was


def test_overheating_and_voltage_alerts_on_demand(dxl, clock):
    bus, port, ph = dxl
    write(ph, port, 1, TORQUE, 1, 1)
    bus[1].set_voltage(11.1)
    assert read(ph, port, 1, 144, 2) == 111
    bus[1].set_voltage(5.0)                     # below Min Voltage Limit, not in Shutdown
    assert ph.ping(port, 1)[2] == 0
    bus[1].set_temperature(90)                  # above Temperature Limit 72: overheating
    assert ph.ping(port, 1)[2] == 0x80
    assert ph.read1ByteTxRx(port, 1, 70)[0] == 0x04
    assert ph.read1ByteTxRx(port, 1, 146)[0] == 90
    bus[2].trip_alert(0x01)
    assert ph.read1ByteTxRx(port, 2, 70)[:3:2] == (0x01, 0x80)
