"""The reproduction's one-change-at-a-time runs: what each change does to the head and the
scene, and that a change that fixes a claim is found from the runs."""

from __future__ import annotations

import pytest

from attention.clients.table import TABLE_POINTS
from attention.trials.reproduction import (
    BASE,
    VARIANTS,
    Variant,
    fixes,
    run_reproduction,
    variant_head,
    variant_scenario,
)
from attention.trials.scenario_file import bundled_scenarios, load_scenario
from neck_driver.config import HeadConfig
from neck_driver.presets import load_head

BY_KEY = {v.key: v for v in VARIANTS}


def test_variant_keys_are_unique_and_their_policies_are_the_baselines():
    assert len(BY_KEY) == len(VARIANTS)
    for v in VARIANTS:
        assert set(v.policies) <= set(BASE.policies)


def test_a_head_change_touches_only_its_numbers_and_stays_a_valid_head():
    tiago = load_head("tiago")
    fast = variant_head(tiago, Variant("v", "head speed", "", velocity=100.0))
    assert isinstance(fast, HeadConfig)
    # Capped at what the servo model allows; the head file's own check accepts it.
    assert tiago.pan.max_velocity < fast.pan.max_velocity < 100.0
    assert fast.pan.max_acceleration == tiago.pan.max_acceleration
    wide = variant_head(tiago, BY_KEY["fovea=1"])
    assert wide.camera.fovea == 1.0 and wide.pan == tiago.pan


def test_a_scene_change_moves_the_tables_and_reorders_the_stored_points():
    scene = load_scenario(bundled_scenarios()["exp2_three_tables"])
    far = variant_scenario(scene, BY_KEY["tables=x2"])
    before = {e.target: e.xyz for e in scene.edges if e.is_transform}
    after = {e.target: e.xyz for e in far.edges if e.is_transform}
    for target, (x, y, z) in before.items():
        assert after[target] == pytest.approx((2 * x, 2 * y, z))
    turned = variant_scenario(scene, BY_KEY["tables=turned"])
    assert all(e.rpy[2] == pytest.approx(1.5708, abs=1e-4)
               for e in turned.edges if e.is_transform)
    rev = variant_scenario(scene, BY_KEY["order=reversed"])
    assert rev.client_points["table"] == [tuple(p) for p in TABLE_POINTS][::-1]
    assert variant_scenario(scene, BASE).client_points == scene.client_points


def test_fixes_names_the_change_that_makes_a_failing_claim_hold():
    counting = BY_KEY["count=entries"]
    rule3 = BY_KEY["rule3=off"]
    result = run_reproduction(("default",), (counting, rule3), scenes=("exp2_one_table",),
                              policies=("paper", "round-robin", "scan"), duration=40.0)
    entry = result["heads"]["default"]
    found = fixes(entry)
    assert "count=entries" in found["table1_rr_more_points"]["fixed_by"]
    assert "rule3=off" in found["paper_best_max"]["fixed_by"]
    base = {c["id"]: c["holds"] for c in entry["baseline"]["claims"]}
    assert base["table1_rr_more_points"] is False and base["paper_best_max"] is False
