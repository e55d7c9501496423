"""Whole-stack runs of scenario files through fake://, and the `neck simulate` command."""

from __future__ import annotations

import json

import pytest

from attention.policies import policy_names
from attention.server import ServerListener
from attention.trials.scenario import ScenarioPump
from attention.trials.scenario_file import bundled_scenarios, load_scenario, parse_scenario
from attention.trials.simulate import Simulation, dynamics_options, simulate
from neck_cli.main import build_parser, main

KEYS = {"policy", "duration_s", "points", "attended", "unattended_s", "unattended_observed_s",
        "epoch_times_s", "fovea_fraction", "rotation_rad", "unreachable", "wall_s"}


class Removals(ServerListener):
    def __init__(self):
        self.times = set()

    def on_points_removed(self, ids, t):
        self.times.add(t)


def test_exp1_end_to_end_through_the_emulated_bus():
    sc = load_scenario(bundled_scenarios()["exp1"])
    with Simulation(sc, "paper") as sim:
        assert sim.neck.bus is not None and sim.bus_name.startswith("attention-sim-")
        removals = Removals()
        sim.server.listeners.append(removals)
        before = len(sim.bus.goal_history)
        report = sim.run(35.0)
        goals = list(sim.bus.goal_history)[before:]
        live = set(sim.server.store.ids)
    # The neck was really driven over the wire, both servos, many times.
    assert {g.servo_id for g in goals} == {1, 2} and len(goals) > 30
    assert report.points == 20 and report.duration_s == 35.0
    assert live == {f"table.t1.{k}" for k in range(10)}           # t2 left at 30 s
    assert report.attended > 20 and report.epoch_times_s
    assert 0 < report.unattended_s["max"] <= 35.0
    assert 0.5 < report.fovea_fraction <= 1.0 and report.rotation_rad > 1.0
    assert report.unreachable == [] and report.watchdog == 0
    # The server woke up for the event: the table left at exactly 30 s.
    assert removals.times == {sim.t0 + 30.0}


def test_reporters_add_keys_to_the_summary():
    seen = {}

    def reporter(sim, report):
        seen["points"] = len(sim.server.store)
        return {"lower_bound_s": None, "n_live": len(sim.server.store)}

    s = simulate(bundled_scenarios()["exp2_one_table"], "paper", duration=2.0,
                 reporters=[reporter]).summary()
    assert s["lower_bound_s"] is None and s["n_live"] == 10 == seen["points"]


def test_summary_has_the_contract_keys_and_is_deterministic():
    path = bundled_scenarios()["exp2_one_table"]
    a = simulate(path, "round-robin", duration=8.0, seed=3).summary()
    b = simulate(path, "round-robin", duration=8.0, seed=3).summary()
    assert KEYS <= set(a)
    for k in ("unattended_s", "unattended_observed_s"):
        assert set(a[k]) == {"max", "mean", "median"}
    a.pop("wall_s"), b.pop("wall_s")
    assert a == b
    json.dumps(a)


def test_pump_moves_frames_at_their_velocity_until_the_next_change():
    sc = parse_scenario({
        "schema": 1, "duration": 10.0, "robot": "robot",
        "nodes": [{"id": "robot", "type": "robot"}, {"id": "ann", "type": "person"}],
        "edges": [{"source": "robot", "target": "ann", "xyz": [2.0, 0.0, 0.0]}],
        "events": [{"at": 1.0, "action": "set_transform", "source": "robot", "target": "ann",
                    "xyz": [2.0, 0.0, 0.0], "velocity": [0.0, 0.5, 0.0]},
                   {"at": 3.0, "action": "set_transform", "source": "robot", "target": "ann",
                    "xyz": [2.0, 1.5, 0.0]}]})
    g = sc.build_graph()
    pump = ScenarioPump(sc, g)
    y = []
    for t in (0.5, 1.0, 2.0, 2.5, 3.0, 4.0):
        pump(t)
        y.append(g.get_transform("robot", "ann").xyz[1])
    assert y == pytest.approx([0.0, 0.0, 0.5, 0.75, 1.5, 1.5])


def test_cli_json(capsys):
    path = str(bundled_scenarios()["exp2_one_table"])
    assert main(["simulate", path, "--policy", "scan", "--duration", "5", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert KEYS <= set(out) and out["policy"] == "scan" and out["duration_s"] == 5.0
    assert out["points"] == 10 and isinstance(out["epoch_times_s"], list)


def test_cli_head_runs_the_scene_on_that_head(capsys, tmp_path):
    from dataclasses import replace

    from neck_driver.fake import dynamics
    from neck_driver.presets import load_head, preset_path

    # The CLI names its model (ideal unless told); the direct call takes the suite's.
    model, load = dynamics.default()
    named = ["--dynamics", model] + (["--load", load] if model == "motor" else [])

    def cli(*argv):
        assert main(["simulate", "exp2_one_table", "--duration", "8", "--json", *named,
                     *argv]) == 0
        out = json.loads(capsys.readouterr().out)
        out.pop("wall_s")
        return out

    scenario = load_scenario(bundled_scenarios()["exp2_one_table"])
    direct = simulate(replace(scenario, head=load_head("tiago")), "paper", duration=8.0)
    tiago = cli("--head", "tiago")
    assert tiago["rotation_rad"] == direct.summary()["rotation_rad"]
    assert tiago["rotation_rad"] != cli()["rotation_rad"]          # not the scene's head
    assert cli("--head", str(preset_path("tiago")))["rotation_rad"] == tiago["rotation_rad"]
    bad = tmp_path / "head.toml"
    bad.write_text("[pan]\nid = 300\n")
    for spec in ("nosuch", str(bad)):
        assert main(["simulate", "exp2_one_table", "--head", spec]) == 2
    assert capsys.readouterr().out == ""


def test_cli_readable_summary_and_bundled_names(capsys):
    assert main(["simulate", "exp2_one_table", "--duration", "3"]) == 0
    out = capsys.readouterr().out
    assert "unattended" in out and "paper" in out


def test_cli_policy_choices_come_from_the_registry():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    sim = sub.choices["simulate"]
    (policy,) = [a for a in sim._actions if a.dest == "policy"]
    for name in policy_names():     # one policy, or several separated by commas
        assert name in policy.help
        assert parser.parse_args(["simulate", "x.toml", "--policy", name]).policy == [name]
    both = parser.parse_args(["simulate", "x.toml", "--policy", "paper,coverage"])
    assert both.policy == ["paper", "coverage"]
    with pytest.raises(SystemExit) as info:
        parser.parse_args(["simulate", "x.toml", "--policy", "nope"])
    assert info.value.code == 2


@pytest.mark.parametrize("text", [
    "schema = 1\nduration = 5.0\nrobot = \"robot\"\ncolour = 1\n",
    "schema = 1\nduration = 5.0\nrobot = \"robot\"\n[[nodes]]\nid = \"robot\"\ntype = \"robot\"\n"
    "[[events]]\nat = 2.0\naction = \"remove_node\"\nid = \"robot\"\n"
    "[[events]]\nat = 1.0\naction = \"add_node\"\nid = \"x\"\ntype = \"table\"\n",
    "not toml at all [",
])
def test_cli_bad_scenario_exits_2_and_runs_nothing(tmp_path, capsys, text):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    assert main(["simulate", str(p), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "bad scenario" in captured.err


def test_cli_bad_arguments_exit_2(capsys, tmp_path):
    assert main(["simulate", str(tmp_path / "missing.toml")]) == 2
    assert main(["simulate", "exp1", "--duration", "-3"]) == 2
    assert capsys.readouterr().out == ""


def test_a_failed_build_leaves_no_bus_behind(monkeypatch):
    import itertools
    import os

    import attention.trials.simulate as simulate_module
    from neck_driver.fake import get_bus

    monkeypatch.setattr(simulate_module, "_RUNS", itertools.count(990001))
    sc = load_scenario(bundled_scenarios()["exp2_one_table"])
    with pytest.raises(TypeError):
        Simulation(sc, "paper", no_such_option=1)
    with pytest.raises(KeyError):
        get_bus(f"attention-sim-{os.getpid()}-990001")


@pytest.mark.ideal_only("names its models itself")
def test_dynamics_options_put_both_joints_on_the_named_model():
    sc = load_scenario(bundled_scenarios()["exp2_one_table"])
    with Simulation(sc, "paper", servo_options=dynamics_options("motor", "camera")) as sim:
        servos = [sim.bus.servo(j.id) for j in (sim.config.pan, sim.config.tilt)]
        assert [s.dynamics_name for s in servos] == ["motor", "motor"]
        assert [s.dynamics.load.name for s in servos] == ["camera", "camera"]
    with pytest.raises(ValueError):
        dynamics_options("exact")
    with pytest.raises(ValueError):
        dynamics_options("motor", "anvil")


@pytest.mark.ideal_only("names its models itself")
def test_cli_dynamics_motor_changes_the_trial(capsys):
    runs = {}
    for argv in ([], ["--dynamics", "motor", "--load", "camera"]):
        assert main(["simulate", "exp2_one_table", "--duration", "8", "--json", *argv]) == 0
        out = json.loads(capsys.readouterr().out)
        runs[out.get("dynamics", "ideal")] = out
    assert "load" not in runs["ideal"] and runs["motor"]["load"] == "camera"
    # The motor model lags its profile and settles late: the same schedule turns the head
    # through a different path (not bit-for-bit the ideal one).
    assert runs["motor"]["rotation_rad"] != runs["ideal"]["rotation_rad"]
    assert runs["motor"]["attended"] > 0


def test_cli_load_needs_the_motor_model(capsys):
    assert main(["simulate", "exp2_one_table", "--duration", "3", "--load", "camera"]) == 2
    with pytest.raises(SystemExit) as info:
        main(["simulate", "exp2_one_table", "--dynamics", "nope"])
    assert info.value.code == 2
    assert capsys.readouterr().out == ""
