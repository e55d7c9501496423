"""The commands that record, replay and draw: --record on neck simulate / run / monitor,
neck replay (its summary equal to the run's), --plot, the live table, and bad input."""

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

from .conftest import independent_read

ROOT = Path(__file__).resolve().parents[2]
ENV = dict(os.environ, PYTHONPATH=str(ROOT))
PNG = b"\x89PNG\r\n\x1a\n"


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """One recorded simulation: (summary printed by neck simulate --json, the file)."""
    import contextlib
    import io

    path = tmp_path_factory.mktemp("sim") / "sim.mcap"
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(["simulate", "exp2_one_table", "--duration", "6", "--policy", "coverage",
                     "--json", "--record", str(path)])
    assert code == 0
    return json.loads(out.getvalue()), path


def test_replay_json_equals_the_simulations(simulated, capsys):
    summary, path = simulated
    code, out, err = run(capsys, "replay", path, "--json")
    assert code == 0 and err == ""
    assert json.loads(out) == summary
    counts, decoded = independent_read(path)
    # one /joint_states and one /attention/points per sample the metrics took
    assert counts["/joint_states"] == counts["/attention/points"] == summary["samples"]
    assert counts["/neck/run_info"] == 2 and counts["/tf_static"] == 1
    attends = [m for m in decoded["/attention/events"] if m.kind == 2]
    assert sum(len(m.ids) for m in attends) == summary["attended"]
    goals = decoded["/attention/goals"]
    assert goals and all(g.arrival_t >= g.t for g in goals) and any(g.tour for g in goals)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
              for m in decoded["/joint_states"]]
    assert stamps == sorted(stamps) and stamps[-1] < 7.0 + stamps[0]   # simulated time


def test_replay_recomputes_a_recording_cut_short(simulated, tmp_path, capsys):
    summary, path = simulated
    from mcap.reader import make_reader

    with path.open("rb") as f:
        summary_ = make_reader(f).get_summary()
    assert summary_ is not None
    chunks = sorted(summary_.chunk_indexes, key=lambda c: c.chunk_start_offset)
    # At most 500 messages a chunk, so the run's samples span several chunks however fast
    # the machine (a fast one fills them by count before the 0.5 s timer closes one). Killed
    # as a chunk after the first, holding part of the run's second half, began to be written
    # (the last chunk by offset can hold only messages stamped early, e.g. END's):
    assert len(chunks) >= 2
    half = max(c.message_end_time for c in chunks) / 2
    lost = next(c for c in chunks[1:] if c.message_end_time > half)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: lost.chunk_start_offset + 16])
    code, out, err = run(capsys, "replay", cut, "--json")
    assert code == 0 and err                      # notes: cut short, no end
    part = json.loads(out)
    assert 0 < part["samples"] < summary["samples"]
    assert part["duration_s"] < summary["duration_s"]


# matplotlib keeps the font files it rendered with open in its cache, by design.
@pytest.mark.leaks_allowed
def test_replay_plots_the_run(simulated, tmp_path, capsys):
    _, path = simulated
    code, _, err = run(capsys, "replay", path, "--plot", tmp_path / "figs")
    assert code == 0
    names = sorted(p.name for p in (tmp_path / "figs").iterdir())
    assert names == ["fig6_fovea_fraction.png", "fig7_epoch_time.png",
                     "fig8_epoch_rotation.png", "scene_exp2_one_table.png",
                     "table1_unattended.png"]
    assert all((tmp_path / "figs" / n).read_bytes().startswith(PNG) for n in names)


@pytest.mark.leaks_allowed
def test_simulate_plots_several_policies(tmp_path, capsys):
    code, out, _ = run(capsys, "simulate", "exp1", "--duration", "4", "--policy",
                       "paper,coverage", "--json", "--plot", tmp_path / "p")
    assert code == 0
    summaries = [json.loads(line) for line in out.splitlines()]
    assert [s["policy"] for s in summaries] == ["paper", "coverage"]
    assert (tmp_path / "p" / "scene_exp1.png").read_bytes().startswith(PNG)
    assert len(list((tmp_path / "p").glob("*.png"))) == 5


def test_a_real_time_run_replays_to_its_summary_from_a_bag_directory(tmp_path, capsys):
    """fake://demo runs on the real clock: the recording is stamped with wall time, and
    what a real run's loop hands over arrives whole (nothing dropped)."""
    bag = tmp_path / "runbag"
    code, out, _ = run(capsys, "run", "exp2_one_table", "--port", "fake://demo",
                       "--duration", "3", "--json", "--record", bag)
    assert code == 0
    summary = json.loads(out)
    assert sorted(p.name for p in bag.iterdir()) == ["metadata.yaml", "runbag.mcap"]
    code, out, _ = run(capsys, "replay", bag, "--json")
    assert code == 0 and json.loads(out) == summary
    assert summary["clock"] == "real"
    _, decoded = independent_read(bag / "runbag.mcap")
    stamp = decoded["/joint_states"][0].header.stamp.sec
    assert abs(stamp - time.time()) < 3600


@pytest.mark.parametrize("argv", [
    ["simulate", "exp1", "--record", "{existing}"],
    ["simulate", "exp1", "--record", "{missing_dir}/x.mcap"],
    ["simulate", "exp1", "--policy", "paper,coverage", "--record", "{new}"],
    ["simulate", "exp1", "--policy", "paper,nosuch"],
    ["simulate", "exp1", "--speed", "2"],
    ["simulate", "exp1", "--view", "--speed", "0"],
    ["simulate", "exp1", "--plot", "{existing}"],
    ["run", "exp1", "--port", "fake://demo", "--record", "{existing}"],
    ["monitor", "--port", "fake://demo", "--record", "{existing}"],
    ["replay", "{existing}"],
    ["replay", "{new}"],
    ["view", "{existing}"],
])
def test_bad_input_exits_2_and_writes_nothing(argv, tmp_path, capsys):
    existing = tmp_path / "there.mcap"
    existing.write_bytes(b"not a recording")
    names = {"existing": existing, "missing_dir": tmp_path / "nope", "new": tmp_path / "n.mcap"}
    with pytest.raises(SystemExit) if "nosuch" in argv[-1] else _no_raise():
        code, _, err = run(capsys, *[a.format(**names) for a in argv])
        assert code == 2 and err
    assert existing.read_bytes() == b"not a recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["there.mcap"]


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_an_interrupted_simulation_keeps_a_whole_recording_without_an_end(tmp_path):
    from recording.reader import read_recording

    path = tmp_path / "long.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", "simulate",
                             "exp2_three_tables", "--duration", "3600", "--record", str(path)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, cwd=ROOT, env=ENV)
    try:
        deadline = time.monotonic() + 120
        while not (path.exists() and path.stat().st_size > 20_000):   # a few chunks in
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 130, err
    counts, _ = independent_read(path)        # closed: summary and footer written
    assert counts["/joint_states"] > 0 and counts["/neck/run_info"] == 1    # START only
    rec = read_recording(path)
    assert rec.info.complete and rec.start is not None and rec.end is None


def test_a_missing_extra_is_named(monkeypatch, tmp_path, capsys):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name in ("rerun", "rosbags") else real(name, *a))
    code, _, err = run(capsys, "simulate", "exp1", "--view")
    assert code == 2 and "[viz]" in err       # the extra to install is named
    code, _, err = run(capsys, "simulate", "exp1", "--record", tmp_path / "x.mcap")
    assert code == 2 and "[record]" in err


def test_a_native_viewer_without_a_display_is_refused(monkeypatch, tmp_path, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    code, _, err = run(capsys, "simulate", "exp1", "--view", "spawn", "--record",
                       tmp_path / "x.mcap")
    assert code == 2 and not (tmp_path / "x.mcap").exists()
    code, _, _ = run(capsys, "view", tmp_path / "x.mcap", "--mode", "spawn")
    assert code == 2


# -- neck monitor ------------------------------------------------------------------------

@pytest.fixture
def fake():
    from neck_driver.clock import SimClock
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus

    bus = FakeBus([EmulatedServo(1), EmulatedServo(2)], clock=SimClock())
    register_bus("rec-monitor", bus)
    yield "fake://rec-monitor", bus
    unregister_bus("rec-monitor")


def test_monitor_warns_about_a_joint_outside_its_limits(fake, capsys):
    url, bus = fake
    bus.servo(1).move_by_hand(int(2048 + 143 / 360 * 4096) - 2048)   # pan to ~ +143 deg
    code, out, _ = run(capsys, "monitor", "--port", url, "--once", "--json")
    assert code == 0
    st = json.loads(out)
    assert st["pan"]["outside_limits"] is True and st["tilt"]["outside_limits"] is False
    assert st["pan"]["position_deg"] > st["pan"]["limits"][1] * 57.29
    assert st["pan"]["torque"] is False and "goal" in st["pan"]


@pytest.mark.parametrize("signals", [(signal.SIGINT,), (signal.SIGTERM,),
                                     (signal.SIGINT,) * 3],     # an impatient user
                         ids=["ctrl-c", "sigterm", "ctrl-c-thrice"])
def test_monitor_records_until_ctrl_c_and_exits_130(tmp_path, signals):
    path = tmp_path / "mon.mcap"
    proc = subprocess.Popen([sys.executable, "-m", "neck_cli.main", "monitor", "--port",
                             "fake://demo", "--record", str(path)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, cwd=ROOT, env=ENV)
    try:
        assert proc.stdout is not None and b"pan" in proc.stdout.readline()
        time.sleep(0.5)
        for sig in signals:     # the later ones land while the recording is being closed
            proc.send_signal(sig)
            time.sleep(0.01)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signals[0], err
    counts, decoded = independent_read(path)       # whole: its summary and footer written
    assert counts["/joint_states"] == counts["/diagnostics"] >= 1
    status = decoded["/diagnostics"][0].status
    assert [s.name for s in status] == ["neck/pan", "neck/tilt"]
    out = subprocess.run([sys.executable, "-m", "neck_cli.main", "replay", str(path), "--json"],
                         capture_output=True, text=True, cwd=ROOT, env=ENV, timeout=60)
    summary = json.loads(out.stdout)
    assert summary["command"] == "monitor" and summary["samples"] == counts["/joint_states"]
    assert set(summary["joints"]) == {"pan", "tilt"}


def test_monitor_table_on_a_terminal_is_redrawn_in_place(fake):
    """The table's lines go back over the previous drawing (cursor up), so the screen holds
    one table; the state word names the joint that is outside."""
    import io

    from neck_cli.monitor import Screen, format_table, read_health
    from neck_driver.neck import Neck

    url, bus = fake
    bus.servo(2).move_by_hand(-1000)                      # tilt -88 deg, below -74.5
    with Neck.connect(url, apply=False, torque=False) as neck:
        health = read_health(neck, neck.state())
    assert [j.outside for j in health.joints] == [False, True]
    buf = io.StringIO()
    screen = Screen(buf)
    lines = format_table(health, "title")
    screen.draw(lines)
    screen.draw(lines)
    first, second = buf.getvalue().split("\x1b[" + str(len(lines)) + "F")
    assert first == second and first.count("\n") == len(lines)
