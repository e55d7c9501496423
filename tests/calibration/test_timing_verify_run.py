"""Steps 5 and 6 and the unattended run on the emulator: timing against the emulator's
motion, verify catching differences, the whole calibration into a file the driver uses."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

import neck_driver.fake.servo as fake_servo
from calibration import record as rec
from calibration.errors import CalibrationError
from calibration.run import calibrate_all
from calibration.timing import measure_timing
from calibration.verify import verify_head
from neck_driver.config import default_config, load_config
from neck_driver.control_table import Reg
from neck_driver.errors import LimitError
from neck_driver.fake import EmulatedServo, profile_time
from neck_driver.fake.motion import ACCELERATION_UNIT, VELOCITY_UNIT, Profile, plan
from neck_driver.neck import Neck
from neck_driver.units import acceleration_cap_units, velocity_cap_units

from .conftest import PAN_STOPS, TILT_STOPS, Person, ticks

ONE_DEGREE = math.radians(1.0)
V, A = velocity_cap_units(2.0), acceleration_cap_units(8.0)   # the demo head's caps


def test_timing_matches_the_emulators_profile(head, clock, slack):
    fb, bus, _ = head()
    result = measure_timing(bus, default_config(), Person(), clock, poll_s=0.005)
    for _name, t in result.joints.items():
        assert len(t.moves) >= 6
        for m in t.moves:
            d = round(m.distance * 4096 / (2 * math.pi))
            # The driver plans from where the horn is: on motor up to the rest slack away
            # from the previous goal, so the distance it plans is d give or take that.
            r = round(slack.rest_ticks)
            fastest = profile_time(max(d - r, 0), V, A, velocity_limit=V)
            slowest = profile_time(d + r, V, A, velocity_limit=V)
            assert fastest - 0.002 <= m.predicted_s <= slowest + 0.002
            assert -0.003 <= m.excess_s <= 0.005 + slack.settle_s
        assert 0.0 <= t.excess_s <= 0.005 + slack.settle_s
        if slack.settle_s:      # the motor model lags its profile: the step measures it
            assert t.excess_s > 0.005
    for s in fb.servos:     # back where it started, torque and profile as found
        assert abs(s.physical_position - 2048) <= 3 + slack.rest_ticks and not s.torque
        assert s.get(Reg.PROFILE_VELOCITY) == 0


def test_timing_measures_a_servo_slower_than_its_profile(head, clock, monkeypatch, slack):
    real = fake_servo.velocity_profile

    def slow(velocity, acceleration, limit):   # the "real" servo reaches 80 % of V
        p = real(velocity, acceleration, limit)
        return Profile(p.vmax * 0.8, p.amax, p.kind)

    monkeypatch.setattr(fake_servo, "velocity_profile", slow)
    fb, bus, _ = head()
    result = measure_timing(bus, default_config(), Person(), clock, poll_s=0.005,
                            joints=("pan",))
    moves = result.joints["pan"].moves
    for m in moves:
        d = m.distance * 4096 / (2 * math.pi)
        truth = plan(0.0, 0.0, 0.0, d, V * VELOCITY_UNIT * 0.8, A * ACCELERATION_UNIT).end
        assert m.measured_s == pytest.approx(truth, abs=0.004 + slack.settle_s)
    worst = max(m.excess_s for m in moves)
    assert worst > 0.1 and result.joints["pan"].excess_s == pytest.approx(worst)
    cfg = result.apply(default_config())
    assert cfg.pan.timing_excess_s == pytest.approx(worst, abs=1e-4)
    assert cfg.tilt.timing_excess_s == 0.0


def _calibrated(head, clock, **servo_kwargs):
    pan = EmulatedServo(1, baud=57600, stops=PAN_STOPS, position=2048 + 120, **servo_kwargs)
    tilt = EmulatedServo(2, baud=57600, stops=TILT_STOPS, position=2048 - 60, **servo_kwargs)
    fb, bus, url = head(pan, tilt)
    person = Person()
    result = calibrate_all(bus, person, clock, template=default_config(), margin_deg=3.0)
    return fb, bus, url, result, person


def test_the_unattended_run_calibrates_a_head_the_driver_then_uses(head, clock, tmp_path):
    fb, bus, url, result, person = _calibrated(head, clock)
    assert result.ok, [c.message for c in result.checks if not c.ok]
    assert person.polls == 1        # the zero's live phase ended at once: no waiting
    cfg, record = result.config, result.record
    # The zero is the starting pose; stops are found within a degree of where they are.
    assert record["pan"]["zero"]["homing_offset"] == -120
    assert record["tilt"]["zero"]["homing_offset"] == 60
    pan_stops = sorted(x - 120 * 2 * math.pi / 4096 for x in PAN_STOPS)
    got = record["pan"]["range"]["stops_rad"]
    assert abs(got[0] - pan_stops[0]) < ONE_DEGREE and abs(got[1] - pan_stops[1]) < ONE_DEGREE
    assert cfg.pan.min == pytest.approx(got[0] + math.radians(3.0))
    assert record["pan"]["servo"]["model_number"] == 1060
    assert record["pan"]["servo"]["firmware"] == 48
    assert cfg.bus.baud == 1_000_000 and all(s.baud == 1_000_000 for s in fb.servos)
    path = tmp_path / "head.toml"
    rec.save_head(cfg, record, path)
    loaded = load_config(path)
    assert loaded == cfg
    bus.close()
    with Neck.connect(url, loaded, clock=clock) as neck:
        assert neck.eeprom_differences() == {"pan": {}, "tilt": {}}
        neck.move_to(cfg.pan.max, cfg.tilt.min)
        neck.wait(timeout=10)
        with pytest.raises(LimitError):
            neck.move_to(cfg.pan.max + 0.01, 0.0)
    assert fb[1].physical_position < ticks(PAN_STOPS[1])


def test_the_unattended_run_needs_distinct_ids(head, clock):
    fb, bus, _ = head(EmulatedServo(1, baud=57600), EmulatedServo(1, baud=57600))
    with pytest.raises(CalibrationError):
        calibrate_all(bus, Person(), clock, template=default_config())
    assert all(s.get(Reg.RETURN_DELAY_TIME) == 250 for s in fb.servos)


def test_verify_passes_on_a_calibrated_head_and_names_each_difference(head, clock):
    fb, bus, url, result, _ = _calibrated(head, clock)
    cfg, record = result.config, result.record
    checks = verify_head(bus, cfg, record, clock, Person())
    assert all(c.ok for c in checks), [c.message for c in checks if not c.ok]
    assert {c.name for c in checks} >= {"answers", "model_number", "firmware", "baud_rate",
                                         "return_delay_time", "operating_mode",
                                         "min_position_limit", "max_position_limit",
                                         "homing_offset", "zero_offset", "timing_excess_s"}
    changed = fb[2].get(Reg.MAX_POSITION_LIMIT) - 40
    fb[2].set(Reg.MAX_POSITION_LIMIT, changed)
    checks = verify_head(bus, cfg, record, clock, Person())
    bad = [c for c in checks if not c.ok]
    assert [(c.name, c.joint, c.found) for c in bad] == [("max_position_limit", "tilt", changed)]
    assert bad[0].expected == changed + 40


def test_verify_catches_firmware_zero_timing_and_missing_servos(head, clock):
    fb, bus, url, result, _ = _calibrated(head, clock)
    cfg, record = result.config, result.record
    other = {**record, "pan": {**record["pan"], "servo": {**record["pan"]["servo"],
                                                          "firmware": 46}}}
    fb[1].set(Reg.HOMING_OFFSET, fb[1].get(Reg.HOMING_OFFSET) + 30)   # ~2.6 degrees
    slow = replace(cfg, tilt=replace(cfg.tilt, timing_excess_s=0.3))
    bad = {(c.name, c.joint) for c in verify_head(bus, slow, other, clock) if not c.ok}
    assert bad == {("firmware", "pan"), ("homing_offset", "pan")}   # timing skipped: not ok
    fb[1].set(Reg.HOMING_OFFSET, fb[1].get(Reg.HOMING_OFFSET) - 30)
    bad = {(c.name, c.joint) for c in verify_head(bus, slow, record, clock) if not c.ok}
    assert bad == {("timing_excess_s", "tilt")}
    fb.vanish(2)
    bad = {(c.name, c.joint) for c in verify_head(bus, cfg, record, clock) if not c.ok}
    assert bad == {("answers", "tilt")}


@pytest.mark.parametrize("off_deg,ok", [(0.3, True), (4.0, False)])
def test_verify_checks_the_zero_pose_by_hand(head, clock, off_deg, ok):
    fb, bus, url, result, _ = _calibrated(head, clock)
    pan = fb[1]
    target = pan.physical_position + off_deg * 4096 / 360

    def place(person, values):
        if person.polls == 0:
            pan.move_by_hand(to=target)

    checks = verify_head(bus, result.config, result.record, clock, Person(on_readout=place),
                         check_timing=False, check_pose=True)
    pose = {c.joint: c for c in checks if c.name == "zero_pose_deg"}
    assert pose["pan"].ok is ok and pose["tilt"].ok
