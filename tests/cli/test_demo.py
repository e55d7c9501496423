"""`neck demo`: the whole pipeline on short trials - the grid of runs (in two worker
processes), the Table-1-shaped printout, the paper's claims, the PNG figures and
results.json."""

from __future__ import annotations

import json
import multiprocessing

import pytest

from attention.trials.experiments import POLICIES, SCENES
from neck_cli.main import main

PNG = b"\x89PNG\r\n\x1a\n"


# matplotlib keeps the font files it has rendered with open in its font cache, by design,
# for the life of the process: not descriptors of ours to close.
@pytest.mark.leaks_allowed
def test_demo_writes_its_table_figures_and_json(tmp_path, capsys):
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--quick", "--jobs", "2"]) == 0
    assert multiprocessing.active_children() == []          # the pool is gone
    captured = capsys.readouterr()
    # Progress on stderr, one line per trial; the table on stdout.
    assert captured.err.count("simulated in") == len(SCENES) * len(POLICIES)
    table = captured.out
    assert "Table 1" in table and "max/bound" in table
    for name in SCENES + POLICIES:
        assert name in table
    figures = ["fig6_fovea_fraction.png", "fig7_epoch_time.png", "fig8_epoch_rotation.png",
               "table1_unattended.png", "scene_exp1.png", "scene_exp2_one_table.png",
               "scene_exp2_two_tables.png", "scene_exp2_three_tables.png"]
    for name in figures:
        data = (out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 20_000, name
    results = json.loads((out / "results.json").read_text())
    keys = {"schema", "duration_s", "dwell_s", "scenes", "table", "figures", "wall_s"}
    assert keys <= set(results)
    assert results["duration_s"] == 12.0 and sorted(results["figures"]) == sorted(figures)
    assert list(results["scenes"]) == list(SCENES)
    for _scene, entry in results["scenes"].items():
        assert list(entry["policies"]) == list(POLICIES)
        assert entry["lower_bound_s"] > 0 and entry["lower_bound"]["phases"]
        for policy, run in entry["policies"].items():
            s = run["summary"]
            assert s["policy"] == policy and s["lower_bound_s"] == entry["lower_bound_s"]
            assert {"max", "mean", "median"} <= set(s["unattended_s"])
            assert len(run["series"]["t"]) == len(run["series"]["fovea_fraction"]) > 10
        assert entry["policies"]["coverage"]["plan"]["fixations"]
    # The claims, computed on these runs, printed after the table and kept in the JSON.
    claims = results["claims"]
    assert claims and results["head"] == "scenes"
    for c in claims:
        assert {"id", "text", "paper", "ours", "holds"} <= set(c)
        assert isinstance(c["holds"], bool) and isinstance(c["ours"], str)
        assert table.index(c["id"]) > table.index("Table 1")
    assert {c["id"] for c in claims} >= {"fig7_one_table_about_5s", "table1_rr_more_points",
                                         "fig7_one_table_about_5s.code"}
    row = results["table"][0]
    assert {"scene", "policy", "seen_mean", "seen_median", "seen_max", "observed_mean",
            "observed_median", "observed_max", "attended", "lower_bound_s",
            "max_over_bound"} <= set(row)


@pytest.mark.parametrize("argv", [["--duration", "-3"], ["--jobs", "0"],
                                  ["--head", "nosuch"], ["--head", "/no/such/head.toml"]])
def test_demo_bad_values_exit_2_and_write_nothing(tmp_path, argv):
    assert main(["demo", "--out", str(tmp_path / "x")] + argv) == 2
    assert not (tmp_path / "x").exists()


@pytest.mark.parametrize("command", [["demo"], ["simulate", "exp1"]])
def test_there_is_no_seed_flag_a_deterministic_trial_would_ignore(tmp_path, command):
    with pytest.raises(SystemExit) as exc:
        main(command + ["--seed", "1"])
    assert exc.value.code == 2


@pytest.mark.parametrize("where", ["a file", "under a file"])
def test_demo_out_that_cannot_be_a_directory_exits_2_naming_the_flag_before_any_trial(
        tmp_path, capsys, monkeypatch, where):
    import attention.trials.experiments

    def no_trials(*a, **k):
        raise AssertionError("a trial ran before --out was checked")

    monkeypatch.setattr(attention.trials.experiments, "run_grid", no_trials)
    target = tmp_path / "results.txt"
    target.write_text("mine\n")
    out = target if where == "a file" else target / "demo"
    assert main(["demo", "--out", str(out), "--quick"]) == 2
    err = capsys.readouterr().err
    assert "--out" in err and "directory" in err and str(target) in err
    assert "trials" not in err                       # no progress: nothing started
    assert target.read_text() == "mine\n"


def test_demo_quick_and_duration_exclude_each_other(tmp_path):
    with pytest.raises(SystemExit) as info:
        main(["demo", "--out", str(tmp_path / "x"), "--quick", "--duration", "5"])
    assert info.value.code == 2


def test_matplotlib_is_a_dependency_of_a_plain_install():
    from pathlib import Path

    from neck_driver.files import parse_toml

    project = parse_toml((Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    assert any(d.startswith("matplotlib") for d in project["project"]["dependencies"])


@pytest.mark.leaks_allowed
def test_a_drawing_that_fails_loses_no_result(tmp_path, capsys, monkeypatch):
    import sys

    # As without matplotlib: importing it fails.
    monkeypatch.setitem(sys.modules, "matplotlib", None)
    monkeypatch.delitem(sys.modules, "attention.trials.figures", raising=False)
    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--quick", "--jobs", "2"]) == 1
    table = capsys.readouterr().out
    assert "Table 1" in table and "max/bound" in table
    results = json.loads((out / "results.json").read_text())
    assert len(results["table"]) == len(SCENES) * len(POLICIES)
    assert results["figures"] == [] and not list(out.glob("*.png"))


def test_the_grid_runs_on_the_model_it_is_given():
    from attention.trials.experiments import run_grid

    grids = {dyn: run_grid(("exp2_one_table",), ("paper",), duration=6.0, dynamics=dyn,
                           load="camera" if dyn == "motor" else None)
             for dyn in ("ideal", "motor")}
    assert grids["motor"]["dynamics"] == "motor" and grids["motor"]["load"] == "camera"
    assert grids["ideal"]["dynamics"] == "ideal" and grids["ideal"]["load"] is None
    runs = {dyn: g["scenes"]["exp2_one_table"]["policies"]["paper"]["summary"]
            for dyn, g in grids.items()}
    # The motor model lags and settles late: the head's path is not the ideal one.
    assert runs["motor"]["rotation_rad"] != runs["ideal"]["rotation_rad"]
    with pytest.raises(ValueError):
        run_grid(("exp2_one_table",), ("paper",), duration=1.0, dynamics="exact")


def test_demo_load_without_the_motor_model_exits_2_before_any_trial(tmp_path, capsys,
                                                                     monkeypatch):
    import attention.trials.experiments

    def no_trials(*a, **k):
        raise AssertionError("a trial ran before --load was checked")

    monkeypatch.setattr(attention.trials.experiments, "run_grid", no_trials)
    assert main(["demo", "--out", str(tmp_path / "x"), "--quick", "--load", "camera"]) == 2
    assert not (tmp_path / "x").exists()
    with pytest.raises(SystemExit) as info:
        main(["demo", "--out", str(tmp_path / "x"), "--quick", "--dynamics", "exact"])
    assert info.value.code == 2
