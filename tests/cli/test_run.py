"""`neck run`: a scenario in real time on a head.

Against `neck emulate` in a subprocess (the same code path as a U2D2: a tty device) for the
end to end contract - summary, Ctrl-C and SIGTERM, a lossy line, an unplugged adapter - and
with faults injected mid-run through `neck emulate --control` (an overload, a drop burst, a
vanished servo: commands on the emulator's stdin, `neck run` in another subprocess).

The same faults, and a few more (overloads past the budget, a servo back within the grace
period), are also injected in process on fake://, where the test process holds the bus:
cheaper and deterministic in what is injected when.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import select
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager, redirect_stdout
from pathlib import Path

import pytest

from neck_cli.main import main
from neck_driver.clock import RealClock
from neck_driver.control_table import HW_OVERLOAD
from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
_names = itertools.count()

SCENARIO = """
schema = 1
duration = 60.0
robot = "robot"
nodes = [{ id = "robot", type = "robot" }, { id = "t1", type = "table" }]
edges = [
  { source = "robot", target = "t1", xyz = [2.0, 0.0, 0.0] },
  { source = "robot", target = "t1", content = "want_see" },
]
[[events]]
at = 0.5
action = "add_node"
id = "cup"
type = "object"
[[events]]
at = 0.5
action = "add_edge"
source = "robot"
target = "cup"
xyz = [1.0, 0.5, 0.0]
[[events]]
at = 0.5
action = "add_edge"
source = "robot"
target = "cup"
content = "want_see"
"""

# The same scene with the cup in place from the start and only its want_see edge arriving:
# no frame moves, so it has a lower bound (SCENARIO's cup transform arriving at 0.5 s
# counts as a move: no bound).
STATIC = """
schema = 1
duration = 60.0
robot = "robot"
nodes = [{ id = "robot", type = "robot" }, { id = "t1", type = "table" },
         { id = "cup", type = "object" }]
edges = [
  { source = "robot", target = "t1", xyz = [2.0, 0.0, 0.0] },
  { source = "robot", target = "t1", content = "want_see" },
  { source = "robot", target = "cup", xyz = [1.0, 0.5, 0.0] },
]
[[events]]
at = 0.5
action = "add_edge"
source = "robot"
target = "cup"
content = "want_see"
"""


@pytest.fixture
def static_scenario(tmp_path):
    path = tmp_path / "static.toml"
    path.write_text(STATIC)
    return str(path)


@pytest.fixture
def scenario(tmp_path):
    path = tmp_path / "scene.toml"
    path.write_text(SCENARIO)
    return str(path)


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
            if not chunk:
                raise AssertionError(f"neck run closed stderr before {needle!r}: {buf!r}")
            buf += chunk
    return buf.decode(errors="replace")


def wait_for_status(proc, timeout=15.0) -> str:
    """Read stderr until the first status line (the run has started)."""
    return read_stderr_until(proc, " s  target ", timeout)


def finish(proc, timeout=20.0):
    out, err = proc.communicate(timeout=timeout)
    return proc.returncode, out, err


def simulate_json(scenario: str, *argv: str) -> dict:
    """What `neck simulate SCENARIO --json` prints (the command, not ``simulate()``: the
    command adds its reporters' keys, e.g. the lower bound, which ``simulate()`` alone
    does not - comparing with the bare function is how `neck run` lost them unseen)."""
    out = io.StringIO()
    with redirect_stdout(out):
        assert main(["simulate", scenario, *argv, "--json"]) == 0
    return json.loads(out.getvalue())


def simulate_keys() -> set[str]:
    return set(simulate_json(str(ROOT / "attention" / "trials" / "scenarios" / "exp1.toml"),
                             "--duration", "1"))


# -- against `neck emulate`, in a subprocess ---------------------------------------------------

def test_run_on_the_emulator_fires_events_in_real_time_and_prints_the_simulate_summary(
        scenario, controlled_emulator):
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


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_stops_the_run_cleanly_with_the_summary_and_the_head_at_rest(scenario, sig,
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
    assert rc == 0, err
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
    assert rc == 0, err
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
    assert rc == 0, err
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


# -- in process, fake:// with faults injected mid-run -----------------------------------------

@pytest.fixture
def live_bus():
    """A real-time fake:// bus of the demo pair; yields (url, bus)."""
    bus = FakeBus([EmulatedServo(1), EmulatedServo(2)], clock=RealClock())
    name = f"run-{os.getpid()}-{next(_names)}"
    register_bus(name, bus)
    yield f"fake://{name}", bus
    unregister_bus(name)


@contextmanager
def at(seconds, fn):
    timer = threading.Timer(seconds, fn)
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        timer.join()


def run_json(capsys, *argv):
    code = main(["run", *argv, "--json"])
    out, err = capsys.readouterr()
    return code, json.loads(out) if out.strip() else None, err


def test_an_injected_overload_is_reported_and_recovered(scenario, live_bus, capsys):
    url, bus = live_bus
    with at(1.0, lambda: bus[1].trip_alert(HW_OVERLOAD)):
        code, s, err = run_json(capsys, scenario, "--port", url, "--duration", "2.5")
    assert code == 0, err
    (a,) = s["alerts"]
    assert a["joint"] == "pan" and a["names"] == ["overload"] and a["action"] == "recover"
    assert s["faults"]["recoveries"] == 1 and s["error"] is None
    assert "overload" in err and "pan" in err
    assert bus[1].torque                           # recovered: holding again


def test_overloads_past_the_budget_exit_1_with_torque_off(scenario, live_bus, capsys):
    url, bus = live_bus
    stop = threading.Event()

    def keep_tripping():
        while not stop.wait(0.3):
            bus[1].trip_alert(HW_OVERLOAD)

    t = threading.Thread(target=keep_tripping)
    t.start()
    try:
        code, s, err = run_json(capsys, scenario, "--port", url, "--duration", "10")
    finally:
        stop.set()
        t.join()
    assert code == 1
    assert s["error"]["kind"] == "alert" and s["faults"]["recoveries"] == 3
    assert not bus[1].torque and not bus[2].torque
    assert s["duration_s"] < 5.0


def test_a_drop_burst_is_ridden_out(scenario, live_bus, capsys):
    url, bus = live_bus

    def burst():
        bus.faults.drop = 1.0
        time.sleep(0.3)
        bus.faults.drop = 0.0

    with at(0.8, burst):
        code, s, err = run_json(capsys, scenario, "--port", url, "--duration", "2")
    assert code == 0, err
    f = s["faults"]
    assert f["failed_cycles"] >= 2 and f["outages"] == 1 and f["retries"] > 0
    assert s["error"] is None


def test_a_vanished_servo_exits_1_after_the_grace_period(scenario, live_bus, capsys):
    url, bus = live_bus
    t0 = time.monotonic()
    with at(0.5, lambda: bus.vanish(2)):
        code, s, err = run_json(capsys, scenario, "--port", url, "--duration", "30")
    assert code == 1
    assert s["error"]["kind"] == "servo_lost" and "servo 2" in s["error"]["message"]
    assert 2.0 <= s["duration_s"] <= 4.0 and time.monotonic() - t0 < 8.0
    assert "servo 2" in err
    assert "attention-server" not in [t.name for t in threading.enumerate()]


def test_a_servo_back_within_the_grace_period_is_resumed(scenario, live_bus, capsys):
    url, bus = live_bus
    with at(0.5, lambda: bus.vanish(1, 1.0)):
        code, s, err = run_json(capsys, scenario, "--port", url, "--duration", "2.5")
    assert code == 0, err
    assert s["faults"]["outages"] == 1 and s["error"] is None


def _same(a, b) -> bool:
    """Equal, floats to 1e-9: the run's times are clock times minus its start, which depends
    on how long connecting took on the simulated bus (the last bits of each float do)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) or isinstance(b, float):
        return isinstance(a, (int, float)) and isinstance(b, (int, float)) \
            and a == pytest.approx(b, rel=1e-9, abs=1e-9)
    return a == b


@pytest.mark.parametrize("which", ["scenario", "static_scenario"])
def test_on_a_simulated_fake_bus_the_run_matches_neck_simulate(which, request, capsys):
    scenario = request.getfixturevalue(which)
    name = f"run-sim-{next(_names)}"
    try:
        code, s, err = run_json(capsys, scenario, "--port", f"fake://{name}?clock=sim",
                                "--duration", "20")
    finally:
        unregister_bus(name)
    assert code == 0, err
    ref = simulate_json(scenario, "--duration", "20")
    assert set(ref) <= set(s)
    for key in ("points", "attended", "unattended_s", "epoch_times_s", "fovea_fraction",
                "rotation_rad", "cycles", "duration_s", "samples",
                "lower_bound_s", "lower_bound", "bound_ratio"):
        assert _same(s[key], ref[key]), key
    if which == "static_scenario":
        assert s["lower_bound_s"] > 0 and s["bound_ratio"] > 0
    else:                                   # the cup's frame arrives mid-run: a moving scene
        assert s["lower_bound_s"] is None and s["bound_ratio"] is None
    assert s["clock"] == "simulated"


def test_the_human_summary_has_the_lower_bound_line_of_neck_simulate(static_scenario, capsys):
    name = f"run-sim-{next(_names)}"
    try:
        code = main(["run", static_scenario, "--port", f"fake://{name}?clock=sim",
                     "--duration", "5"])
        out = capsys.readouterr().out
    finally:
        unregister_bus(name)
    assert code == 0
    assert main(["simulate", static_scenario, "--duration", "5"]) == 0
    line = [ln for ln in capsys.readouterr().out.splitlines() if "lower bound" in ln]
    assert line and line[0] in out.splitlines()


class FakeTTY(io.StringIO):
    def isatty(self):
        return True


def test_the_live_status_line_on_a_terminal(scenario, capsys, monkeypatch):
    monkeypatch.setattr(sys, "stderr", FakeTTY())
    code = main(["run", scenario, "--port", "fake://demo", "--duration", "1"])
    shown = sys.stderr.getvalue()
    out = capsys.readouterr().out
    assert code == 0
    assert shown.count("\r") >= 3 and "\x1b[K" in shown
    assert "target" in shown and "points" in shown and "max unattended" in shown
    assert out.startswith("scenario scene  policy paper") and "attend events" in out
    assert "communication" in out and "stopped: duration" in out


def test_port_from_the_environment(scenario, capsys, monkeypatch):
    monkeypatch.setenv("NECK_PORT", "fake://demo")
    code, s, err = run_json(capsys, scenario, "--duration", "0.5")
    assert code == 0 and s["stopped"] == "duration"


# -- bad input: exit 2, nothing moves ------------------------------------------------------------

@pytest.mark.parametrize("argv, needle", [
    (["--duration", "0"], "--duration"),
    (["--duration", "nan"], "--duration"),
    (["--config", "/no/such/head.toml"], "head file"),
])
def test_bad_flags_exit_2_before_anything_moves(scenario, live_bus, capsys, argv, needle):
    url, bus = live_bus
    code = main(["run", scenario, "--port", url, *argv])
    assert code == 2 and needle in capsys.readouterr().err
    assert len(bus.history) == 0


def test_a_bad_scenario_exits_2_naming_the_key(tmp_path, live_bus, capsys):
    url, bus = live_bus
    path = tmp_path / "bad.toml"
    path.write_text(SCENARIO.replace('type = "object"', 'type = "object"\ncolour = "red"'))
    assert main(["run", str(path), "--port", url]) == 2
    assert "events[0].colour" in capsys.readouterr().err
    assert main(["run", str(tmp_path / "missing.toml"), "--port", url]) == 2
    assert len(bus.history) == 0


def test_no_port_and_unknown_policy_are_usage_errors(scenario, capsys, monkeypatch):
    monkeypatch.delenv("NECK_PORT", raising=False)
    assert main(["run", scenario]) == 2
    assert "--port" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["run", scenario, "--port", "fake://demo", "--policy", "nope"])
    assert e.value.code == 2
