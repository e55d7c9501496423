"""The driver commands (scan, look, monitor, doctor, config) on emulated buses."""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys

import pytest

from neck_cli.main import main
from neck_driver import protocol as p
from neck_driver.clock import SimClock
from neck_driver.config import HeadConfig, default_config, save_config
from neck_driver.control_table import HW_OVERLOAD, Reg
from neck_driver.files import parse_toml

_names = itertools.count()
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


@pytest.fixture
def fake():
    """Factory: ``fake(servos=None) -> (url, bus)`` on a fresh SimClock, unregistered after."""
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus
    made = []

    def make(servos=None):
        bus = FakeBus(servos or [EmulatedServo(1), EmulatedServo(2)], clock=SimClock())
        name = f"cli{next(_names)}"
        register_bus(name, bus)
        made.append(name)
        return f"fake://{name}", bus

    yield make
    for name in made:
        unregister_bus(name)


def run(capsys, *argv):
    code = main(list(argv))
    out, err = capsys.readouterr()
    return code, out, err


def test_scan_json_lists_every_servo_with_exactly_the_contract_keys(capsys):
    code, out, _ = run(capsys, "scan", "--port", "fake://demo", "--json")
    assert code == 0
    rows = json.loads(out)
    assert rows == [{"id": i, "model": "xl430-w250", "model_number": 1060, "firmware": 48,
                     "baud": 1_000_000} for i in (1, 2)]


def test_scan_text_and_port_from_the_environment(capsys, monkeypatch):
    monkeypatch.setenv("NECK_PORT", "fake://demo")
    code, out, _ = run(capsys, "scan")
    assert code == 0 and "xl430-w250" in out and "1000000" in out


def test_scan_all_bauds_finds_servos_at_other_rates(capsys, fake):
    from neck_driver.fake import EmulatedServo
    url, _ = fake([EmulatedServo(5, baud=57600), EmulatedServo(6, "xm430-w350")])
    code, out, err = run(capsys, "scan", "--port", url, "--all-bauds", "--json")
    assert code == 0
    from neck_driver.bus import SDK_BAUDS
    # progress on stderr (not a terminal: a line per rate tried); stdout stays JSON
    assert len(err.splitlines()) == len(SDK_BAUDS)
    assert sorted((r["id"], r["baud"], r["model"]) for r in json.loads(out)) == \
        [(5, 57600, "xl430-w250"), (6, 1_000_000, "xm430-w350")]
    code, out, err = run(capsys, "scan", "--port", url, "--baud", "115200", "--json")
    assert code == 1 and json.loads(out) == [] and "--all-bauds" in err


@pytest.mark.parametrize("argv", [
    ["scan", "--port", "fake://demo", "--baud", "12345"],
    ["scan", "--port", "fake://demo", "--baud", "57600", "--all-bauds"],
    ["look", "--port", "fake://demo"],
    ["look", "--port", "fake://demo", "--pan", "0", "--velocity", "1", "--duration", "1"],
    ["config"],
])
def test_bad_usage_exits_2(argv):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2


def test_a_missing_port_is_usage(monkeypatch, capsys):
    monkeypatch.delenv("NECK_PORT", raising=False)
    with pytest.raises(SystemExit) as e:
        main(["scan"])
    assert e.value.code == 2 and "NECK_PORT" in capsys.readouterr().err


def test_a_missing_device_is_a_runtime_failure(capsys):
    code, _, err = run(capsys, "scan", "--port", "/dev/ttyUSB_not_here")
    assert code == 1 and "no such device" in err


@pytest.mark.parametrize("pan,tilt,joint", [("2.5", "0", "pan"), ("0", "-1.5", "tilt"),
                                            ("abc", "0", "pan"), ("0", "nan", "tilt"),
                                            ("inf", "0", "pan"), ("0", "", "tilt")])
def test_look_refuses_bad_targets_with_the_joint_and_range_and_sends_nothing(
        capsys, fake, pan, tilt, joint):
    url, bus = fake()
    code, out, err = run(capsys, "look", "--port", url, "--pan", pan, "--tilt", tilt)
    assert code == 2
    cfg = default_config()
    lo, hi = (cfg.pan.min, cfg.pan.max) if joint == "pan" else (cfg.tilt.min, cfg.tilt.max)
    assert joint in err and f"[{lo:g}, {hi:g}]" in err
    assert len(bus.history) == 0


def test_look_wait_moves_and_prints_the_final_state(capsys, fake):
    url, bus = fake()
    code, out, _ = run(capsys, "look", "--port", url, "--pan", "1.0", "--tilt", "-0.5",
                       "--wait", "--json")
    assert code == 0
    st = json.loads(out)
    assert st["pan"]["position"] == pytest.approx(1.0, abs=0.002)
    assert st["tilt"]["position"] == pytest.approx(-0.5, abs=0.002)
    assert st["pan"]["moving"] is False
    assert bus.clock.now() > 0.5  # it waited on the bus's simulated clock


def test_look_without_wait_reports_the_predicted_arrival(capsys, fake):
    url, bus = fake()
    code, out, _ = run(capsys, "look", "--port", url, "--pan", "0.5", "--tilt", "0", "--json")
    assert code == 0
    assert json.loads(out)["arrival_s"] > 0.2
    assert any(h.instruction.instruction == p.SYNC_WRITE for h in bus.history)


def test_look_uses_the_config_file_ranges(capsys, fake, tmp_path):
    import dataclasses
    url, bus = fake()
    cfg = default_config()
    narrow = dataclasses.replace(cfg, pan=dataclasses.replace(cfg.pan, min=-0.5, max=0.5))
    path = tmp_path / "head.toml"
    save_config(narrow, path)
    code, _, err = run(capsys, "look", "--port", url, "--config", str(path), "--pan", "0.8",
                       "--tilt", "0")
    assert code == 2 and "[-0.5, 0.5]" in err
    path.write_text("schema = 1\n[pan]\nid = 1\n")
    code, _, err = run(capsys, "look", "--port", url, "--config", str(path), "--pan", "0",
                       "--tilt", "0")
    assert code == 2 and "pan" in err


def test_look_at_a_missing_servo_is_a_runtime_failure(capsys, fake):
    from neck_driver.fake import EmulatedServo
    url, _ = fake([EmulatedServo(1)])
    code, _, err = run(capsys, "look", "--port", url, "--pan", "0", "--tilt", "0")
    assert code == 1 and "tilt" in err


def test_monitor_once_json(capsys, fake):
    url, bus = fake()
    bus.servo(2).trip_alert(HW_OVERLOAD)
    code, out, _ = run(capsys, "monitor", "--port", url, "--once", "--json")
    assert code == 0
    st = json.loads(out)
    for name in ("pan", "tilt"):
        for key in ("position", "velocity", "moving", "hardware_error"):
            assert key in st[name]
    assert st["pan"]["hardware_error"] == 0 and st["tilt"]["hardware_error"] == HW_OVERLOAD
    assert st["tilt"]["alerts"] == ["overload"]
    writes = [h for h in bus.history if h.instruction.instruction in (p.WRITE, p.SYNC_WRITE)]
    assert writes == []  # monitoring changes nothing


def test_monitor_once_text_shows_degrees_and_radians(capsys):
    code, out, _ = run(capsys, "monitor", "--port", "fake://demo", "--once")
    assert code == 0 and "rad" in out and "deg" in out and "V" in out


def test_doctor_passes_on_a_healthy_head(capsys, fake):
    url, bus = fake()
    assert run(capsys, "look", "--port", url, "--pan", "0", "--tilt", "0")[0] == 0
    code, out, _ = run(capsys, "doctor", "--port", url)
    assert code == 0 and "all checks passed" in out and "[FAIL]" not in out


def fix_commands(out: str) -> list[list[str]]:
    """The commands doctor's fix lines give, split as a shell would (between backticks)."""
    import re
    import shlex
    return [shlex.split(c) for line in out.splitlines() if line.strip().startswith("fix:")
            for c in re.findall(r"`([^`]*)`", line)]


def test_doctor_fails_eeprom_differences_and_its_fix_applies_the_users_file_unmoved(
        capsys, fake, tmp_path):
    url, bus = fake()
    cfg = default_config()
    narrow = HeadConfig.from_dict({**cfg.to_dict(), "pan": {**cfg.to_dict()["pan"],
                                                            "min": -0.5, "max": 0.5}})
    path = tmp_path / "my head.toml"           # a space: the fix must quote it
    save_config(narrow, path)
    code, out, _ = run(capsys, "doctor", "--port", url, "--config", str(path))
    assert code == 1 and "[FAIL] pan EEPROM" in out and "Velocity Limit" in out
    assert "[WARN]" not in out and "2 check(s) failed" in out
    fixes = fix_commands(out)
    assert fixes and all(f == ["neck", "config", "--apply", "--port", url,
                               "--config", str(path)] for f in fixes)
    assert "stays where it is" in out
    # Copied as written it applies the user's file, not the demo head's, and moves nothing.
    before = len(bus.goal_history)
    code, applied, err = run(capsys, *fixes[0][1:])
    assert code == 0, err
    assert "Min Position Limit" in applied and "stays where it was" in applied
    assert len(bus.goal_history) == before
    assert not any(bus.servo(i).torque for i in (1, 2))
    code, out, _ = run(capsys, "doctor", "--port", url, "--config", str(path))
    assert code == 0 and "all checks passed" in out
    # the demo head's limits differ from the file's now: doctor without --config fails them
    code, out, _ = run(capsys, "doctor", "--port", url)
    assert code == 1 and "[FAIL] pan EEPROM" in out
    assert ["neck", "config", "--apply", "--port", url] in fix_commands(out)
    assert "built-in demo head" in out


WRITES = {p.WRITE, p.REG_WRITE, p.SYNC_WRITE, p.BULK_WRITE, p.ACTION, p.REBOOT,
          p.FACTORY_RESET}


def _head_at(url, bus, pan, *, torque):
    """Leave the pan joint at ``pan`` rad with torque on (moved there) or off (by hand)."""
    from neck_driver.neck import Neck
    with Neck.connect(url, default_config(), clock=bus.clock) as neck:
        neck.move_to(pan, 0.0)
        neck.wait()
        if not torque:
            neck.torque_off()
    return bus.servo(1).get(Reg.PRESENT_POSITION)


def _narrow_file(tmp_path, pan_max=1.0):
    import dataclasses
    cfg = default_config()
    path = tmp_path / "narrow.toml"
    save_config(dataclasses.replace(cfg, pan=dataclasses.replace(cfg.pan, max=pan_max)), path)
    return path


def test_config_apply_with_torque_on_inside_the_new_range_holds_the_head_where_it_is(
        capsys, fake, tmp_path):
    url, bus = fake()
    ticks = _head_at(url, bus, 0.6, torque=True)
    goals, lines = len(bus.goal_history), len(bus.history)
    code, out, err = run(capsys, "config", "--apply", "--port", url, "--config",
                         str(_narrow_file(tmp_path)))
    assert code == 0, err
    assert "Max Position Limit 3286 -> 2699" in out and "stays where it was" in out
    # The only goal is the hold at the present position, for the joint that was written.
    assert [(g.servo_id, g.goal) for g in list(bus.goal_history)[goals:]] == [(1, ticks)]
    assert any(h.instruction.instruction == p.SYNC_WRITE for h in list(bus.history)[lines:])
    bus.clock.set(bus.clock.now() + 5.0)
    assert bus.servo(1).torque and bus.servo(1).get(Reg.PRESENT_POSITION) == ticks
    assert bus.servo(1).get(Reg.MAX_POSITION_LIMIT) == 2699


def test_config_apply_refuses_a_torque_on_joint_outside_the_new_range_and_writes_nothing(
        capsys, fake, tmp_path):
    url, bus = fake()
    ticks = _head_at(url, bus, 1.5, torque=True)
    goals, lines = len(bus.goal_history), len(bus.history)
    code, out, err = run(capsys, "config", "--apply", "--port", url, "--config",
                         str(_narrow_file(tmp_path)))
    assert code == 1 and out == ""
    # the joint, its angle (rad and deg), the new range and what to do
    assert "pan" in err and "1.500 rad" in err and "86.0 deg" in err and "[-1.9, 1]" in err
    assert "neck look" in err and "torque off" in err and "nothing was written" in err
    assert len(bus.goal_history) == goals
    assert not [h for h in list(bus.history)[lines:] if h.instruction.instruction in WRITES]
    assert bus.servo(1).get(Reg.MAX_POSITION_LIMIT) == 3286
    assert bus.servo(1).torque and bus.servo(1).get(Reg.PRESENT_POSITION) == ticks


def test_config_apply_with_torque_off_outside_the_new_range_applies_and_sends_no_goal(
        capsys, fake, tmp_path):
    url, bus = fake()
    ticks = _head_at(url, bus, 1.5, torque=False)
    goals = len(bus.goal_history)
    code, out, err = run(capsys, "config", "--apply", "--port", url, "--config",
                         str(_narrow_file(tmp_path)))
    assert code == 0, err
    assert "Max Position Limit 3286 -> 2699" in out
    assert len(bus.goal_history) == goals
    assert not bus.servo(1).torque and bus.servo(1).get(Reg.PRESENT_POSITION) == ticks
    # neck look with the file: torque on brings the joint back into the range, then moves;
    # no goal outside the new limits
    code, _, err = run(capsys, "look", "--port", url, "--config",
                       str(_narrow_file(tmp_path)), "--pan", "0", "--tilt", "0", "--wait")
    assert code == 0, err
    assert bus.servo(1).torque and bus.servo(1).get(Reg.PRESENT_POSITION) == 2048
    assert all(g.goal <= 2699 for g in list(bus.goal_history)[goals:] if g.servo_id == 1)


def test_doctor_strict_also_fails_the_warnings(capsys, fake):
    url, bus = fake()
    assert run(capsys, "config", "--apply", "--port", url)[0] == 0
    from neck_driver.control_table import Reg
    bus.servo(1).set(Reg.STATUS_RETURN_LEVEL, 1)
    code, out, _ = run(capsys, "doctor", "--port", url)
    assert code == 0 and "[WARN] pan status return level" in out
    assert ["neck", "config", "--apply", "--port", url] in fix_commands(out)
    code, out, _ = run(capsys, "doctor", "--port", url, "--strict")
    assert code == 1 and "[FAIL] pan status return level" in out


def test_doctor_fix_commands_name_the_port(capsys, fake):
    from neck_driver.fake import EmulatedServo
    url, _ = fake([EmulatedServo(1, baud=57600)])
    code, out, _ = run(capsys, "doctor", "--port", url)
    assert code == 1
    fixes = fix_commands(out)
    assert ["neck", "calibrate", "setup", "--port", url, "--pan-id", "1", "--tilt-id", "2",
            "--baud", "1000000"] in fixes
    assert ["neck", "scan", "--port", url, "--all-bauds"] in fixes


def test_config_apply_needs_a_port_and_port_goes_with_apply_only(capsys, monkeypatch):
    monkeypatch.delenv("NECK_PORT", raising=False)
    with pytest.raises(SystemExit) as e:
        main(["config", "--apply"])
    assert e.value.code == 2 and "--port" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["config", "--default", "--config", "x.toml"])
    assert e.value.code == 2 and "--apply" in capsys.readouterr().err


def test_doctor_reports_alerts_with_a_fix(capsys, fake):
    url, bus = fake()
    bus.servo(1).trip_alert(HW_OVERLOAD)
    code, out, _ = run(capsys, "doctor", "--port", url)
    assert code == 1 and "[FAIL] pan alerts" in out and "overload" in out and "fix:" in out


def test_doctor_finds_a_wrong_baud_and_a_wrong_model(capsys, fake, tmp_path):
    from neck_driver.fake import EmulatedServo
    url, _ = fake([EmulatedServo(1, baud=57600), EmulatedServo(2, baud=57600)])
    code, out, _ = run(capsys, "doctor", "--port", url)
    assert code == 1 and "57600" in out and "fix:" in out
    url, _ = fake([EmulatedServo(1), EmulatedServo(2, "xm430-w350")])
    code, out, _ = run(capsys, "doctor", "--port", url)
    assert code == 1 and "[FAIL] tilt servo" in out and "xm430-w350" in out


def test_doctor_on_a_missing_port(capsys):
    code, out, _ = run(capsys, "doctor", "--port", "/dev/ttyUSB_not_here")
    assert code == 1 and "[FAIL] port access" in out


def test_config_default_and_check(capsys, tmp_path):
    code, out, _ = run(capsys, "config", "--default")
    assert code == 0
    assert HeadConfig.from_dict(parse_toml(out)) == default_config()
    path = tmp_path / "head.toml"
    path.write_text(out)
    assert run(capsys, "config", "--check", str(path))[0] == 0
    path.write_text(out.replace("fovea = 0.5", "fovea = 5.0"))
    code, _, err = run(capsys, "config", "--check", str(path))
    assert code == 2 and "camera.fovea" in err


def test_commands_work_on_the_path_printed_by_neck_emulate(capsys):
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", "emulate"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            cwd=ROOT)
    try:
        path = proc.stdout.readline().strip()
        code, out, _ = run(capsys, "scan", "--port", path, "--json")
        assert code == 0 and [r["id"] for r in json.loads(out)] == [1, 2]
        code, out, _ = run(capsys, "look", "--port", path, "--pan", "0.3", "--tilt", "0.1",
                           "--wait", "--json")
        assert code == 0 and json.loads(out)["pan"]["position"] == pytest.approx(0.3, abs=0.002)
        code, out, _ = run(capsys, "monitor", "--port", path, "--once", "--json")
        assert code == 0 and json.loads(out)["tilt"]["position"] == pytest.approx(0.1, abs=0.002)
    finally:
        proc.terminate()
        proc.wait(timeout=5)
        proc.stdout.close()
