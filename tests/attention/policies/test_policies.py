"""Policies on hand-made views: ordering, rule 3, the scan pattern, the registry."""

from __future__ import annotations

import numpy as np
import pytest

from attention.kinematics import HeadModel
from attention.movetime import MoveTimeModel
from attention.policies import (
    POLICIES,
    Context,
    Decision,
    HeadState,
    PointView,
    Policy,
    make_policy,
    policy_names,
    register,
)
from attention.policies.scan import scan_columns

pytestmark = pytest.mark.ideal_only("builds no servo")

HEAD = HeadModel()
CTX = Context(HEAD, MoveTimeModel(2.0, 8.0, 2.0, 8.0), dwell=1.0)


def view(pans, tilts=None, epochs=None, fovea=None, seq=None):
    n = len(pans)
    return PointView(
        ids=tuple(f"p.i.{k}" for k in range(n)),
        seq=np.arange(n) if seq is None else np.array(seq),
        epoch=np.zeros(n, int) if epochs is None else np.array(epochs),
        xyz=np.zeros((n, 3)),
        pan=np.array(pans, float),
        tilt=np.zeros(n) if tilts is None else np.array(tilts, float),
        in_fovea=np.zeros(n, bool) if fovea is None else np.array(fovea, bool),
    )


def test_registry_has_the_three_policies():
    assert {"paper", "round-robin", "scan"} <= set(policy_names())
    assert make_policy("paper").name == "paper"
    with pytest.raises(ValueError):
        make_policy("nope")


def test_a_new_policy_is_a_small_registered_class():
    @register
    class Still(Policy):
        name = "test-still"

        def select(self, v, s, c):
            return Decision()

    try:
        assert isinstance(make_policy("test-still"), Still)
        with pytest.raises(ValueError):
            @register
            class Other(Policy):
                name = "test-still"

                def select(self, v, s, c):
                    return Decision()
    finally:
        del POLICIES["test-still"]


def test_paper_takes_the_lowest_epoch_then_the_nearest_from_the_measured_pose():
    v = view([0.1, 0.5, -0.3, 0.45], epochs=[1, 0, 0, 0])
    d = make_policy("paper").select(v, HeadState(0.6, 0.0), CTX)
    assert d.targets == ("p.i.1",) and d.pan == 0.5 and d.credit_now == ()
    # From the other side the nearest of the epoch-0 points changes.
    d = make_policy("paper").select(v, HeadState(-0.5, 0.0), CTX)
    assert d.targets == ("p.i.2",)


def test_paper_angle_metric_and_time_metric_agree_on_simple_cases():
    v = view([0.1, 0.5, -0.3], tilts=[0.0, 0.4, 0.0])
    for metric in ("time", "angle"):
        d = make_policy("paper", metric=metric).select(v, HeadState(0.0, 0.0), CTX)
        assert d.targets == ("p.i.0",)


def test_rule_three_credits_fovea_points_of_the_current_round_only():
    # p0 and p3 are in the fovea; p3 is a round ahead and must not be credited.
    v = view([0.0, 0.5, 0.9, 0.01], epochs=[0, 0, 0, 1], fovea=[True, False, False, True])
    d = make_policy("paper").select(v, HeadState(0.0, 0.0), CTX)
    assert d.credit_now == ("p.i.0",) and d.targets == ("p.i.1",)
    # When the whole round is in the fovea the walk goes on into the next one.
    v = view([0.0, 0.01, 0.9], epochs=[0, 0, 1], fovea=[True, True, False])
    d = make_policy("paper").select(v, HeadState(0.0, 0.0), CTX)
    assert set(d.credit_now) == {"p.i.0", "p.i.1"} and d.targets == ("p.i.2",)


def test_everything_in_the_fovea_holds_still():
    v = view([0.0, 0.01], fovea=[True, True])
    d = make_policy("round-robin").select(v, HeadState(0.0, 0.0), CTX)
    assert not d.moves and set(d.credit_now) == {"p.i.0", "p.i.1"}


def test_round_robin_ignores_distance():
    v = view([1.0, 0.0, 0.5], seq=[5, 7, 6])
    d = make_policy("round-robin").select(v, HeadState(0.0, 0.0), CTX)
    assert d.targets == ("p.i.0",)                      # the oldest, though the farthest
    v = view([1.0, 0.0, 0.5], epochs=[1, 1, 0])
    assert make_policy("round-robin").select(v, HeadState(0.0, 0.0), CTX).targets == ("p.i.2",)


def test_scan_columns_step_by_half_the_field_of_view():
    step = HEAD.hfov / 2
    cols = scan_columns(-1.0, 1.0, step)
    assert cols[0] == -1.0 and cols[-1] == 1.0
    assert np.allclose(np.diff(cols)[:-1], step) and np.diff(cols)[-1] <= step + 1e-12
    assert scan_columns(0.3, 0.3, step).tolist() == [0.3]


def test_scan_is_a_boustrophedon_over_the_points_box():
    v = view([-0.5, 0.5, 0.0], tilts=[-0.4, 0.1, -0.2])
    p = make_policy("scan")
    stops = []
    state = HeadState(-0.6, -0.5)
    for _ in range(12):
        d = p.select(v, state, CTX)
        assert d.credit_fovea and not d.targets
        stops.append((round(d.pan, 6), round(d.tilt, 6)))
        state = HeadState(d.pan, d.tilt)
    cols = [round(c, 6) for c in scan_columns(-0.5, 0.5, HEAD.hfov / 2)]
    assert len(cols) == 3
    lo, hi = -0.4, 0.1
    expected = [(cols[0], lo), (cols[0], hi), (cols[1], hi), (cols[1], lo), (cols[2], lo),
                (cols[2], hi), (cols[1], hi), (cols[1], lo), (cols[0], lo), (cols[0], hi),
                (cols[1], hi), (cols[1], lo)]
    assert stops == expected
    # Consecutive stops change one joint only: pan steps never exceed half the FOV.
    for (a, b), (c, d_) in zip(stops, stops[1:]):
        assert (a == c) != (b == d_)
        assert abs(a - c) <= HEAD.hfov / 2 + 1e-9
