"""The servo-level commands (`neck reg`, `neck torque`, `neck reboot`, `neck
factory-reset`) and `neck look`'s contract against a hard stop, on emulated servos in
process; what the servos hold is read from the emulator's model."""

from __future__ import annotations

import builtins
import itertools
import json
import math

import pytest

import neck_driver.fake as fake
from neck_cli.main import main
from neck_driver.clock import SimClock
from neck_driver.control_table import Reg
from neck_driver.fake import EmulatedServo, FakeBus

_names = itertools.count()


@pytest.fixture
def emulated():
    """emulated(*servos) -> (FakeBus, url), on a simulated clock; unregistered after."""
    made = []

    def make(*servos: EmulatedServo):
        fb = FakeBus(servos or (EmulatedServo(1), EmulatedServo(2)), clock=SimClock())
        name = f"servo-cmds-{next(_names)}"
        fake.register_bus(name, fb)
        made.append(name)
        return fb, f"fake://{name}"

    yield make
    for name in made:
        fake.unregister_bus(name)


def run_json(capsys, *argv: str):
    code = main(list(argv))
    return code, json.loads(capsys.readouterr().out or "null")


def test_reg_read_takes_any_case_and_gives_units(emulated, capsys):
    fb, url = emulated()
    fb.servo(1).move_by_hand(to=2048 + 1024)
    for name in ("present_position", "PRESENT_POSITION", "Present-Position"):
        code, d = run_json(capsys, "reg", "read", "--port", url, "--id", "1", name, "--json")
        assert code == 0
        assert (d["register"], d["value"], d["si_unit"]) == ("present_position", 3072, "deg")
        assert d["si"] == pytest.approx(90.0)
        assert not d["writable"] and not d["eeprom"]


def test_reg_write_checks_access_and_range_before_sending(emulated, capsys):
    fb, url = emulated()
    s1 = fb.servo(1)
    port = ["--port", url, "--id", "1"]
    assert main(["reg", "write", *port, "present_position", "100"]) == 2        # read-only
    assert main(["reg", "write", *port, "pwm_limit", "886"]) == 2               # range
    assert main(["reg", "write", *port, "no_such_register", "1"]) == 2
    assert s1.get(Reg.PWM_LIMIT) == 885
    s1.set(Reg.TORQUE_ENABLE, 1)
    assert main(["reg", "write", *port, "pwm_limit", "300"]) == 1               # EEPROM, torque on
    assert s1.get(Reg.PWM_LIMIT) == 885
    capsys.readouterr()
    assert main(["torque", "off", "--port", url, "--id", "1"]) == 0
    capsys.readouterr()
    code, d = run_json(capsys, "reg", "write", *port, "pwm_limit", "300", "--json")
    assert code == 0 and d["value"] == 300 and s1.get(Reg.PWM_LIMIT) == 300
    code, d = run_json(capsys, "reg", "write", *port, "led", "1", "--json")     # RAM: any time
    assert code == 0 and s1.get(Reg.LED) == 1


def test_torque_on_holds_where_the_horn_is(emulated, capsys):
    fb, url = emulated()
    fb.servo(2).move_by_hand(to=2500)
    code, d = run_json(capsys, "torque", "on", "--port", url, "--json")
    assert code == 0 and d == {"torque": {"1": True, "2": True}}
    assert fb.servo(2).get(Reg.GOAL_POSITION) == 2500 and fb.servo(2).torque
    code, d = run_json(capsys, "torque", "off", "--port", url, "--id", "2", "--json")
    assert code == 0 and d == {"torque": {"2": False}} and fb.servo(1).torque


def test_reboot_clears_a_latched_alert(emulated, capsys):
    fb, url = emulated()
    fb.servo(1).trip_alert()
    code, d = run_json(capsys, "reboot", "--port", url, "--id", "1", "--json")
    assert code == 0
    assert d["rebooted"]["1"]["alerts"] == ["overload"] and d["rebooted"]["1"]["now"] == 0
    assert fb.servo(1).hardware_error == 0


def test_factory_reset_asks_and_yes_answers(emulated, monkeypatch, capsys):
    fb, url = emulated()
    s1 = fb.servo(1)
    s1.set(Reg.PWM_LIMIT, 200)
    monkeypatch.setattr(builtins, "input", lambda prompt="": "n")
    assert main(["factory-reset", "--port", url, "--id", "1"]) == 1
    assert s1.get(Reg.PWM_LIMIT) == 200
    assert main(["factory-reset", "--port", url, "--id", "1", "--yes"]) == 0
    assert s1.get(Reg.PWM_LIMIT) == 885 and s1.get(Reg.ID) == 1


# -- neck look ----------------------------------------------------------------------------------

def test_look_against_a_hard_stop_is_a_failure_naming_the_joint(emulated, capsys):
    fb, url = emulated(EmulatedServo(1, stops=(-1.0, 1.0)), EmulatedServo(2))
    code, d = run_json(capsys, "look", "--port", url, "--pan", "1.5", "--tilt", "0",
                       "--wait", "--json")
    assert code == 1
    assert not d["arrived"]
    (short,) = d["short"]
    assert short["joint"] == "pan" and short["goal"] == 1.5
    assert short["position"] == pytest.approx(1.0, abs=0.01) and short["load"] >= 0.5
    # It holds where it stopped instead of pushing on into an overload.
    s1 = fb.servo(1)
    assert abs(s1.get(Reg.GOAL_POSITION) - s1.get(Reg.PRESENT_POSITION)) <= 2
    fb.clock.set(fb.clock.now() + 5.0)
    assert s1.hardware_error == 0


def test_look_recover_clears_a_latched_alert_then_moves(emulated, capsys):
    fb, url = emulated()
    fb.servo(1).trip_alert()
    assert main(["look", "--port", url, "--pan", "0.5", "--tilt", "0", "--wait"]) == 1
    capsys.readouterr()
    assert main(["look", "--port", url, "--pan", "0.5", "--tilt", "0", "--wait",
                 "--recover"]) == 0
    assert fb.servo(1).hardware_error == 0
    assert fb.servo(1).get(Reg.PRESENT_POSITION) == pytest.approx(2048 + 0.5 * 4096 /
                                                                   (2 * math.pi), abs=3)


def test_look_moves_one_joint_alone_in_degrees_at_a_velocity(emulated, capsys):
    fb, url = emulated()
    fb.servo(2).move_by_hand(to=2048 + 200)        # tilt a little up, torque off
    code, d = run_json(capsys, "look", "--port", url, "--pan", "30", "--deg",
                       "--velocity", "20", "--wait", "--json")
    assert code == 0 and d["arrived"]
    assert math.degrees(d["pan"]["position"]) == pytest.approx(30.0, abs=0.2)
    assert d["tilt"]["ticks"] == 2048 + 200         # kept where it was
    assert d["goal"]["tilt"] == pytest.approx(200 * 2 * math.pi / 4096)
    # 30 degrees at 20 deg/s: the profile the driver wrote has that peak velocity.
    v = fb.servo(1).get(Reg.PROFILE_VELOCITY)
    assert v * 0.229 * 6.0 == pytest.approx(20.0, rel=0.05)


def test_look_duration_sets_the_arrival(emulated, capsys):
    fb, url = emulated()
    code, d = run_json(capsys, "look", "--port", url, "--tilt", "0.3", "--duration", "2",
                       "--json")
    assert code == 0 and d["arrival_s"] == pytest.approx(2.0, abs=0.05)
