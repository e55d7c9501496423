"""`neck run` against `neck emulate` in a subprocess (the same code path as a U2D2: a tty
device): the end to end contract - summary, Ctrl-C and SIGTERM, a lossy line, an unplugged
adapter - and faults injected mid-run through `neck emulate --control` (an overload, a drop
burst, a vanished servo: commands on the emulator's stdin, `neck run` in another
subprocess). The same faults injected in process on fake:// are in test_run_in_process.
"""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from neck_cli.main import main

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))


def neck_run(*args):
    return subprocess.Popen([sys.executable, "-m", "neck_cli.main", "run", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env=ENV)


def read_stderr_until(proc, needle: str, timeout=15.0) -> str:
    """Read stderr until ``needle`` has come; the text read (``communicate`` gets the rest).

    Straight from the descriptor: a buffered readline could hold the line we wait for
    while select() says there is nothing more to read.
    """
    fd = proc.stderr.fileno()
    deadline = time.monotonic() + timeout
    buf = b""
    while needle.encode() not in buf:
        left = deadline - time.monotonic()
        if left <= 0:
            raise AssertionError(f"no {needle!r} from neck run; stderr so far: {buf!r}")
        if select.select([fd], [], [], min(left, 0.1))[0]:
            chunk = os.read(fd, 65536)
            if not chunk:       # it ended: what it printed says why
                out = proc.stdout.read() if proc.stdout else ""
                raise AssertionError(f"neck run closed stderr before {needle!r}: {buf!r}; "
                                     f"exit {proc.wait()}, stdout: {out[-2000:]!r}")
            buf += chunk
    return buf.decode(errors="replace")


def wait_for_status(proc, timeout=15.0) -> str:
    """Read stderr until the first status line (the run has started)."""
    return read_stderr_until(proc, " s  target ", timeout)


def finish(proc, timeout=20.0):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


# -- against `neck emulate`, in a subprocess ---------------------------------------------------

def test_run_on_the_emulator_fires_events_in_real_time_and_prints_the_simulate_summary(
        scenario, controlled_emulator, simulate_keys):
    path = controlled_emulator(control=False).path
    t0 = time.monotonic()
    rc, out, err = finish(neck_run(scenario, "--port", path, "--duration", "2.5", "--json"))
    wall = time.monotonic() - t0
    assert rc == 0, err
    s = json.loads(out)
    assert simulate_keys() <= set(s)
    assert s["stopped"] == "duration" and s["error"] is None and s["clock"] == "real"
    assert s["duration_s"] == pytest.approx(2.5, abs=0.05) and 2.5 <= s["wall_s"] < wall
    assert s["points"] == 11                       # the cup arrived at 0.5 s
    assert s["attended"] >= 1 and s["cycles"] >= 1 and s["samples"] > 50
    f = s["faults"]
    assert f["failed_cycles"] == 0 and f["alerts"] == 0 and f["transactions"] > 50
    assert "target" in err                         # a plain status line (stderr is no tty)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_stops_the_run_with_the_summary_the_head_at_rest_and_128_plus_it(scenario, sig,
                                                                               capsys,
                                                                               controlled_emulator):
    path = controlled_emulator(control=False).path
    proc = neck_run(scenario, "--port", path, "--json")
    wait_for_status(proc)
    time.sleep(0.8)
    t0 = time.monotonic()
    proc.send_signal(sig)
    rc, out, err = finish(proc)
    assert time.monotonic() - t0 < 5.0
    assert rc == 128 + sig, err
    s = json.loads(out)
    assert s["stopped"] == sig.name and s["error"] is None
    assert 0.8 < s["duration_s"] < 60.0
    assert f"{sig.name}: stopping" in err
    # The default head rests at (0, 0): read it back through the emulator.
    assert main(["monitor", "--port", path, "--once", "--json"]) == 0
    st = json.loads(capsys.readouterr().out)
    assert st["pan"]["position"] == pytest.approx(0.0, abs=0.01)
    assert st["tilt"]["position"] == pytest.approx(0.0, abs=0.01)
    assert not st["pan"]["moving"] and not st["tilt"]["moving"]


def test_a_lossy_line_is_retried_and_counted(scenario, controlled_emulator):
    path = controlled_emulator("--drop", "0.03", "--corrupt", "0.03", "--seed", "3",
                               control=False).path
    rc, out, err = finish(neck_run(scenario, "--port", path, "--duration", "2", "--json"))
    assert rc == 0, err
    f = json.loads(out)["faults"]
    assert f["retries"] > 0 and f["timeouts"] + f["corrupt"] > 0


def test_an_unplugged_adapter_ends_the_run_with_exit_1_after_a_clean_shutdown(scenario,
                                                                           controlled_emulator):
    emu = controlled_emulator(control=False)
    path = emu.path
    proc = neck_run(scenario, "--port", path, "--json")
    wait_for_status(proc)
    emu.proc.kill()                                # the adapter is gone
    emu.proc.wait()
    rc, out, err = finish(proc, timeout=10.0)
    assert rc == 1
    s = json.loads(out)                            # the summary is still printed
    assert s["stopped"] == "fault" and s["error"]["kind"] == "adapter_lost"
    assert "adapter" in err
    # The hint is said once: the port named once, one question.
    message = s["error"]["message"]
    assert message.count(path) == 1 and message.count("adapter") == 1, message


def test_no_head_on_the_port_is_a_runtime_failure(scenario, capsys):
    assert main(["run", scenario, "--port", "/dev/no-such-neck", "--duration", "1"]) == 1
    assert "cannot connect" in capsys.readouterr().err


# -- against `neck emulate --control`: faults injected mid-run by its commands ----------------

def test_an_overload_injected_in_the_emulator_is_reported_and_recovered(scenario,
                                                                        controlled_emulator):
    emu = controlled_emulator()
    proc = neck_run(scenario, "--port", emu.path, "--duration", "60", "--json")
    try:
        seen = wait_for_status(proc)
        assert emu.send("alert 1 overload") == ["ok alert 1 overload"]
        # Recovered when the emulated servo holds again without the alert (a reboot).
        deadline = time.monotonic() + 15.0
        while not ((servo1 := emulated(emu)[0])["torque"] and servo1["hardware_error"] == 0):
            assert time.monotonic() < deadline, servo1
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc, timeout=30.0)
    finally:
        kill_if_running(proc)
    err = seen + err
    assert rc == 128 + signal.SIGINT, err
    s = json.loads(out)
    (a,) = s["alerts"]
    assert a["joint"] == "pan" and a["names"] == ["overload"] and a["action"] == "recover"
    assert s["faults"]["recoveries"] == 1 and s["error"] is None and s["stopped"] == "SIGINT"
    assert "overload" in err and "pan" in err and "Traceback" not in err


def test_a_drop_burst_in_the_emulator_is_ridden_out(scenario, controlled_emulator):
    emu = controlled_emulator()
    proc = neck_run(scenario, "--port", emu.path, "--duration", "60", "--json")
    try:
        seen = wait_for_status(proc)
        # One write: the emulator times the 0.3 s burst itself, whatever the test's load.
        assert emu.send("drop 1.0", "sleep 0.3", "drop 0") == [
            "ok drop 1.0", "ok sleep 0.3", "ok drop 0"]
        seen += read_stderr_until(proc, "the head answers again")
        proc.send_signal(signal.SIGINT)
        rc, out, err = finish(proc, timeout=30.0)
    finally:
        kill_if_running(proc)
    err = seen + err
    assert rc == 128 + signal.SIGINT, err
    s = json.loads(out)
    f = s["faults"]
    assert f["failed_cycles"] >= 1 and f["outages"] == 1 and f["retries"] > 0
    assert s["error"] is None and s["stopped"] == "SIGINT" and "Traceback" not in err


def test_a_servo_vanished_in_the_emulator_exits_1_after_a_clean_shutdown(scenario,
                                                                          controlled_emulator):
    emu = controlled_emulator()
    proc = neck_run(scenario, "--port", emu.path, "--duration", "30", "--json")
    try:
        seen = wait_for_status(proc)
        assert emu.send("vanish 2") == ["ok vanish 2"]
        rc, out, err = finish(proc, timeout=30.0)
    finally:
        kill_if_running(proc)
    err = seen + err
    assert rc == 1
    s = json.loads(out)                            # the summary is still printed
    assert s["stopped"] == "fault"
    assert s["error"]["kind"] == "servo_lost" and "servo 2" in s["error"]["message"]
    assert "servo 2" in err and "Traceback" not in err
    assert 2.0 <= s["duration_s"] < 30.0          # the grace period, not the duration
    assert [v["vanished"] for v in emulated(emu)] == [False, True]


def emulated(emu) -> list[dict]:
    """The emulated servos as ``status`` describes them."""
    (reply,) = emu.send("status")
    assert reply.startswith("ok status "), reply
    return json.loads(reply[len("ok status "):])["servos"]


def kill_if_running(proc):
    """A `neck run` that an assertion left running: end it and close its pipes."""
    if proc.poll() is None:
        proc.kill()
        proc.communicate(timeout=10)
