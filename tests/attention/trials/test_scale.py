"""What a scene may ask for, and how planning and the bound degrade on big scenes instead of
exploding (issue 18, item 6): capped point lists and point counts in scenario files, a
greedy cover and a subset bound beyond their limits, reported as such."""

from __future__ import annotations

import copy
import tracemalloc
from typing import Any

import numpy as np
import pytest

from attention.kinematics import HeadModel
from attention.planning import ProfileMetric, lower_bound, plan_fixations
from attention.planning.bound import POINT_LIMIT
from attention.planning.candidates import CLIQUE_LIMIT
from attention.planning.graphs import max_independent_set
from attention.trials.random_scenes import random_scene
from attention.trials.scenario_file import (
    MAX_CLIENT_POINTS,
    MAX_SCENE_POINTS,
    ScenarioError,
    parse_scenario,
)
from attention.trials.simulate import simulate

BASE: dict[str, Any] = {
    "schema": 1, "duration": 10.0, "robot": "robot",
    "nodes": [{"id": "robot", "type": "robot"}],
    "edges": [],
}


def tables(n: int, data: dict[str, Any] | None = None) -> dict[str, Any]:
    d: dict[str, Any] = copy.deepcopy(data or BASE)
    for k in range(n):
        d["nodes"].append({"id": f"t{k}", "type": "table"})
        d["edges"] += [{"source": "robot", "target": f"t{k}", "xyz": [2.0, 0.01 * k, 0.0]},
                       {"source": "robot", "target": f"t{k}", "content": "want_see"}]
    return d


def test_a_client_point_list_over_the_cap_is_refused_naming_it():
    d = tables(1)
    d["clients"] = {"table": {"points": [[0.0, 0.0, 1.0]] * (MAX_CLIENT_POINTS + 1)}}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d)
    assert info.value.key == "clients.table.points"
    d["clients"]["table"]["points"] = [[0.0, 0.0, 1.0]] * MAX_CLIENT_POINTS
    parse_scenario(d)


def test_a_scene_asking_for_too_many_points_at_once_is_refused_at_that_entry():
    n = MAX_SCENE_POINTS // 10                 # ten points a table: exactly at the cap
    parse_scenario(tables(n))
    d = tables(n + 1)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d)
    assert info.value.key == f"edges[{2 * n + 1}]"      # the want_see that tips it over
    # Points that come and go count at each moment, not in total.
    d = tables(n)
    d["nodes"].append({"id": "extra", "type": "table"})
    d["edges"].append({"source": "robot", "target": "extra", "xyz": [3.0, 0.0, 0.0]})
    d["events"] = [
        {"at": 1.0, "action": "remove_edge", "source": "robot", "target": "t0",
         "content": "want_see"},
        {"at": 2.0, "action": "add_edge", "source": "robot", "target": "extra",
         "content": "want_see"},
        {"at": 3.0, "action": "add_edge", "source": "robot", "target": "t0",
         "content": "want_see"}]
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d)
    assert info.value.key == "events[2]"


def test_max_independent_set_is_independent_beyond_63_points():
    rng = np.random.default_rng(0)
    lo = rng.uniform(0, 5, (150, 2))
    hi = lo + 0.5
    from attention.planning.fovea import boxes_overlap

    compat = boxes_overlap(lo, hi)
    S, _ = max_independent_set(compat, node_budget=2000)
    assert len(S) > 1 and not compat[np.ix_(S, S)][~np.eye(len(S), dtype=bool)].any()


def test_a_big_component_gets_a_greedy_cover_reported_not_exact():
    rng = np.random.default_rng(1)
    n = 4 * CLIQUE_LIMIT
    targets = np.column_stack([rng.uniform(-0.5, 0.5, n), rng.uniform(-0.4, 0.0, n)])
    from attention.planning import BoxFovea

    fovea = BoxFovea(0.27, 0.2)
    fs = plan_fixations(targets, fovea.bind(targets), fovea.half_extents(targets))
    assert not fs.optimal
    members = np.concatenate(fs.members)
    assert sorted(members.tolist()) == list(range(n))
    held = fovea.covers_targets(fs.poses, targets)
    for f, mem in enumerate(fs.members):
        assert held[f, mem].all()


def test_the_bound_of_a_big_scene_is_a_subsets_and_says_so():
    rng = np.random.default_rng(2)
    n = POINT_LIMIT + 200
    targets = np.column_stack([rng.uniform(-1.8, 1.8, n), rng.uniform(-1.2, 0.5, n)])
    metric = ProfileMetric(2.0, 8.0, 2.0, 8.0)
    tracemalloc.start()
    lb = lower_bound(targets, np.full((n, 2), 0.25), metric, 1.0)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert lb is not None and lb.points == POINT_LIMIT and lb.seconds > 0
    assert peak < 200e6


def test_a_thousand_point_scene_plans_in_bounded_memory_and_runs():
    scene = random_scene(1, tables=100, duration=3.0)
    head = HeadModel.from_config(scene.head_config())
    from attention.sight import sight
    from attention.trials.bounds import scene_phases

    xyz = scene_phases(scene)[0].xyz
    s = sight(head, xyz)
    rows = np.flatnonzero(s.reachable)
    covers = head.covers(xyz[rows], head.fovea_margin)
    targets = np.column_stack([s.centre_pan[rows], s.centre_tilt[rows]])
    from attention.planning import probe_extents

    tracemalloc.start()
    fs = plan_fixations(targets, covers, probe_extents(covers, targets), head.aim_limits)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert len(fs.unreachable) == 0 and sum(len(m) for m in fs.members) == len(rows)
    assert peak < 300e6
    summary = simulate(scene, "coverage", duration=3.0,
                       reporters=scene.summary_reporters()).summary()
    assert summary["points"] == 1000 and summary["attended"] > 0
    phase = summary["lower_bound"]["phases"][0]
    assert phase.get("subset") == POINT_LIMIT and phase["reachable"] > POINT_LIMIT
