"""The motor dynamics model through the wire: the real SDK and our own bus on ``dynamics=motor``.

Registers and their defaults, lag behind the profile, gains that change the response, the
PWM limit, a stall against a hard stop (load, heat, overload), supply sag, determinism
whatever the read pattern, and the ways the model is chosen (URL, argument).
"""

from __future__ import annotations

import pytest
import serial
from dynamixel_sdk import COMM_SUCCESS

from neck_driver.bus import DynamixelBus
from neck_driver.control_table import (
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    MS_FOLLOWING_ERROR,
    MS_IN_POSITION,
    MS_PROFILE_ONGOING,
    Reg,
)
from neck_driver.fake import EmulatedServo, FakeBus, ServoFault, get_bus, profile_time
from neck_driver.fake.plant import Supply

STOP_TICK = 2048 + 1.0 * 4096 / (2 * 3.141592653589793)   # the stop at +1 rad


def motor(model="xl430-w250", **kwargs) -> EmulatedServo:
    return EmulatedServo(1, model, return_delay=0, dynamics="motor", **kwargs)


def reg_rw(ph, port, table, servo_id=1):
    """(read(reg), write(reg, value)) through the SDK, asserting success."""
    sizes = {1: (ph.read1ByteTxRx, ph.write1ByteTxRx), 2: (ph.read2ByteTxRx, ph.write2ByteTxRx),
             4: (ph.read4ByteTxRx, ph.write4ByteTxRx)}

    def read(reg):
        r = table[reg]
        value, result, _ = sizes[r.size][0](port, servo_id, r.address)
        assert result == COMM_SUCCESS
        if r.signed and value >= 1 << (8 * r.size - 1):
            value -= 1 << (8 * r.size)
        return value

    def write(reg, value):
        r = table[reg]
        result, error = sizes[r.size][1](port, servo_id, r.address, value & ((1 << 8 * r.size) - 1))
        assert (result, error) == (COMM_SUCCESS, 0)

    return read, write


@pytest.fixture
def rig(make_bus, sdk):
    """rig(servo) -> (bus, read, write) through the SDK on the test's SimClock."""
    def make(servo):
        bus, url = make_bus(servo)
        port, ph = sdk(url)
        return (bus, *reg_rw(ph, port, servo.table))
    return make


def test_registers_read_the_e_manual_defaults(rig):
    bus, read, _ = rig(motor())
    assert [read(r) for r in (Reg.POSITION_P_GAIN, Reg.POSITION_I_GAIN, Reg.POSITION_D_GAIN,
                              Reg.FEEDFORWARD_1ST_GAIN, Reg.FEEDFORWARD_2ND_GAIN)] == \
        [640, 0, 4000, 0, 0]
    assert read(Reg.GOAL_PWM) == read(Reg.PWM_LIMIT) == 885
    assert read(Reg.PRESENT_INPUT_VOLTAGE) == 120 and read(Reg.PRESENT_TEMPERATURE) == 30
    assert read(Reg.PRESENT_LOAD) == 0 and read(Reg.MOVING) == 0


def test_a_profiled_move_lags_its_trajectory_and_arrives_after_the_profile(rig, clock):
    bus, read, write = rig(motor())
    write(Reg.TORQUE_ENABLE, 1)
    write(Reg.PROFILE_ACCELERATION, 20)
    write(Reg.PROFILE_VELOCITY, 100)
    t0 = clock.now()
    write(Reg.GOAL_POSITION, 2048 + 1024)
    t3 = profile_time(1024, 100, 20)
    assert bus[1].arrival_time - t0 == pytest.approx(t3, abs=1e-9)   # the profile itself
    clock.set(t0 + 0.6)                                              # cruising
    lag = read(Reg.POSITION_TRAJECTORY) - read(Reg.PRESENT_POSITION)
    assert 20 < lag < 200
    assert read(Reg.MOVING) == 1 and read(Reg.MOVING_STATUS) & MS_PROFILE_ONGOING
    clock.set(t0 + t3 + 0.002)                                       # the profile is over
    status = read(Reg.MOVING_STATUS)
    assert not status & MS_PROFILE_ONGOING and not status & MS_IN_POSITION
    arrived = None
    while clock.now() < t0 + t3 + 1.0:
        clock.advance(0.005)
        if read(Reg.MOVING_STATUS) & MS_IN_POSITION:
            arrived = clock.now() - t0
            break
    assert arrived is not None and t3 < arrived < t3 + 0.5
    assert abs(read(Reg.PRESENT_POSITION) - (2048 + 1024)) <= 10 and read(Reg.MOVING) == 0


def step_response(url, clock, *, p_gain=None, size=256, seconds=0.8):
    """Positions (ticks from the start) every ms after a step of ``size`` ticks, through our
    own bus; Profile Velocity 0 makes the goal a step for the PID."""
    with DynamixelBus.open(url) as bus:
        if p_gain is not None:
            bus.write(1, Reg.POSITION_P_GAIN, p_gain)
        bus.write(1, Reg.TORQUE_ENABLE, 1)
        start = bus.read(1, Reg.PRESENT_POSITION)
        bus.write(1, Reg.GOAL_POSITION, start + size)
        out = []
        for _ in range(int(seconds * 1000)):
            clock.advance(0.001)
            out.append(bus.read(1, Reg.PRESENT_POSITION) - start)
    return out


def profiled_lag(url, clock, *, p_gain=None):
    """The largest lag behind the trajectory during a profiled 1024-tick move."""
    with DynamixelBus.open(url) as bus:
        if p_gain is not None:
            bus.write(1, Reg.POSITION_P_GAIN, p_gain)
        bus.write(1, Reg.TORQUE_ENABLE, 1)
        bus.write(1, Reg.PROFILE_ACCELERATION, 20)
        bus.write(1, Reg.PROFILE_VELOCITY, 100)
        bus.write(1, Reg.GOAL_POSITION, 2048 + 1024)
        lag = 0
        for _ in range(100):
            clock.advance(0.01)
            lag = max(lag, bus.read(1, Reg.POSITION_TRAJECTORY) - bus.read(1, Reg.PRESENT_POSITION))
    return lag


@pytest.mark.parametrize("model, default_p", [("xl430-w250", 640), ("xm430-w350", 800)])
def test_a_higher_p_gain_lags_less_and_overshoots_more(make_bus, clock, model, default_p):
    results = {}
    for p_gain in (default_p, 8 * default_p):
        _, url = make_bus(motor(model))
        steps = step_response(url, clock, p_gain=p_gain)
        _, url = make_bus(motor(model))
        results[p_gain] = (max(steps) - 256, profiled_lag(url, clock, p_gain=p_gain))
    (over_lo, lag_lo), (over_hi, lag_hi) = results[default_p], results[8 * default_p]
    assert over_lo <= 1 < over_hi        # the defaults hardly overshoot; 8 x P does
    assert lag_hi < lag_lo / 2


def test_zero_gains_leave_the_horn_where_it_is(rig, clock):
    bus, read, write = rig(motor())
    for reg in (Reg.POSITION_P_GAIN, Reg.POSITION_D_GAIN):
        write(reg, 0)
    write(Reg.TORQUE_ENABLE, 1)
    write(Reg.GOAL_POSITION, 3000)
    clock.advance(1.0)
    assert read(Reg.PRESENT_POSITION) == 2048 and read(Reg.PRESENT_PWM) == 0
    assert read(Reg.POSITION_TRAJECTORY) == 3000


def stall(rig, clock, servo, *, pwm_limit=None, shutdown=None):
    bus, read, write = rig(servo)
    if pwm_limit is not None:
        write(Reg.PWM_LIMIT, pwm_limit)
    if shutdown is not None:
        write(Reg.SHUTDOWN, shutdown)
    write(Reg.TORQUE_ENABLE, 1)
    write(Reg.GOAL_POSITION, 4000)            # beyond the stop at +1 rad
    clock.advance(0.5)
    return bus, read, write


def test_a_stall_against_a_stop_loads_heats_and_trips_overload_after_two_seconds(rig, clock):
    bus, read, write = stall(rig, clock, motor(stops=(-1.0, 1.0)))
    hit = bus[1].pushing_since
    assert hit is not None and hit < 0.5
    assert 0 < read(Reg.PRESENT_POSITION) - round(STOP_TICK) <= 8     # compliance
    assert read(Reg.PRESENT_LOAD) >= 950 and read(Reg.PRESENT_PWM) == 885
    assert read(Reg.MOVING_STATUS) & MS_FOLLOWING_ERROR and read(Reg.PRESENT_VELOCITY) == 0
    clock.set(hit + 1.99)
    assert read(Reg.HARDWARE_ERROR_STATUS) == 0 and read(Reg.PRESENT_TEMPERATURE) > 30
    clock.set(hit + 2.01)
    assert read(Reg.HARDWARE_ERROR_STATUS) == HW_OVERLOAD and read(Reg.TORQUE_ENABLE) == 0
    assert read(Reg.PRESENT_LOAD) == 0 and bus[1].pushing_since is None


def test_a_lower_pwm_limit_presses_gently_and_never_trips(rig, clock):
    bus, read, write = stall(rig, clock, motor(stops=(-1.0, 1.0)), pwm_limit=300)
    clock.advance(0.5)                                      # slower: it takes ~0.5 s to get there
    assert read(Reg.PRESENT_PWM) == 300
    assert 300 <= read(Reg.PRESENT_LOAD) <= 360            # ~300 / 885 of the stall current
    clock.advance(10.0)
    assert read(Reg.HARDWARE_ERROR_STATUS) == 0 and read(Reg.TORQUE_ENABLE) == 1


def test_without_overload_shutdown_a_stall_overheats_within_minutes(rig, clock):
    bus, read, write = stall(rig, clock, motor(stops=(-1.0, 1.0)), shutdown=0x14)
    temps = []
    while read(Reg.HARDWARE_ERROR_STATUS) == 0 and clock.now() < 300:
        temps.append(read(Reg.PRESENT_TEMPERATURE))
        clock.advance(5.0)
    assert read(Reg.HARDWARE_ERROR_STATUS) == HW_OVERHEATING
    assert 30 < clock.now() < 120 and temps == sorted(temps) and temps[-1] <= 72
    hot = read(Reg.PRESENT_TEMPERATURE)
    clock.advance(60.0)                                     # torque is off: it cools
    assert read(Reg.PRESENT_TEMPERATURE) < hot


def test_the_supply_sags_under_current_through_its_resistance(rig, clock):
    bus, read, write = stall(rig, clock, motor(stops=(-1.0, 1.0), supply=Supply(12.0, 1.0)))
    current = 12.0 / (8.555 + 1.0)                  # the stall current through 1 ohm more
    assert read(Reg.PRESENT_INPUT_VOLTAGE) == pytest.approx(10 * (12.0 - current), abs=1.5)
    write(Reg.GOAL_POSITION, 2048)                  # released: only the standby current
    clock.advance(1.0)
    assert read(Reg.PRESENT_INPUT_VOLTAGE) == round(10 * (12.0 - 1.0 * 0.052))


def test_a_sag_below_min_voltage_limit_trips_when_shutdown_enables_it(rig, clock):
    servo = motor(stops=(-1.0, 1.0), supply=Supply(11.5, 1.0),
                  registers={Reg.MIN_VOLTAGE_LIMIT: 110, Reg.SHUTDOWN: 0x35})
    bus, read, write = stall(rig, clock, servo)
    assert read(Reg.HARDWARE_ERROR_STATUS) == HW_INPUT_VOLTAGE and read(Reg.TORQUE_ENABLE) == 0


def test_a_lower_supply_runs_slower(rig, clock):
    speeds = []
    for volts in (12.0, 9.0):
        bus, read, write = rig(motor(registers={Reg.VELOCITY_LIMIT: 1023, Reg.OPERATING_MODE: 4}))
        bus[1].set_voltage(volts)
        write(Reg.TORQUE_ENABLE, 1)
        write(Reg.GOAL_POSITION, 2048 + 100_000)
        clock.advance(0.5)
        speeds.append(read(Reg.PRESENT_VELOCITY))
    assert speeds[1] / speeds[0] == pytest.approx(9.0 / 12.0, rel=0.03)


def test_xm430_reports_its_stall_current(rig, clock):
    bus, read, write = stall(rig, clock, motor("xm430-w350", stops=(-1.0, 1.0),
                                                 supply=Supply(12.0, 0.0)))
    assert read(Reg.PRESENT_CURRENT) * 2.69e-3 == pytest.approx(2.3, rel=0.03)   # data sheet


def test_the_motion_is_the_same_however_often_it_is_read(make_bus, sdk, clock):
    def run(reads_per_sample):
        servo = motor()
        _, url = make_bus(servo)
        port, ph = sdk(url)
        read, write = reg_rw(ph, port, servo.table)
        clock.set(float(int(clock.now()) + 1))   # both runs at the same phase of the 1 ms grid
        t0 = clock.now()
        write(Reg.TORQUE_ENABLE, 1)
        write(Reg.GOAL_POSITION, 2048 + 700)
        seen = []
        for j in range(1, 21):                    # every 30 ms for 0.6 s
            for k in range(1, reads_per_sample):
                clock.set(t0 + (j - 1 + k / reads_per_sample) * 0.03)
                read(Reg.PRESENT_VELOCITY)
            clock.set(t0 + j * 0.03)
            seen.append(read(Reg.PRESENT_POSITION))
        return seen
    assert run(30) == run(1)


def test_torque_off_the_horn_turns_by_hand_and_under_an_outside_torque(rig, clock):
    bus, read, write = rig(motor(stops=(-1.0, 1.0)))
    assert bus[1].move_by_hand(to=2300) == 2300
    bus[1].set_external_torque(0.5)                    # far above the friction
    clock.advance(0.5)
    assert read(Reg.PRESENT_POSITION) >= round(STOP_TICK)   # until the stop holds it
    write(Reg.TORQUE_ENABLE, 1)                        # the PID now holds against it
    held = read(Reg.PRESENT_POSITION)
    clock.advance(0.5)
    assert abs(read(Reg.PRESENT_POSITION) - held) <= 1
    with pytest.raises(ServoFault):
        EmulatedServo(2).set_external_torque(0.1)      # the ideal model has no torques


def test_the_model_is_chosen_by_name_and_a_bad_name_is_refused(make_bus):
    url = "fake://motor-url-test?servos=1:xl430-w250,2:xm430-w350&dynamics=motor&clock=sim"
    try:
        with serial.serial_for_url(url):
            assert [s.dynamics_name for s in get_bus("motor-url-test").servos] == ["motor"] * 2
    finally:
        from neck_driver.fake import unregister_bus
        unregister_bus("motor-url-test")
    with pytest.raises(serial.SerialException):
        serial.serial_for_url("fake://motor-url-bad?dynamics=warp")
    with pytest.raises(ValueError):
        EmulatedServo(1, dynamics="warp")
    with pytest.raises(ValueError):
        EmulatedServo(1, dynamics="motor", load="piano")
    assert FakeBus([EmulatedServo(1)]).servo(1).dynamics_name == "ideal"   # the default
