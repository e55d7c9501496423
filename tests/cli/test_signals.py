"""SIGINT, SIGTERM and SIGHUP stop every command that moves the head alike: the head is
stopped, what the command changed is put back, and it exits 128 + the signal. Each case
runs the command in a subprocess against `neck emulate` and reads the emulated servos'
registers back through a bus of its own after the command has gone.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from neck_cli.main import main
from neck_driver.bus import DynamixelBus
from neck_driver.control_table import Reg

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
SIGNALS = [signal.SIGINT, signal.SIGTERM, signal.SIGHUP]
WATCHED = (Reg.TORQUE_ENABLE, Reg.PWM_LIMIT, Reg.MIN_POSITION_LIMIT, Reg.MAX_POSITION_LIMIT,
           Reg.HOMING_OFFSET, Reg.VELOCITY_LIMIT, Reg.DRIVE_MODE, Reg.PROFILE_VELOCITY,
           Reg.PROFILE_ACCELERATION)


def neck(*argv: str, stdin: str | None = None) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", *argv],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=ROOT, env=ENV)
    assert proc.stdin is not None
    if stdin is not None:
        proc.stdin.write(stdin)
        proc.stdin.flush()
    return proc


def registers(path: str) -> dict[int, dict[Reg, int]]:
    """The watched registers of servos 1 and 2, read through a bus of the test's own."""
    with DynamixelBus.open(path) as bus:
        return {sid: {r: bus.read(sid, r) for r in (*WATCHED, Reg.GOAL_POSITION,
                                                    Reg.PRESENT_POSITION, Reg.MOVING,
                                                    Reg.MOVING_STATUS)}
                for sid in (1, 2)}


def still(path: str) -> dict[int, dict[Reg, int]]:
    """The registers once both servos have stopped moving (a stopped joint brakes first).

    Moving (122) clears below the Moving Threshold while the profile still creeps on, so the
    profile's own bit (Moving Status bit 1) must be clear too."""
    deadline = time.monotonic() + 10.0
    while True:
        regs = registers(path)
        if not any(r[Reg.MOVING] or r[Reg.MOVING_STATUS] & 0x02 for r in regs.values()):
            return regs
        assert time.monotonic() < deadline, regs
        time.sleep(0.2)


def status(emu) -> list[dict]:
    (reply,) = emu.send("status")
    return json.loads(reply[len("ok status "):])["servos"]


def wait_until_moving(emu, servo_id: int, away_ticks: int = 30, timeout: float = 30.0) -> None:
    """Until the emulated servo's position is ``away_ticks`` from where it was."""
    start = status(emu)[servo_id - 1]["position"]
    deadline = time.monotonic() + timeout
    while abs(status(emu)[servo_id - 1]["position"] - start) < away_ticks:
        assert time.monotonic() < deadline, "the head never moved"
        time.sleep(0.05)


def interrupt(proc: subprocess.Popen, sig: int) -> tuple[int, str, str]:
    proc.send_signal(sig)
    out, err = proc.communicate(timeout=30)
    return proc.returncode, out, err


@pytest.fixture
def head_file(tmp_path, capsys):
    """The default head file, but slow (0.3 rad/s): a move lasts long enough to interrupt."""
    path = tmp_path / "head.toml"
    assert main(["config", "--default"]) == 0
    text = capsys.readouterr().out.replace("max_velocity = 2.0", "max_velocity = 0.3")
    path.write_text(text)
    return path


@pytest.mark.parametrize("sig", SIGNALS)
def test_a_signal_during_range_probing_restores_the_servos_and_exits_128_plus_it(
        sig, controlled_emulator, head_file):
    emu = controlled_emulator()
    before = registers(emu.path)
    proc = neck("calibrate", "range", "--auto", "--port", emu.path, "--config", str(head_file),
                stdin="y\n")
    try:
        wait_until_moving(emu, 1)     # probing: PWM Limit low, limits wide, torque on
        rc, out, err = interrupt(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert rc == 128 + sig, err
    after = still(emu.path)
    for sid in (1, 2):
        for reg in WATCHED:
            assert after[sid][reg] == before[sid][reg], (sid, reg, before[sid], after[sid])
    moved = after[1][Reg.PRESENT_POSITION]
    time.sleep(0.5)
    assert registers(emu.path)[1][Reg.PRESENT_POSITION] == moved   # nothing drives it on
    assert head_file.read_text().count("max_velocity = 0.3") == 2    # the file untouched


@pytest.mark.parametrize("sig", SIGNALS)
def test_a_signal_during_look_wait_stops_the_head_and_exits_128_plus_it(
        sig, controlled_emulator, head_file):
    emu = controlled_emulator()
    proc = neck("look", "--port", emu.path, "--config", str(head_file), "--pan", "1.5",
                "--tilt", "0", "--wait")
    try:
        wait_until_moving(emu, 1)
        rc, out, err = interrupt(proc, sig)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert rc == 128 + sig, err
    after = still(emu.path)
    pan = after[1]
    # Held where it stopped, well short of the goal (1.5 rad = tick 3026), torque on.
    assert pan[Reg.TORQUE_ENABLE] == 1
    assert abs(pan[Reg.GOAL_POSITION] - pan[Reg.PRESENT_POSITION]) <= 3
    assert pan[Reg.PRESENT_POSITION] < 2900
    time.sleep(0.5)
    assert registers(emu.path)[1][Reg.PRESENT_POSITION] == pan[Reg.PRESENT_POSITION]


# `neck config --apply` writes for milliseconds: a servo of the emulator sends the signal
# itself the moment the EEPROM write arrives (the in-process fake:// bus serves in the main
# thread, so the command is interrupted inside that transaction), and the script prints the
# emulated registers, read from the model, once the command has returned.
APPLY_SCRIPT = """
import json, os, sys
from neck_driver.control_table import Reg
from neck_driver.fake import EmulatedServo, FakeBus, register_bus
from neck_cli.main import main

SIG = int(sys.argv[1])

class Interrupting(EmulatedServo):
    armed = False

    def write_block(self, address, data, t):
        if self.armed and address == self.table[Reg.MIN_POSITION_LIMIT].address:
            os.kill(os.getpid(), SIG)
        return super().write_block(address, data, t)

bus = FakeBus([Interrupting(1), EmulatedServo(2)])
register_bus("apply", bus)
assert main(["look", "--port", "fake://apply", "--pan", "0.2", "--tilt", "0", "--wait"]) == 0
bus.servo(1).armed = True
rc = main(["config", "--apply", "--port", "fake://apply", "--config", sys.argv[2]])
print(json.dumps({"rc": rc, "servos": {s.id: {"torque": s.get(Reg.TORQUE_ENABLE),
                                                "min": s.get(Reg.MIN_POSITION_LIMIT)}
                                         for s in bus.servos}}))
"""


@pytest.mark.parametrize("sig", SIGNALS)
def test_a_signal_during_config_apply_leaves_torque_as_found_and_exits_128_plus_it(
        sig, tmp_path, capsys):
    assert main(["config", "--default"]) == 0
    path = tmp_path / "narrow.toml"   # other pan limits: apply turns torque off to write
    path.write_text(capsys.readouterr().out.replace("min = -1.9", "min = -1.5", 1))
    proc = subprocess.run([sys.executable, "-c", APPLY_SCRIPT, str(int(sig)), str(path)],
                          capture_output=True, text=True, cwd=ROOT, env=ENV, timeout=60)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["rc"] == 128 + sig, proc.stderr
    # Interrupted as it wrote the pan's limits: both joints hold as they did before.
    assert out["servos"]["1"]["torque"] == 1 and out["servos"]["2"]["torque"] == 1


def test_ctrl_c_ends_monitor_with_130(controlled_emulator):
    emu = controlled_emulator()
    proc = neck("monitor", "--port", emu.path)
    try:
        assert proc.stdout is not None
        proc.stdout.readline()        # it reads and prints
        rc, out, err = interrupt(proc, signal.SIGINT)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert rc == 130, err
