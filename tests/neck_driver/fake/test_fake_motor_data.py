"""The motor model against the published data: no-load speed, stall torque, the torque-speed
slope, and a plausible step response. The numbers are the e-manual's specification tables
(XL430-W250 and XM430-W350), written here again so that the check does not read the
constants it checks. Measured on the wire (Present Position over time, through the SDK),
the horn loaded from outside by ``set_external_torque`` as on a dynamometer."""

from __future__ import annotations

import math

import pytest
from dynamixel_sdk import COMM_SUCCESS

from neck_driver.control_table import Reg
from neck_driver.fake import EmulatedServo
from neck_driver.fake.plant import Supply

RPM = 2 * math.pi / 60
TICK = 2 * math.pi / 4096
# (model, volts, stall torque N m, stall current A, no-load rev/min), e-manual.
PUBLISHED = [("xl430-w250", 11.1, 1.4, 1.3, 57.0), ("xl430-w250", 12.0, 1.5, 1.4, 61.0),
             ("xm430-w350", 11.1, 3.8, 2.1, 43.0), ("xm430-w350", 12.0, 4.1, 2.3, 46.0)]


def speed(make_bus, sdk, clock, model, volts, torque):
    """Steady speed (rad/s) at full PWM against an outside ``torque`` (N m), no sag."""
    servo = EmulatedServo(1, model, return_delay=0, dynamics="motor", supply=Supply(volts, 0.0),
                          registers={Reg.VELOCITY_LIMIT: 1023, Reg.OPERATING_MODE: 4})
    _, url = make_bus(servo)
    port, ph = sdk(url)
    assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)
    servo.set_external_torque(-torque)
    assert ph.write4ByteTxRx(port, 1, 116, 2048 + 1_000_000) == (COMM_SUCCESS, 0)

    def position():
        value, result, _ = ph.read4ByteTxRx(port, 1, 132)
        assert result == COMM_SUCCESS
        return value

    clock.advance(0.5)                  # past the start-up transient
    x0 = position()
    clock.advance(0.5)
    return (position() - x0) * TICK / 0.5


@pytest.mark.parametrize("model, volts, stall_torque, stall_current, no_load_rpm", PUBLISHED)
def test_no_load_speed_stall_torque_and_slope_match_the_data_sheet(
        make_bus, sdk, clock, model, volts, stall_torque, stall_current, no_load_rpm):
    loads = [f * stall_torque for f in (0.0, 0.25, 0.5, 0.75)]
    speeds = [speed(make_bus, sdk, clock, model, volts, t) for t in loads]
    assert speeds[0] / RPM == pytest.approx(no_load_rpm, rel=0.015)
    n = len(loads)
    mt, mw = sum(loads) / n, sum(speeds) / n
    slope = sum((t - mt) * (w - mw) for t, w in zip(loads, speeds)) \
        / sum((t - mt) ** 2 for t in loads)                  # rad/s per N m, negative
    assert max(abs(mw + slope * (t - mt) - w) for t, w in zip(loads, speeds)) < 0.01  # a line
    assert (mt - mw / slope) == pytest.approx(stall_torque, rel=0.02)     # speed 0
    assert -1 / slope == pytest.approx(stall_torque / (no_load_rpm * RPM), rel=0.02)


@pytest.mark.parametrize("model", ["xl430-w250", "xm430-w350"])
def test_the_default_gains_give_a_fast_well_damped_step(make_bus, sdk, clock, model):
    servo = EmulatedServo(1, model, return_delay=0, dynamics="motor")
    _, url = make_bus(servo)
    port, ph = sdk(url)
    ph.write1ByteTxRx(port, 1, 64, 1)
    ph.write4ByteTxRx(port, 1, 116, 2048 + 256)      # Profile Velocity 0: a step for the PID
    xs = []
    for _ in range(600):
        clock.advance(0.001)
        xs.append(ph.read4ByteTxRx(port, 1, 132)[0] - 2048)
    rise = (next(k for k, x in enumerate(xs) if x >= 0.9 * 256)
            - next(k for k, x in enumerate(xs) if x >= 0.1 * 256))
    assert 50 <= rise <= 200                         # ms, 10 % to 90 %
    assert max(xs) <= 256 + 1                        # no overshoot to speak of
    assert abs(xs[-1] - 256) <= 2                    # settled, friction leaves a tick or two
