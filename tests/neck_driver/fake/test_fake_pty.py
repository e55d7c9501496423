"""The out-of-process face: ``neck emulate`` on a pseudo-terminal, used through the SDK."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import serial
from dynamixel_sdk import COMM_RX_TIMEOUT, COMM_SUCCESS, PacketHandler

from neck_driver import protocol as p
from neck_driver.clock import RealClock
from neck_driver.fake import EmulatedServo, FakeBus
from neck_driver.fake.pty_bridge import PtyBridge
from neck_driver.port import SpinningUrlPort

ROOT = Path(__file__).resolve().parents[3]


UrlPort = SpinningUrlPort  # the SDK's PortHandler over a pyserial URL


def neck(*args, **kwargs):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.Popen([sys.executable, "-m", "neck_cli.main", *args], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kwargs)


@pytest.fixture
def emulator():
    procs = []

    def start(*args):
        proc = neck("emulate", *args)
        procs.append(proc)
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/"), (path, proc.stderr.read() if proc.poll() else "")
        return proc, path

    yield start
    for proc in procs:
        if proc.poll() is None:
            proc.kill()
        proc.wait(5)
        proc.stdout.close()
        proc.stderr.close()


def test_neck_emulate_serves_real_servos_and_stops_on_sigterm(emulator):
    proc, path = emulator("--servo", "1=xl430-w250", "--servo", "2=xm430-w350,stops=-1:1")
    port = UrlPort(path)
    assert port.openPort()
    ph = PacketHandler(2.0)
    try:
        assert ph.ping(port, 1) == (1060, COMM_SUCCESS, 0)
        assert ph.ping(port, 2) == (1020, COMM_SUCCESS, 0)
        assert ph.write1ByteTxRx(port, 2, 64, 1) == (COMM_SUCCESS, 0)
        assert ph.write4ByteTxRx(port, 2, 116, 2600) == (COMM_SUCCESS, 0)
        deadline = time.monotonic() + 3
        position = None
        while time.monotonic() < deadline:
            position, result, error = ph.read4ByteTxRx(port, 2, 132)
            if position == 2600:
                break
            time.sleep(0.02)
        assert position == 2600
        # Another baud rate on the tty: the servos hear garbage and stay silent.
        assert port.setBaudRate(57600)
        assert ph.ping(port, 1)[1] == COMM_RX_TIMEOUT
    finally:
        port.closePort()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0


def test_neck_emulate_exits_0_on_sigint(emulator):
    proc, path = emulator("--baud", "57600", "--drop", "0", "--corrupt", "0", "--seed", "5")
    port = UrlPort(path)
    port.baudrate = 57600
    assert port.openPort()
    try:
        assert PacketHandler(2.0).ping(port, 2) == (1060, COMM_SUCCESS, 0)
    finally:
        port.closePort()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(10) == 0


@pytest.mark.parametrize("args", [
    ["--servo", "1=xl430-w999"], ["--servo", "300=xl430-w250"], ["--servo", "1"],
    ["--servo", "1=xl430-w250", "--servo", "1=xm430-w350"], ["--baud", "12345"],
    ["--drop", "1.5"], ["--corrupt", "-0.1"], ["--seed", "x"],
    ["--servo", "1=xl430-w250,stops=1:-1"], ["--servo", "1=xl430-w250,stops=-4:1"],
    ["--servo", "1=xl430-w250,stop=1"], ["--bogus"],
])
def test_bad_flags_exit_2_with_a_message(args):
    proc = neck("emulate", *args)
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert out == "" and "error" in err


def test_in_process_bridge_honours_the_clients_baud():
    bus = FakeBus([EmulatedServo(1, return_delay=0)], clock=RealClock())
    with PtyBridge(bus) as bridge:
        ping, status = p.encode_instruction(1, p.PING), p.encode_status(1, 0, p.u16(1060) + b"0")
        with serial.serial_for_url(bridge.path, baudrate=1_000_000, timeout=0.1) as s:
            s.write(ping)
            assert s.read(14) == status
            s.baudrate = 115200
            s.write(ping)
            assert s.read(14) == b""
        assert bridge.error is None


def test_neck_emulate_runs_the_motor_model_on_request(emulator):
    proc, path = emulator("--servo", "1=xl430-w250", "--dynamics", "motor")
    port = UrlPort(path)
    assert port.openPort()
    ph = PacketHandler(2.0)
    try:
        assert ph.write1ByteTxRx(port, 1, 64, 1) == (COMM_SUCCESS, 0)
        assert ph.write4ByteTxRx(port, 1, 116, 2048 + 1024) == (COMM_SUCCESS, 0)
        position, result, _ = ph.read4ByteTxRx(port, 1, 132)
        assert result == COMM_SUCCESS and position < 2048 + 512    # the motor takes its time
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and abs(position - (2048 + 1024)) > 10:
            time.sleep(0.02)
            position = ph.read4ByteTxRx(port, 1, 132)[0]
        assert abs(position - (2048 + 1024)) <= 10
    finally:
        port.closePort()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(10) == 0


def test_neck_emulate_refuses_an_unknown_dynamics_model():
    proc = neck("emulate", "--dynamics", "warp")
    out, err = proc.communicate(timeout=20)
    assert proc.returncode == 2
    assert out == "" and "error" in err
