"""An interrupted or failed calibration leaves the servos' EEPROM as it found it, says what
it put back, and an unwritable output is refused before anything moves; `neck doctor`
compares the zero the file's record implies.
"""

from __future__ import annotations

import pytest

from calibration.interaction import Unattended
from calibration.run import calibrate_all, eeprom_settings
from calibration.servo_io import restored_of
from neck_cli.main import main
from neck_cli.signals import Interrupted
from neck_driver.config import default_config
from neck_driver.control_table import Reg
from neck_driver.fake import EmulatedServo

from .conftest import PAN_STOPS, TILT_STOPS


class InterruptedIn(Unattended):
    """A person who sends SIGTERM (as ``timeout`` would) at the first readout of ``step``,
    or at its second progress report (a step without readouts)."""

    def __init__(self, step: str):
        super().__init__()
        self.step = step
        self.current = ""
        self.reports = 0

    def report(self, progress) -> None:
        super().report(progress)
        self.current = progress.step
        self.reports += progress.step == self.step
        if self.reports == 2:
            raise Interrupted(15)

    def readout(self, values) -> None:
        super().readout(values)
        if self.current == self.step:
            raise Interrupted(15)


def eeprom(servo) -> dict[Reg, int]:
    return {r: servo.get(r) for r in eeprom_settings(servo.table)}


@pytest.mark.parametrize("step", ["range", "timing"])
def test_an_interrupted_unattended_run_puts_every_eeprom_setting_back(head, clock, step):
    pan = EmulatedServo(1, stops=PAN_STOPS)
    tilt = EmulatedServo(2, stops=TILT_STOPS)
    fb, bus, url = head(pan, tilt)
    pan.move_by_hand(to=2048 + 150)        # the zero step will store a Homing Offset
    # What setup leaves (Return Delay 0, Position mode) is setup's to keep; the rest of
    # EEPROM must come back exactly.
    with pytest.raises(Interrupted) as e:
        calibrate_all(bus, InterruptedIn("range"), clock, template=default_config())
    assert e.value.exit_code == 143
    before_pan = eeprom(pan)
    assert before_pan[Reg.HOMING_OFFSET] == 0
    assert before_pan[Reg.PWM_LIMIT] == 885
    restored = restored_of(e.value)
    # The zero step had stored its Homing Offset; the restore says it put it back.
    assert restored["pan"][Reg.HOMING_OFFSET] == (-150, 0)
    if step == "timing":
        pan.move_by_hand(to=2048 + 150)
        with pytest.raises(Interrupted) as e:
            calibrate_all(bus, InterruptedIn("timing"), clock, template=default_config())
        assert eeprom(pan) == before_pan
        assert Reg.HOMING_OFFSET in restored_of(e.value)["pan"]
    assert not pan.torque and not tilt.torque   # as found (factory: off)


def test_an_interrupted_re_calibration_leaves_the_old_file_true(head, tmp_path, monkeypatch,
                                                                capsys):
    pan = EmulatedServo(1, stops=PAN_STOPS)
    tilt = EmulatedServo(2, stops=TILT_STOPS)
    fb, bus, url = head(pan, tilt)
    bus.close()
    old = tmp_path / "old.toml"
    assert main(["calibrate", "--port", url, "--auto", "--output", str(old), "--yes"]) == 0
    capsys.readouterr()
    assert main(["doctor", "--port", url, "--config", str(old)]) == 0
    kept = eeprom(pan), eeprom(tilt)
    # Again, from another pose, interrupted in the range step.
    pan.move_by_hand(150)

    def interrupt_in_range(self, progress):
        if progress.step == "range":
            raise Interrupted(1)

    from neck_cli.calibrate_terminal import TerminalInteraction
    monkeypatch.setattr(TerminalInteraction, "report", interrupt_in_range)
    new = tmp_path / "new.toml"
    assert main(["calibrate", "--port", url, "--auto", "--output", str(new), "--yes"]) == 129
    assert not new.exists()
    assert (eeprom(pan), eeprom(tilt)) == kept
    capsys.readouterr()
    assert main(["doctor", "--port", url, "--config", str(old)]) == 0


def test_doctor_fails_a_homing_offset_other_than_the_recorded_one(head, tmp_path, capsys):
    pan = EmulatedServo(1, stops=PAN_STOPS)
    tilt = EmulatedServo(2, stops=TILT_STOPS)
    fb, bus, url = head(pan, tilt)
    bus.close()
    pan.move_by_hand(to=2048 + 150)
    path = tmp_path / "head.toml"
    assert main(["calibrate", "--port", url, "--auto", "--output", str(path), "--yes"]) == 0
    assert pan.get(Reg.HOMING_OFFSET) == -150
    capsys.readouterr()
    assert main(["doctor", "--port", url, "--config", str(path)]) == 0
    # The limits in ticks are the same in either frame: only the record knows the zero.
    pan.set(Reg.HOMING_OFFSET, 0)
    assert main(["doctor", "--port", url, "--config", str(path)]) == 1


@pytest.mark.parametrize("argv", [
    ["calibrate", "--auto", "--yes", "--output", "{dir}/missing/head.toml"],
    ["calibrate", "--auto", "--yes", "--output", "{dir}"],
    ["calibrate", "--auto", "--yes", "--output", "/proc/head.toml"],   # no file goes there
])
def test_an_unwritable_output_is_refused_before_anything_moves(head, tmp_path, argv, capsys):
    pan = EmulatedServo(1, stops=PAN_STOPS)
    tilt = EmulatedServo(2, stops=TILT_STOPS)
    fb, bus, url = head(pan, tilt)
    bus.close()
    before = [(s.get(Reg.TORQUE_ENABLE), s.get(Reg.GOAL_POSITION), eeprom(s)) for s in (pan, tilt)]
    words = [w.format(dir=tmp_path) for w in argv]
    assert main([*words[:1], "--port", url, *words[1:]]) == 2
    assert [(s.get(Reg.TORQUE_ENABLE), s.get(Reg.GOAL_POSITION), eeprom(s))
            for s in (pan, tilt)] == before
    assert not fb.goal_history
