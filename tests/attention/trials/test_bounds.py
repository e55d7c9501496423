"""The scene lower bound through the real kinematics and camera: never above what an
exhaustive search of periodic schedules finds on tiny scenes, below the coverage plan,
per static phase for a changing scene, null for moving points, and in `neck simulate`."""

from __future__ import annotations

import itertools
import json
import sys

import numpy as np
import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the backport (a dependency there)
    import tomli as tomllib

from attention.kinematics import HeadModel
from attention.movetime import MoveTimeModel
from attention.planning import CoveragePlanner, ProfileMetric
from attention.policies.coverage import camera_covers, head_limits
from attention.trials.bounds import phase_bound, scene_lower_bound, scene_phases
from attention.trials.scenario_file import bundled_scenarios, load_scenario, parse_scenario
from neck_cli.main import main

DWELL = 1.0


def bundled_head():
    return load_scenario(bundled_scenarios()["exp2_one_table"]).head_config()


def max_gaps(seqs, D, held, dwell):
    """Largest gap (end of a crediting dwell to the start of the next, cyclically) of each
    periodic sequence of dwell poses (rows of `seqs`); inf if a point is never credited."""
    n_seq, m = seqs.shape
    move = D[seqs, np.roll(seqs, -1, axis=1)]
    start = np.zeros((n_seq, m))
    for i in range(1, m):
        start[:, i] = start[:, i - 1] + dwell + move[:, i - 1]
    period = start[:, -1] + dwell + move[:, -1]
    worst = np.zeros(n_seq)
    for x in range(held.shape[1]):
        att = held[seqs, x]
        gx = np.where(att.any(axis=1), 0.0, np.inf)
        for i in range(m):
            gap = np.full(n_seq, np.inf)
            for o in range(m, 0, -1):            # nearest next crediting dwell wins
                j = (i + o) % m
                g = start[:, j] + (period if i + o >= m else 0.0) - start[:, i] - dwell
                gap = np.where(att[:, j], g, gap)
            gx = np.where(att[:, i], np.maximum(gx, gap), gx)
        worst = np.maximum(worst, gx)
    return worst


def candidate_poses(head, xyz, targets, covers):
    """Each point's own pose, and from a fine grid over the targets' box, for every
    distinct set of points a pose holds, the poses holding it at the extreme pans and tilts
    (where moves to the neighbours are shortest)."""
    lo, hi = targets.min(axis=0) - 0.35, targets.max(axis=0) + 0.35
    grid = np.stack(np.meshgrid(np.linspace(lo[0], hi[0], 41), np.linspace(lo[1], hi[1], 41)),
                    -1).reshape(-1, 2)
    (plo, phi), (tlo, thi) = head_limits(head)
    inside = (grid[:, 0] >= plo) & (grid[:, 0] <= phi) & (grid[:, 1] >= tlo) & (grid[:, 1] <= thi)
    grid = grid[inside]
    held = covers(grid, np.arange(len(xyz)))
    useful = held.any(axis=1)
    grid, held = grid[useful], held[useful]
    _, label = np.unique(np.packbits(held, axis=1), axis=0, return_inverse=True)
    picks = []
    for g in np.unique(label):
        rows = np.flatnonzero(label == g)
        picks += [rows[np.argmin(grid[rows, 0])], rows[np.argmax(grid[rows, 0])],
                  rows[np.argmin(grid[rows, 1])], rows[np.argmax(grid[rows, 1])]]
    P = np.unique(np.vstack([targets, grid[sorted(set(picks))]]), axis=0)
    return P, covers(P, np.arange(len(xyz)))


def exhaustive_best(head, model, xyz):
    aim = head.aim(xyz)
    targets = np.column_stack([aim.pan, aim.tilt])
    covers = camera_covers(head, xyz)
    P, held = candidate_poses(head, xyz, targets, covers)
    D = ProfileMetric.from_model(model).matrix(P, P)
    best = np.inf
    c = len(P)
    for m in range(1, 5):
        if c ** m > 400_000:
            break
        seqs = np.array(list(itertools.product(range(c), repeat=m)), dtype=int).reshape(-1, m)
        keep = seqs[:, 0] == seqs.min(axis=1)
        if m > 1:
            keep &= np.all(seqs != np.roll(seqs, -1, axis=1), axis=1)
        best = min(best, float(max_gaps(seqs[keep], D, held, DWELL).min()))
    return best, targets, covers


@pytest.mark.parametrize("seed", range(8))
def test_bound_never_exceeds_an_exhaustive_schedule_search_through_the_camera(seed):
    config = bundled_head()
    head, model = HeadModel.from_config(config), MoveTimeModel.from_config(config)
    rng = np.random.default_rng(seed)
    n = 3 + seed % 2
    # A tiny scene in front of the head: distances 0.8-2.5 m, spread over the fovea's size.
    r = rng.uniform(0.8, 2.5, n)
    az = rng.uniform(-0.9, 0.9, n)
    xyz = np.column_stack([0.18 + r * np.cos(az), r * np.sin(az), rng.uniform(0.2, 1.6, n)])
    assert head.aim(xyz).reachable.all()
    best, targets, covers = exhaustive_best(head, model, xyz)
    bound = phase_bound(config, xyz, DWELL)
    assert bound["reachable"] == n
    assert 0.0 <= bound["bound_s"] <= best + 1e-9
    # ... and below the gap of the coverage planner's own tour under the same camera.
    planner = CoveragePlanner(ProfileMetric.from_model(model), DWELL, limits=head_limits(head))
    plan = planner.update([str(i) for i in range(n)], targets, covers=covers,
                          extents=np.full((n, 2), 0.6))
    assert bound["bound_s"] <= plan.max_gap_s + 1e-9


def test_bundled_scenes_bounds_and_exp1_phases():
    one = scene_lower_bound(load_scenario(bundled_scenarios()["exp2_one_table"]))
    two = scene_lower_bound(load_scenario(bundled_scenarios()["exp2_two_tables"]))
    three = scene_lower_bound(load_scenario(bundled_scenarios()["exp2_three_tables"]))
    assert 3.0 < one["lower_bound_s"] <= two["lower_bound_s"] <= three["lower_bound_s"] < 12.0
    exp1 = load_scenario(bundled_scenarios()["exp1"])
    phases = scene_phases(exp1)
    assert [(p.start_s, p.end_s, len(p.ids)) for p in phases] == [
        (0.0, 30.0, 20), (30.0, 60.0, 10), (60.0, 90.0, 20), (90.0, 120.0, 10)]
    b = scene_lower_bound(exp1)
    assert b["lower_bound"]["choice"] == "max over static phases"
    assert b["lower_bound_s"] == pytest.approx(two["lower_bound_s"])
    assert [p["points"] for p in b["lower_bound"]["phases"]] == [20, 10, 20, 10]
    # A shortened trial only counts the phases it reaches.
    assert len(scene_lower_bound(exp1, duration=45.0)["lower_bound"]["phases"]) == 2


def test_moving_scene_has_no_bound():
    with open(bundled_scenarios()["exp2_one_table"], "rb") as f:
        data = tomllib.load(f)
    data["events"] = [{"at": 5.0, "action": "set_transform", "source": "robot", "target": "t1",
                       "xyz": [1.0, 0.0, 0.0], "velocity": [0.1, 0.0, 0.0]}]
    out = scene_lower_bound(parse_scenario(data))
    assert out["lower_bound_s"] is None and "move" in out["lower_bound"]["choice"]


@pytest.mark.parametrize("policy", ["coverage", "paper"])
def test_neck_simulate_json_reports_the_bound(capsys, policy):
    assert main(["simulate", "exp2_two_tables", "--policy", policy, "--duration", "15",
                 "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["policy"] == policy
    assert isinstance(out["lower_bound_s"], float) and out["lower_bound_s"] > 0
    assert out["bound_ratio"] == pytest.approx(out["unattended_s"]["max"] / out["lower_bound_s"])
    assert "dwell" in out["lower_bound"]["note"]
