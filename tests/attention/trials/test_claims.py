"""The paper's claims are computed from real runs: changing one thing that the claim
depends on (how an attend event is counted, the paper's rule 3) flips its ``holds``."""

from __future__ import annotations

import copy

import pytest

from attention.trials.claims import CODE_ROLES, compute_claims, phase_epochs
from attention.trials.experiments import run_grid, run_one

SCENE = "exp2_one_table"
TEXT = ("paper", "round-robin", "scan")
DURATION = 40.0


@pytest.fixture(scope="module")
def grid():
    return run_grid(scenes=(SCENE,), policies=TEXT, duration=DURATION)


def by_id(claims):
    return {c["id"]: c for c in claims}


def test_every_claim_has_the_contract_fields_with_their_types(grid):
    claims = compute_claims(grid)
    assert claims                                      # Table 1's claims: exp2 is there
    for c in claims:
        assert isinstance(c["id"], str) and c["id"]
        for key in ("text", "paper", "ours"):
            assert isinstance(c[key], str) and c[key]
        assert isinstance(c["holds"], bool)
    # Experiment 1 is not in the grid, nor the code's policies: their claims are left out.
    assert not any(c["id"].startswith("fig") for c in claims)
    assert compute_claims(grid, CODE_ROLES) == []


def test_counting_fovea_entries_as_attend_events_flips_round_robin_serves_more(grid):
    credits = by_id(compute_claims(grid))["table1_rr_more_points"]
    entries = by_id(compute_claims(grid, counting="entries"))["table1_rr_more_points"]
    runs = grid["scenes"][SCENE]["policies"]
    assert credits["values"][SCENE]["rr"]["attends"] == runs["round-robin"]["summary"]["attended"]
    assert entries["values"][SCENE]["rr"]["attends"] == runs["round-robin"]["counts"][
        "fovea_entries"]
    assert credits["holds"] is False and entries["holds"] is True


def test_rule_3_off_flips_the_paper_policy_has_the_shortest_max(grid):
    before = by_id(compute_claims(grid))["paper_best_max"]
    changed = copy.deepcopy(grid)
    runs = changed["scenes"][SCENE]["policies"]
    for policy in ("paper", "round-robin"):
        runs[policy] = run_one(SCENE, policy, DURATION, policy_options={"fovea_rule": False},
                               bound=False)
    after = by_id(compute_claims(changed))["paper_best_max"]
    assert before["holds"] is False and after["holds"] is True
    v = after["values"][SCENE]
    assert v["paper"]["max"] < min(v["rr"]["max"], v["scan"]["max"])


def test_a_claim_without_data_does_not_hold(grid):
    empty = copy.deepcopy(grid)
    for run in empty["scenes"][SCENE]["policies"].values():
        run["epochs"] = []
    empty["scenes"]["exp1"] = empty["scenes"].pop(SCENE)
    claims = by_id(compute_claims(empty))
    assert claims["fig7_one_table_about_5s"]["holds"] is False
    assert claims["fig8_paper_least_rotation"]["holds"] is False


def test_unknown_counting_is_a_value_error(grid):
    with pytest.raises(ValueError):
        compute_claims(grid, counting="glances")


def test_epochs_belong_to_the_phase_they_end_in_and_cut_ones_are_left_out():
    entry = {"phases": [{"start_s": 0.0, "end_s": 30.0, "points": 20},
                        {"start_s": 30.0, "end_s": 60.0, "points": 10},
                        {"start_s": 60.0, "end_s": 90.0, "points": 0}]}
    run = {"epochs": [{"end": 12.0, "time": 12.0}, {"end": 30.0, "time": 18.0},
                      {"end": 35.0, "time": 5.0}, {"end": 70.0, "time": 1.0}]}
    out = phase_epochs(entry, run)
    assert [e["end"] for e in out["two"]] == [12.0]
    assert [e["end"] for e in out["one"]] == [35.0]
