"""Neck over the emulated pair: a joint with torque on never holds outside its limits, when
the configuration is applied or torque comes on."""

from __future__ import annotations

import dataclasses

import pytest

from neck_driver import protocol as p
from neck_driver.config import default_config
from neck_driver.control_table import MODE_POSITION, Reg
from neck_driver.errors import (
    LimitError,
    OutsideLimits,
)
from neck_driver.neck import Neck
from neck_driver.units import RAD_PER_TICK


def _cfg(profile="velocity", **joint_changes):
    cfg = default_config()
    pan = dataclasses.replace(cfg.pan, **joint_changes.get("pan", {}))
    tilt = dataclasses.replace(cfg.tilt, **joint_changes.get("tilt", {}))
    return dataclasses.replace(cfg, pan=pan, tilt=tilt,
                               bus=dataclasses.replace(cfg.bus, profile=profile))


def _history(fake, since=0):
    return list(fake.history)[since:]


WRITE_INSTRUCTIONS = {p.WRITE, p.REG_WRITE, p.SYNC_WRITE, p.BULK_WRITE, p.ACTION}


def _writes(fake, since):
    return [h for h in _history(fake, since) if h.instruction.instruction in WRITE_INSTRUCTIONS]


def test_connect_refuses_a_torque_on_joint_outside_the_new_limits_before_writing(emulated, slack):
    url, fake, clock = emulated()
    with Neck.connect(url, clock=clock) as neck:
        clock.set(neck.move_to(1.5, 0.0) + 0.5)
    ticks = fake.servo(1).get(Reg.PRESENT_POSITION)
    since, goals = len(fake.history), len(fake.goal_history)
    narrow = _cfg(pan={"max": 1.0})
    for torque in (True, False):  # neck look / run / AttentionSystem, and neck config --apply
        with pytest.raises(OutsideLimits) as e:
            Neck.connect(url, narrow, clock=clock, torque=torque)
        assert isinstance(e.value, LimitError)
        assert (e.value.joint, e.value.servo_id, e.value.ticks) == ("pan", 1, ticks)
        assert e.value.value == pytest.approx(1.5, abs=RAD_PER_TICK + slack.rest_rad)
        assert e.value.allowed == (narrow.pan.min, 1.0)
    assert _writes(fake, since) == [] and len(fake.goal_history) == goals
    assert fake.servo(1).get(Reg.MAX_POSITION_LIMIT) == 3286 and fake.servo(1).torque
    # inside the new range it is applied, and the head holds where it is
    with Neck.connect(url, _cfg(pan={"max": 1.6}), clock=clock) as neck:
        clock.advance(2.0)
        assert abs(neck.state().pan.ticks - ticks) <= slack.rest_ticks   # no jump (a creep)
    # pan: the hold after writing its EEPROM, then connect's torque_on hold; both in place
    assert [g.goal for g in list(fake.goal_history)[goals:] if g.servo_id == 1] == [ticks] * 2
    assert fake.servo(1).get(Reg.MAX_POSITION_LIMIT) == 3091 and fake.servo(1).torque


def test_torque_on_brings_a_limp_joint_outside_its_limits_back_and_never_holds_it_there(
        emulated, slack):
    url, fake, clock = emulated()
    neck = Neck.connect(url, clock=clock)
    neck.torque_off()
    fake.servo(1).move_by_hand(to=3400)  # past the pan max, 1.9 rad = tick 3286
    neck.close()
    goals = len(fake.goal_history)
    with Neck.connect(url, clock=clock) as neck:   # connect's torque_on
        assert fake.servo(1).torque
        assert neck.arrival > clock.now()
        st = neck.wait(timeout=5.0)
        assert abs(st.pan.ticks - 3286) <= slack.rest_ticks and not st.moving
        assert neck.move_to(0.0, 0.0) > clock.now()   # moves plan from where it is
        assert abs(neck.wait(timeout=5.0).pan.ticks - 2048) <= slack.rest_ticks
    sent = [g.goal for g in list(fake.goal_history)[goals:] if g.servo_id == 1]
    lo, hi = default_config().pan.units.tick_range(*default_config().pan.limits)
    assert hi == 3286 and sent and all(lo <= g <= hi for g in sent)  # never outside them


# -- the tick frame a write makes, arrival, nothing to write, slack, fresh reads ---------

def _torque_on_behind_our_back(url, *ids):
    from neck_driver.bus import DynamixelBus
    b = DynamixelBus.open(url)
    try:
        for i in ids:
            b.write(i, Reg.TORQUE_ENABLE, 1)   # another tool: holds where it is
    finally:
        b.close()


def _reversed_tilt(emulated, physical):
    from neck_driver.clock import SimClock
    from neck_driver.fake import EmulatedServo
    clock = SimClock()
    tilt = EmulatedServo(2, position=physical, registers={Reg.DRIVE_MODE: 1}, clock=clock)
    url, fake, clock = emulated([EmulatedServo(1, clock=clock), tilt], clock=clock)
    _torque_on_behind_our_back(url, 2)
    return url, fake, clock, tilt


def test_apply_checks_a_torque_on_joint_in_the_frame_the_reverse_bit_write_makes(emulated):
    # Drive Mode reverse set by another tool: Present reads 4096 - physical until it is
    # cleared. Physical 2700 is outside tilt's [1201, 2439] though it reads 1396.
    url, fake, clock, tilt = _reversed_tilt(emulated, 2700)
    goals = len(fake.goal_history)
    with pytest.raises(OutsideLimits) as e:
        Neck.connect(url, clock=clock, torque=False)   # neck config --apply
    assert (e.value.joint, e.value.ticks) == ("tilt", 2700)
    assert e.value.value == pytest.approx(default_config().tilt.units.to_rad(2700))
    assert not e.value.written
    assert tilt.get(Reg.DRIVE_MODE) == 1 and tilt.torque and len(fake.goal_history) == goals
    clock.advance(2.0)
    assert round(tilt.physical_position) == 2700   # the head did not move
    # physical 1300 (reads 2796, outside in the old frame) is inside: applied, held in place
    url, fake, clock, tilt = _reversed_tilt(emulated, 1300)
    goals = len(fake.goal_history)
    with Neck.connect(url, clock=clock, torque=False):
        clock.advance(2.0)
    assert tilt.get(Reg.DRIVE_MODE) == 0 and tilt.torque
    assert [g.goal for g in list(fake.goal_history)[goals:] if g.servo_id == 2] == [1300]
    assert round(tilt.physical_position) == 1300


def test_apply_leaves_a_joint_limp_when_its_new_frame_puts_it_outside_its_limits(emulated):
    # Extended Position mode with a Homing Offset of -1500: in single-turn Position mode the
    # offset does not take effect, so pan at physical 3400 (reads 1900) is then outside
    # [810, 3286]. The pre-check cannot know the new frame; the read after the write does.
    from neck_driver.control_table import MODE_EXTENDED_POSITION
    from neck_driver.fake import EmulatedServo
    pan = EmulatedServo(1, position=3400, registers={
        Reg.OPERATING_MODE: MODE_EXTENDED_POSITION, Reg.HOMING_OFFSET: -1500})
    url, fake, clock = emulated([pan, EmulatedServo(2)])
    _torque_on_behind_our_back(url, 1)
    assert pan.get(Reg.PRESENT_POSITION) == 1900
    goals = len(fake.goal_history)
    with pytest.raises(OutsideLimits) as e:
        Neck.connect(url, clock=clock, torque=False)
    assert (e.value.joint, e.value.ticks) == ("pan", 3400)
    assert e.value.written and e.value.allowed == default_config().pan.limits
    assert not pan.torque and pan.get(Reg.OPERATING_MODE) == MODE_POSITION
    assert pan.get(Reg.MAX_POSITION_LIMIT) == 3286
    assert [g for g in list(fake.goal_history)[goals:] if g.servo_id == 1] == []
    # turned into the range by hand, the next --apply has nothing to write and holds it
    pan.move_by_hand(to=3000)
    with Neck.connect(url, clock=clock, torque=True) as neck:
        assert neck.state().pan.ticks == 3000 and pan.torque


def test_torque_on_arrival_covers_a_torque_on_joint_its_hold_brings_back(emulated, slack):
    from neck_driver.clock import SimClock
    from neck_driver.fake import EmulatedServo
    clock = SimClock()
    pan = EmulatedServo(1, position=3900, clock=clock)    # torque on, far past max 3286
    tilt = EmulatedServo(2, position=2460, clock=clock)   # torque off, past max 2439
    url, fake, clock = emulated([pan, tilt], clock=clock)
    _torque_on_behind_our_back(url, 1)
    neck = Neck.connect(url, clock=clock, apply=False, torque=True)
    try:
        assert neck.arrival == pytest.approx(pan.arrival_time, abs=0.05)
        assert neck.arrival >= tilt.arrival_time - 0.05
        st = neck.wait(timeout=5.0)
        assert abs(st.pan.ticks - 3286) <= slack.rest_ticks
        assert abs(st.tilt.ticks - 2439) <= slack.rest_ticks
    finally:
        neck.close()


def test_apply_with_nothing_to_write_brings_a_torque_on_joint_outside_back(emulated, slack):
    url, fake, clock = emulated()
    neck = Neck.connect(url, clock=clock)
    neck.torque_off()
    neck.close()
    fake.servo(1).move_by_hand(to=3400)
    _torque_on_behind_our_back(url, 1)   # holding at 3400, past its (matching) max 3286
    goals = len(fake.goal_history)
    with Neck.connect(url, clock=clock, torque=False) as neck:   # neck config --apply
        assert neck.applied == {"pan": {}, "tilt": {}}
        assert neck.arrival > clock.now()
        assert abs(neck.wait(timeout=5.0).pan.ticks - 3286) <= slack.rest_ticks
    sent = [g.goal for g in list(fake.goal_history)[goals:] if g.servo_id == 1]
    assert sent and all(g <= 3286 for g in sent) and fake.servo(1).torque


def test_apply_allows_a_torque_on_joint_a_tick_or_two_past_the_new_limit(emulated, slack):
    from neck_driver.joints import HOLD_SLACK_TICKS
    assert HOLD_SLACK_TICKS == 2
    url, fake, clock = emulated()
    with Neck.connect(url, clock=clock) as neck:
        clock.set(neck.move_to(1.5, 0.0) + 0.5)
    ticks = fake.servo(1).get(Reg.PRESENT_POSITION)
    units = default_config().pan.units
    for past in (1, 2):
        cfg = _cfg(pan={"max": units.to_rad(ticks - past)})
        goals = len(fake.goal_history)
        with Neck.connect(url, cfg, clock=clock, torque=False) as neck:
            assert fake.servo(1).get(Reg.MAX_POSITION_LIMIT) == ticks - past
            clock.advance(1.0)
            # clamped to the limit (the goal; friction can hold a horn 2 ticks from it)
            assert abs(neck.state().pan.ticks - (ticks - past)) <= slack.rest_ticks
        assert all(g.goal <= ticks - past for g in list(fake.goal_history)[goals:]
                   if g.servo_id == 1)
        with Neck.connect(url, cfg, clock=clock, torque=False) as neck:
            neck.torque_off(("pan",))
        fake.servo(1).move_by_hand(to=ticks)   # back where it was, torque on
        _torque_on_behind_our_back(url, 1)
    with pytest.raises(OutsideLimits):
        Neck.connect(url, _cfg(pan={"max": units.to_rad(ticks - 3)}), clock=clock,
                     torque=False)


def test_a_time_based_hold_that_cannot_bring_a_joint_back_is_outside_limits(emulated,
                                                                            monkeypatch):
    from neck_driver import motion
    url, fake, clock = emulated()
    neck = Neck.connect(url, _cfg("time"), clock=clock)
    neck.torque_off()
    neck.close()
    fake.servo(1).move_by_hand(to=3400)
    monkeypatch.setattr(motion.prof, "time_profile_for_duration", lambda *a: None)
    with pytest.raises(OutsideLimits) as e:
        Neck.connect(url, _cfg("time"), clock=clock)
    assert (e.value.joint, e.value.ticks) == ("pan", 3400)
    assert not e.value.written


def test_apply_reads_each_joint_again_after_writing_the_one_before(emulated):
    url, fake, clock = emulated()
    since = len(fake.history)
    with Neck.connect(url, _cfg(pan={"max": 1.0}, tilt={"max": 0.5}), clock=clock):
        pass
    h = _history(fake, since)
    def writes(sid, eeprom=False):
        return [k for k, e in enumerate(h) if e.instruction.instruction == p.WRITE
                and e.instruction.id == sid
                and (not eeprom or (e.instruction.params[0] | e.instruction.params[1] << 8) < 64)]
    tilt_reads = [k for k, e in enumerate(h) if e.instruction.instruction == p.READ
                  and e.instruction.id == 2 and e.instruction.params[:2] == bytes([0, 0])]
    pan_last, tilt_first = writes(1, eeprom=True)[-1], writes(2, eeprom=True)[0]
    assert tilt_reads[0] < writes(1)[0]     # the pre-check's read, before anything is written
    # tilt's settings are read again after pan is done and before tilt's EEPROM is written
    assert any(pan_last < k < tilt_first for k in tilt_reads)
