"""Neck over the emulated pair: handshake, EEPROM, limits on the wire, timing, recovery."""

from __future__ import annotations

import dataclasses
import math
import random

import pytest

from neck_driver import protocol as p
from neck_driver.config import default_config
from neck_driver.control_table import DRIVE_TIME_BASED, HW_OVERLOAD, MODE_POSITION, Reg
from neck_driver.errors import (
    HardwareAlert,
    LimitError,
    ModelMismatch,
    NeckError,
    ServoError,
    ServoTimeout,
)
from neck_driver.neck import Neck
from neck_driver.units import RAD_PER_TICK


def _cfg(profile="velocity", **joint_changes):
    cfg = default_config()
    pan = dataclasses.replace(cfg.pan, **joint_changes.get("pan", {}))
    tilt = dataclasses.replace(cfg.tilt, **joint_changes.get("tilt", {}))
    return dataclasses.replace(cfg, pan=pan, tilt=tilt,
                               bus=dataclasses.replace(cfg.bus, profile=profile))


@pytest.fixture
def head(emulated):
    url, fake, clock = emulated()
    neck = Neck.connect(url, clock=clock)
    yield neck, fake, clock
    neck.close()


def _history(fake, since=0):
    return list(fake.history)[since:]


def _eeprom_writes(entries):
    out = []
    for h in entries:
        i = h.instruction
        if i.instruction == p.WRITE and (i.params[0] | i.params[1] << 8) < 64:
            out.append((i.id, i.params[0] | i.params[1] << 8))
    return out


def test_connect_applies_the_configuration(head):
    neck, fake, _ = head
    cfg = default_config()
    for j in (cfg.pan, cfg.tilt):
        s = fake.servo(j.id)
        lo, hi = j.units.tick_range(j.min, j.max)
        assert s.get(Reg.OPERATING_MODE) == MODE_POSITION
        assert s.get(Reg.RETURN_DELAY_TIME) == 0
        assert (s.get(Reg.MIN_POSITION_LIMIT), s.get(Reg.MAX_POSITION_LIMIT)) == (lo, hi)
        assert s.get(Reg.VELOCITY_LIMIT) == 83  # floor(2.0 rad/s / 0.02398)
        assert s.get(Reg.DRIVE_MODE) & DRIVE_TIME_BASED == 0
        assert s.torque
    assert set(neck.applied["pan"]) == {Reg.RETURN_DELAY_TIME, Reg.VELOCITY_LIMIT,
                                        Reg.MIN_POSITION_LIMIT, Reg.MAX_POSITION_LIMIT}
    assert neck.bus.port.return_delay_us == 0.0


def test_eeprom_is_written_only_when_it_differs_and_with_torque_off(emulated):
    url, fake, clock = emulated()
    Neck.connect(url, clock=clock).close()          # first: writes, torque left on
    n = len(fake.history)
    with Neck.connect(url, clock=clock) as neck:    # same config: nothing to write
        assert neck.applied == {"pan": {}, "tilt": {}}
    assert _eeprom_writes(_history(fake, n)) == []
    n = len(fake.history)
    faster = _cfg(pan={"max_velocity": 3.0})
    with Neck.connect(url, faster, clock=clock) as neck:
        assert neck.applied["pan"] == {Reg.VELOCITY_LIMIT: (83, 125)}
        assert neck.applied["tilt"] == {}
    entries = _history(fake, n)
    assert _eeprom_writes(entries) == [(1, 44)]
    # torque went off before the EEPROM write and came back after it (the emulator would
    # have answered Access Error otherwise)
    torque = [(k, h.instruction.params[2]) for k, h in enumerate(entries)
              if h.instruction.instruction == p.WRITE and h.instruction.id == 1
              and h.instruction.params[0] == 64]
    eeprom_at = next(k for k, h in enumerate(entries) if h.instruction.instruction == p.WRITE
                     and h.instruction.params[0] == 44)
    assert [v for k, v in torque if k < eeprom_at][-1] == 0
    assert [v for k, v in torque if k > eeprom_at][0] == 1
    assert fake.servo(1).torque and fake.servo(1).get(Reg.VELOCITY_LIMIT) == 125


def test_eeprom_is_read_back_and_verified(emulated, monkeypatch):
    url, fake, clock = emulated()
    from neck_driver.bus import DynamixelBus
    real_write = DynamixelBus.write

    def lossy(self, sid, reg, value):  # a servo that keeps another value than it was sent
        real_write(self, sid, reg, value + 1 if reg is Reg.VELOCITY_LIMIT else value)

    monkeypatch.setattr(DynamixelBus, "write", lossy)
    with pytest.raises(ServoError) as e:
        Neck.connect(url, clock=clock)
    assert e.value.servo_id == 1


def test_handshake_model_mismatch_and_missing_servo(emulated):
    url, fake, clock = emulated()
    with pytest.raises(ModelMismatch) as e:
        Neck.connect(url, _cfg(tilt={"model": "xm430-w350"}), clock=clock)
    assert (e.value.servo_id, e.value.expected, e.value.found) == (2, 1020, 1060)
    with pytest.raises(ServoTimeout) as e:
        Neck.connect(url, _cfg(pan={"id": 7}), clock=clock)
    assert e.value.servo_id == 7
    assert _eeprom_writes(_history(fake)) == []


@pytest.mark.parametrize("pan,tilt,joint", [
    (2.5, 0.0, "pan"), (-1.95, 0.0, "pan"), (0.0, 0.7, "tilt"), (0.0, -1.31, "tilt"),
    (math.nan, 0.0, "pan"), (0.0, math.inf, "tilt"), (-math.inf, 0.0, "pan"),
    ("0.1", 0.0, "pan"), (True, 0.0, "pan"), (0.0, None, "tilt"),
])
def test_targets_outside_the_limits_are_refused_and_nothing_is_sent(head, pan, tilt, joint):
    neck, fake, _ = head
    n = len(fake.history)
    with pytest.raises(LimitError) as e:
        neck.move_to(pan, tilt)
    assert e.value.joint == joint
    assert e.value.allowed == neck.limits[joint]
    assert len(fake.history) == n


@pytest.mark.parametrize("kwargs", [
    {"velocity": 2.5}, {"velocity": 0.0}, {"velocity": -1.0}, {"velocity": math.nan},
    {"duration": 0.01}, {"duration": -1.0}, {"duration": math.inf},
    {"velocity": 1.0, "duration": 1.0},
])
def test_bad_velocity_or_duration_is_refused_and_nothing_is_sent(head, kwargs):
    neck, fake, _ = head
    n = len(fake.history)
    with pytest.raises(LimitError):
        neck.move_to(1.0, -0.5, **kwargs)
    assert len(fake.history) == n


def test_never_a_goal_outside_the_limits_on_the_wire(head):
    neck, fake, clock = head
    cfg = default_config()
    rng = random.Random(3)
    for _ in range(150):
        pan, tilt = rng.uniform(-2.5, 2.5), rng.uniform(-1.6, 0.9)
        try:
            neck.move_to(pan, tilt)
        except LimitError:
            pass
        clock.advance(rng.uniform(0.0, 0.3))
    neck.move_to(cfg.pan.max, cfg.tilt.min)
    neck.move_to(cfg.pan.min, cfg.tilt.max)
    ranges = {j.id: j.units.tick_range(j.min, j.max) for j in (cfg.pan, cfg.tilt)}
    goals = list(fake.goal_history)
    assert len(goals) > 100
    for g in goals:
        lo, hi = ranges[g.servo_id]
        assert lo <= g.goal <= hi
    # the Sync Write carries profile and goal of both joints in one packet (108..119)
    for h in fake.history:
        if h.instruction.instruction == p.SYNC_WRITE:
            assert h.instruction.params[:4] == bytes((108, 0, 12, 0))


def test_one_sync_write_per_move_and_one_round_trip_per_state(head):
    neck, fake, _ = head
    n = len(fake.history)
    neck.move_to(0.3, 0.2)
    assert [h.instruction.instruction for h in _history(fake, n)] == [p.SYNC_WRITE]
    n = len(fake.history)
    st = neck.state()
    assert [h.instruction.instruction for h in _history(fake, n)] == [p.FAST_SYNC_READ]
    assert st.pan.temperature == 30.0 and st.pan.voltage == pytest.approx(12.0)
    assert st.pan.hardware_error == 0 and st.tilt.alerts == ()


@pytest.mark.parametrize("profile", ["velocity", "time"])
@pytest.mark.parametrize("move", [
    ((1.2, -0.8), {}), ((-1.5, 0.5), {"velocity": 1.0}), ((0.4, 0.0), {"duration": 1.5}),
    ((0.01, -0.02), {}), ((1.9, -1.3), {"velocity": 0.5}),
])
def test_predicted_arrival_matches_the_emulated_motion(emulated, profile, move, slack):
    (pan, tilt), kwargs = move
    url, fake, clock = emulated()
    with Neck.connect(url, _cfg(profile), clock=clock) as neck:
        if profile == "time":
            assert fake.servo(1).get(Reg.DRIVE_MODE) & DRIVE_TIME_BASED
        t0 = clock.now()
        arrival = neck.move_to(pan, tilt, **kwargs)
        if "duration" in kwargs:
            assert arrival - t0 == pytest.approx(kwargs["duration"], abs=0.01)
        assert arrival == pytest.approx(t0 + neck.predict_move_time((0.0, 0.0), (pan, tilt),
                                                                     kwargs.get("velocity")),
                                        abs=1e-3) or "duration" in kwargs
        emulated_arrivals = [fake.servo(i).arrival_time for i in (1, 2)]
        assert max(emulated_arrivals) == pytest.approx(arrival, abs=0.003)
        # both joints arrive together (same normalised trajectory)
        if pan and tilt:
            assert abs(emulated_arrivals[0] - emulated_arrivals[1]) < \
                0.03 * (arrival - t0) + 0.003
        if arrival - t0 > 0.2:
            clock.set(t0 + 0.5 * (arrival - t0))
            mid = neck.state()
            assert mid.pan.moving_status & 0x02 or mid.tilt.moving_status & 0x02
        clock.set(arrival + 0.001 + slack.settle_s)
        st = neck.state()
        assert not st.moving
        assert st.pan.position == pytest.approx(pan, abs=RAD_PER_TICK + slack.rest_rad)
        assert st.tilt.position == pytest.approx(tilt, abs=RAD_PER_TICK + slack.rest_rad)


def test_timing_excess_is_added_to_the_prediction(emulated):
    url, fake, clock = emulated()
    with Neck.connect(url, _cfg(pan={"timing_excess_s": 0.05}), clock=clock) as neck:
        t = neck.predict_move_time((0.0, 0.0), (1.0, 0.0))
        arrival = neck.move_to(1.0, 0.0)
        assert arrival - clock.now() == pytest.approx(t)
        assert fake.servo(1).arrival_time == pytest.approx(arrival - 0.05, abs=0.003)


def test_predict_move_time_sends_nothing(head):
    neck, fake, _ = head
    n = len(fake.history)
    t = neck.predict_move_time((0.0, 0.0), (1.0, -1.0))
    assert len(fake.history) == n
    # pan: 1 rad at 83 units, 21 units: trapezoid ~ D/v + v/a
    assert t == pytest.approx(1.0 / 1.99 + 1.99 / 7.86, rel=0.02)
    assert neck.predict_move_time((0.5, 0.5), (0.5, 0.5)) == 0.0
    with pytest.raises(LimitError):
        neck.predict_move_time((0.0, 0.0), (5.0, 0.0))


def test_chained_moves_start_from_the_estimated_position(head, slack):
    neck, fake, clock = head
    a1 = neck.move_to(1.0, 0.0)
    clock.set(a1 + 0.01)
    a2 = neck.move_to(-1.0, 0.0)   # no state() in between: the estimate is the plan
    # (a lagging horn re-plans from where it is, not where the plan put it: 22 ms later
    # on motor)
    assert fake.servo(1).arrival_time == pytest.approx(a2, abs=0.003 + slack.settle_s)


def test_reverse_and_zero_offset_reach_the_wire(emulated, slack):
    url, fake, clock = emulated()
    cfg = _cfg(pan={"reverse": True, "zero_offset": 100, "min": -1.5, "max": 1.5})
    with Neck.connect(url, cfg, clock=clock) as neck:
        arrival = neck.move_to(0.5, 0.0)
        assert fake.goal_history[-2].goal == 2048 + 100 - round(0.5 / RAD_PER_TICK)
        clock.set(arrival + 0.01 + slack.settle_s)
        assert neck.state().pan.position == pytest.approx(0.5, abs=RAD_PER_TICK + slack.rest_rad)
        lo, hi = cfg.pan.units.tick_range(-1.5, 1.5)
        assert (fake.servo(1).get(Reg.MIN_POSITION_LIMIT),
                fake.servo(1).get(Reg.MAX_POSITION_LIMIT)) == (lo, hi)


def test_alert_is_reported_blocks_moves_and_recover_clears_it(head, slack):
    neck, fake, clock = head
    fake.servo(2).trip_alert(HW_OVERLOAD)
    st = neck.state()
    assert st.tilt.hardware_error == HW_OVERLOAD and st.tilt.alerts == ("overload",)
    assert st.pan.hardware_error == 0
    n = len(fake.history)
    with pytest.raises(HardwareAlert) as e:
        neck.move_to(0.5, 0.1)
    assert (e.value.joint, e.value.servo_id, e.value.flags) == ("tilt", 2, HW_OVERLOAD)
    assert len(fake.history) == n
    assert neck.recover() == {"tilt": HW_OVERLOAD}
    assert fake.servo(2).torque and fake.servo(2).hardware_error == 0
    assert neck.state().tilt.hardware_error == 0
    arrival = neck.move_to(0.5, 0.1)
    clock.set(arrival + 0.01 + slack.settle_s)
    assert neck.state().tilt.position == pytest.approx(0.1, abs=RAD_PER_TICK + slack.rest_rad)


def test_stop_holds_the_present_position(head):
    neck, fake, clock = head
    arrival = neck.move_to(1.5, 0.0)
    clock.advance(0.4)
    held = neck.stop().pan.position
    assert 0.1 < held < 1.4
    clock.set(arrival + 1.0)
    assert neck.state().pan.position == pytest.approx(held, abs=0.15)
    assert not neck.state().moving


def test_torque_off_on_and_torque_disabled(head):
    neck, fake, clock = head
    neck.torque_off()
    assert not fake.servo(1).torque
    with pytest.raises(NeckError):
        neck.move_to(0.2, 0.0)
    fake.servo(1).move_by_hand(200)
    neck.torque_on()
    assert fake.servo(1).torque
    clock.advance(1.0)
    assert neck.state().pan.ticks == 2248  # held where the hand left it: no jump
    with neck.torque_disabled():
        assert not fake.servo(1).torque and not fake.servo(2).torque
    assert fake.servo(1).torque and fake.servo(2).torque
    neck.torque_off(("tilt",))
    with neck.torque_disabled():
        pass
    assert fake.servo(1).torque and not fake.servo(2).torque


def test_bus_watchdog_is_armed_and_rearmed_after_silence(head, slack):
    neck, fake, clock = head
    neck.set_watchdog(0.1)
    assert fake.servo(1).get(Reg.BUS_WATCHDOG) == 5
    clock.advance(0.5)
    fake.servo(1).sync(clock.now())
    assert fake.servo(1).get(Reg.BUS_WATCHDOG) == -1  # expired: goals would be refused
    arrival = neck.move_to(0.6, 0.0)
    while clock.now() < arrival + 0.01 + slack.settle_s:   # keep talking, or the watchdog stops it again
        clock.advance(0.05)
        st = neck.state()
    assert st.pan.position == pytest.approx(0.6, abs=RAD_PER_TICK + slack.rest_rad)
    clock.advance(0.5)
    fake.servo(1).sync(clock.now())
    assert fake.servo(1).get(Reg.BUS_WATCHDOG) == -1
    with pytest.raises(LimitError):
        neck.set_watchdog(10.0)
    neck.set_watchdog(None)
    assert fake.servo(1).get(Reg.BUS_WATCHDOG) == 0


def test_moves_survive_a_lossy_bus_and_are_counted(emulated):
    url, fake, clock = emulated(seed=11)
    cfg = default_config()
    cfg = dataclasses.replace(cfg, bus=dataclasses.replace(cfg.bus, retries=6))
    with Neck.connect(url, cfg, clock=clock) as neck:
        fake.faults.drop = 0.1
        fake.faults.corrupt = 0.05
        for k in range(30):
            neck.move_to(0.5 * (-1) ** k, 0.1)
            neck.state()
        c = neck.counters
        assert c["retries"] > 0 and c["timeouts"] > 0 and c["corrupt"] > 0


def test_connect_without_apply_changes_nothing(emulated):
    url, fake, clock = emulated()
    with Neck.connect(url, clock=clock, apply=False, torque=False) as neck:
        st = neck.state()
        assert st.pan.position == 0.0
        assert neck.eeprom_differences()["pan"][Reg.RETURN_DELAY_TIME] == (250, 0)
    writes = [h for h in fake.history if h.instruction.instruction in
              (p.WRITE, p.SYNC_WRITE, p.REG_WRITE, p.BULK_WRITE)]
    assert writes == []


def test_rest_pose_and_wait(head, slack):
    neck, fake, clock = head
    neck.move_to(1.0, -1.0)
    st = neck.wait()
    assert st.pan.position == pytest.approx(1.0, abs=RAD_PER_TICK + slack.rest_rad) and not st.moving
    neck.rest()
    st = neck.wait()
    assert st.position == pytest.approx((0.0, 0.0), abs=RAD_PER_TICK + slack.rest_rad)


def test_time_based_profile_needs_firmware_42(emulated):
    from neck_driver.fake import EmulatedServo
    url, fake, clock = emulated([EmulatedServo(1, firmware=41), EmulatedServo(2)])
    with pytest.raises(NeckError) as e:
        Neck.connect(url, _cfg("time"), clock=clock)
    assert e.value.servo_id == 1
    Neck.connect(url, _cfg("velocity"), clock=clock).close()


def test_connect_restores_status_return_level(emulated, slack):
    from neck_driver.fake import EmulatedServo
    url, fake, clock = emulated([EmulatedServo(1, registers={Reg.STATUS_RETURN_LEVEL: 0}),
                                 EmulatedServo(2, registers={Reg.STATUS_RETURN_LEVEL: 1})])
    with Neck.connect(url, clock=clock) as neck:
        assert fake.servo(1).get(Reg.STATUS_RETURN_LEVEL) == 2
        assert fake.servo(2).get(Reg.STATUS_RETURN_LEVEL) == 2
        arrival = neck.move_to(0.3, 0.3)
        clock.set(arrival + 0.01 + slack.settle_s)
        assert neck.state().position == pytest.approx((0.3, 0.3), abs=RAD_PER_TICK + slack.rest_rad)
