"""`neck run` in process on fake://, where the test process holds the bus: faults injected
mid-run (overloads, past the budget too, a drop burst, a servo vanished or back within the
grace period), cheaper and deterministic in what is injected when; the run matching
`neck simulate` on a simulated bus; the status line; bad input.
"""

from __future__ import annotations

import io
import itertools
import json
import os
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

from neck_cli.main import main
from neck_driver.clock import RealClock
from neck_driver.control_table import HW_OVERLOAD
from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus

_names = itertools.count()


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
def test_on_a_simulated_fake_bus_the_run_matches_neck_simulate(which, request, capsys,
                                                               simulate_json):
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
    # The cup's frame arrives mid-run in `scenario`: a changing scene is bounded over its
    # static phases, so both have a bound.
    assert s["lower_bound_s"] > 0 and s["bound_ratio"] > 0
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


def test_a_bad_scenario_exits_2_naming_the_key(tmp_path, live_bus, capsys, scenario):
    url, bus = live_bus
    path = tmp_path / "bad.toml"
    path.write_text(Path(scenario).read_text().replace('type = "object"', 'type = "object"\ncolour = "red"'))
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
