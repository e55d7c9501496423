"""Property tests: the planner always ends at rest on target within its limits, and no
byte sequence from the host can crash the emulated bus."""

from __future__ import annotations

import math

from hypothesis import example, given, settings
from hypothesis import strategies as st

from neck_driver import protocol as p
from neck_driver.clock import SimClock
from neck_driver.fake import EmulatedServo, FakeBus
from neck_driver.fake.motion import plan

finite = st.floats(-5000, 5000, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(x0=finite, v0=st.floats(-3000, 3000), target=finite, vmax=st.floats(10, 2000),
       amax=st.one_of(st.floats(50, 50000), st.just(math.inf)))
# Already a hair faster than a triangle to the target allows (within the braking tolerance).
@example(x0=-6.617481999310997e-254, v0=0.001953125, target=0.0, vmax=10.0, amax=50.0)
def test_planner_ends_at_rest_on_target_continuously_and_within_limits(x0, v0, target, vmax, amax):
    traj = plan(1.0, x0, v0, target, vmax, amax)
    assert traj.at(traj.end + 1e-9) == (target, 0.0)
    assert traj.end - 1.0 < 1e4
    if math.isinf(amax):
        return
    x, v = x0, v0
    for seg in traj.segments:
        assert abs(seg.x0 - x) < 1e-6 * max(1.0, abs(x)) and abs(seg.v0 - v) < 1e-6 * max(1.0, abs(v))
        assert abs(seg.a) <= amax * (1 + 1e-12)
        x, v = seg.at(seg.t1)
        assert abs(v) <= max(vmax, abs(v0)) * (1 + 1e-9) + 1e-6
    assert abs(x - target) < 1e-6 * max(1.0, abs(target)) and abs(v) < 1e-6 * max(1.0, vmax)


instructions = st.sampled_from([p.PING, p.READ, p.WRITE, p.REG_WRITE, p.ACTION, p.FACTORY_RESET,
                                p.REBOOT, p.CLEAR, p.SYNC_READ, p.SYNC_WRITE, p.FAST_SYNC_READ,
                                p.BULK_READ, p.BULK_WRITE, p.FAST_BULK_READ, 0x55, 0x77])


# Parameters either anything, or an address inside the table and a few data bytes, so that
# writes and reads reach real registers (goals, limits, torque, modes) often.
params = st.one_of(st.binary(max_size=24),
                   st.builds(lambda a, d: p.u16(a) + d, st.integers(0, 150),
                             st.binary(min_size=1, max_size=8)))


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.sampled_from([1, 2, 0xFE, 9]), instructions, params,
                          st.floats(0, 0.5)), max_size=12),
       st.binary(max_size=16))
def test_no_host_traffic_crashes_the_bus(packets, noise):
    clock = SimClock()
    bus = FakeBus([EmulatedServo(1, return_delay=0, stops=(-1, 1)),
                   EmulatedServo(2, "xm430-w350", return_delay=0)], clock=clock)
    bus.handle(p.encode_instruction(0xFE, p.WRITE, p.u16(64) + b"\x01"))
    for servo_id, inst, params, dt in packets:
        bus.handle(noise)
        bus.handle(p.encode_instruction(servo_id, inst, params))
        clock.advance(dt)
        for item in p.StreamDecoder().feed(bus.receive(4096, 0.001)):
            assert not isinstance(item, p.DecodeError)
    clock.advance(5.0)
    for servo in bus.servos:
        for register in servo.table:
            servo.get(register.reg)
