"""A recorded trial with a moving person replays to the same summary: the dwells (what
the tracking error is measured over) and points coming back in reach are recorded too."""

from __future__ import annotations

import argparse
import math

import pytest

from attention.kinematics import HeadModel
from attention.policies import make_policy
from attention.trials.random_scenes import walking_scene
from attention.trials.simulate import simulate
from neck_cli.attention_cmds import end_data, start_data, summary_reporters
from neck_cli.capture import Capture
from recording.attention_feed import ScenarioWatch
from recording.reader import read_recording
from recording.records import Event
from recording.replay import replay


@pytest.mark.parametrize("policy", ["paper", "coverage"])
def test_a_pursuit_replays_to_the_runs_summary(tmp_path, policy):
    scenario = walking_scene((2.0, 1.0), (-1.0, 1.0), speed=1.0, duration=12.0)
    path = tmp_path / "walk.mcap"
    capture = Capture(argparse.Namespace(record=str(path), view=None), "simulate",
                      scenario.head_config(), simulated=True, now=0.0,
                      start=start_data(scenario, policy, 0, 1.0, 0.025, 0.05,
                                       scenario.duration))
    pol = make_policy(policy)
    result = simulate(scenario, pol, reporters=summary_reporters(),
                      listeners=[capture.attention_feed(
                          HeadModel.from_config(scenario.head_config()))],
                      hooks=[ScenarioWatch(scenario, capture.put)])
    summary = result.summary()
    assert capture.finish(result.t_end, end_data(result.t0, result.t_end, summary, pol),
                          wait_view=False) == 0
    assert summary["tracking_error_rad"] is not None     # the person was followed
    rec = read_recording(path)
    kinds = {e.kind for e in rec.of(Event)}
    assert {"dwell", "dwell_end"} <= kinds
    again = replay(rec).summary
    assert again.keys() == summary.keys()
    for key, value in summary.items():
        if isinstance(value, float) and math.isnan(value):
            assert math.isnan(again[key]), key
        else:
            assert again[key] == value, key
