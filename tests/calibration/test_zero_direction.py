"""Steps 2 and 3 on the emulator: the zero (Homing Offset or software offset), direction."""

from __future__ import annotations

import math

import pytest

from calibration.direction import calibrate_direction
from calibration.errors import Aborted
from calibration.zero import calibrate_zero
from neck_driver.config import default_config
from neck_driver.control_table import DRIVE_REVERSE, Reg
from neck_driver.fake import EmulatedServo
from neck_driver.units import ticks_to_rad

from .conftest import Person


def place_by_hand(where: dict[int, float]):
    """A person who turns each servo (by ID) to a physical tick at the first readout."""
    def act(person, values):
        if person.polls == 0:
            for servo, tick in where.items():
                servo.move_by_hand(to=tick)
    return act


def test_zero_in_homing_offset_when_it_fits(head, clock):
    fb, bus, _ = head()
    pan, tilt = fb[1], fb[2]
    person = Person(on_readout=place_by_hand({pan: 2048 + 300, tilt: 2048 - 400}), stop_after=3)
    result = calibrate_zero(bus, default_config(), person, clock)
    z = result.joints["pan"]
    assert (z.method, z.raw_ticks, z.homing_offset, z.zero_offset) == \
        ("homing_offset", 2348, -300, 0)
    assert result.joints["tilt"].homing_offset == 400
    assert pan.get(Reg.HOMING_OFFSET) == -300 and pan.get(Reg.PRESENT_POSITION) == 2048
    assert tilt.get(Reg.PRESENT_POSITION) == 2048
    cfg = result.apply(default_config())
    assert cfg.pan.zero_offset == 0 and cfg.tilt.zero_offset == 0
    # The servo limits follow the zero: the file's range, in the new Present frame.
    assert (pan.get(Reg.MIN_POSITION_LIMIT), pan.get(Reg.MAX_POSITION_LIMIT)) == \
        cfg.pan.units.tick_range(cfg.pan.min, cfg.pan.max)
    assert len(person.readouts) == 4 and "Enter" in person.events[0].message


def test_zero_beyond_the_homing_offset_reach_goes_to_the_file(head, clock):
    fb, bus, _ = head(EmulatedServo(1, return_delay=0), EmulatedServo(2, return_delay=0))
    pan = fb[1]
    pan.set(Reg.HOMING_OFFSET, 200)          # an earlier offset is taken out first
    person = Person(on_readout=place_by_hand({pan: 2048 + 1500}))
    result = calibrate_zero(bus, default_config(), person, clock)
    z = result.joints["pan"]
    assert (z.method, z.raw_ticks, z.homing_offset, z.zero_offset) == \
        ("zero_offset", 3548, 0, 1500)
    assert pan.get(Reg.HOMING_OFFSET) == 0
    cfg = result.apply(default_config())
    assert cfg.pan.zero_offset == 1500
    assert ticks_to_rad(pan.get(Reg.PRESENT_POSITION), zero_offset=1500) == 0.0
    # The range is clamped to what ticks 0..4095 reach with this zero.
    assert cfg.pan.max <= ticks_to_rad(4095, zero_offset=1500) + 1e-12


def test_zero_clears_drive_mode_reverse_and_keeps_torque_as_found(head, clock):
    fb, bus, _ = head()
    tilt = fb[2]
    tilt.set(Reg.DRIVE_MODE, DRIVE_REVERSE)
    bus.write(1, Reg.TORQUE_ENABLE, 1)
    calibrate_zero(bus, default_config(), Person(), clock)
    assert tilt.get(Reg.DRIVE_MODE) & DRIVE_REVERSE == 0
    assert fb[1].torque and not tilt.torque


@pytest.mark.parametrize("interrupt", [False, True])
def test_no_or_ctrl_c_leaves_the_servos_unchanged(head, clock, interrupt):
    fb, bus, _ = head()
    pan = fb[1]
    pan.set(Reg.DRIVE_MODE, DRIVE_REVERSE)
    bus.write(1, Reg.TORQUE_ENABLE, 1)
    before = {r: pan.get(r) for r in (Reg.HOMING_OFFSET, Reg.MIN_POSITION_LIMIT,
                                      Reg.MAX_POSITION_LIMIT, Reg.DRIVE_MODE)}

    def ctrl_c(person, values):
        pan.move_by_hand(300)
        if interrupt:
            raise KeyboardInterrupt

    person = Person(answer=False, on_readout=ctrl_c)
    with pytest.raises(KeyboardInterrupt if interrupt else Aborted):
        calibrate_zero(bus, default_config(), person, clock)
    assert {r: pan.get(r) for r in before} == before
    assert pan.torque    # it was holding: it holds again, where it is now


class Mounted(Person):
    """Looks at the head: the servo's physical direction (+ticks) is ``plus_is``."""

    def __init__(self, fb, plus_is: dict[int, str], **kw):
        super().__init__(**kw)
        self.fb = fb
        self.plus_is = plus_is
        self.start = {s.id: s.physical_position for s in fb.servos}

    def confirm(self, question, *, observation=False):
        self.questions.append(question)
        for sid, plus in self.plus_is.items():
            s = self.fb[sid]
            if abs(s.physical_position - self.start[sid]) > 50:
                went = plus if s.physical_position > self.start[sid] else \
                    {"left": "right", "up": "down"}[plus]
                return went.upper() in question
        return False


def test_direction_confirmed_and_reversed(head, clock, slack):
    fb, bus, _ = head()
    cfg = default_config()
    person = Mounted(fb, {1: "left", 2: "down"})    # the tilt servo is mounted upside down
    result = calibrate_direction(bus, cfg, person, clock)
    assert not result.joints["pan"].reverse and result.joints["pan"].observed == "left"
    assert result.joints["tilt"].reverse and result.joints["tilt"].observed == "down"
    out = result.apply(cfg)
    assert out.tilt.reverse and (out.tilt.min, out.tilt.max) == (-cfg.tilt.max, -cfg.tilt.min)
    # The same physical range: the servo limits in ticks do not change.
    assert out.tilt.units.tick_range(out.tilt.min, out.tilt.max) == \
        cfg.tilt.units.tick_range(cfg.tilt.min, cfg.tilt.max)
    for s in fb.servos:   # moved back, profile and torque restored
        assert abs(s.physical_position - person.start[s.id]) <= 3 + slack.rest_ticks
        assert not s.torque and s.get(Reg.PROFILE_VELOCITY) == 0
    goals = [g.goal for g in fb.goal_history if g.servo_id == 1]
    assert max(goals) - 2048 == round(math.radians(10) / (2 * math.pi / 4096))


def test_direction_not_confirmed_aborts_after_moving_back(head, clock, slack):
    fb, bus, _ = head()
    with pytest.raises(Aborted):
        calibrate_direction(bus, default_config(), Person(answer=False), clock)
    assert abs(fb[1].physical_position - 2048) <= 3 + slack.rest_ticks and not fb[1].torque
