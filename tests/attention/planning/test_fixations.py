"""Fixations: minimum covers, exactly one assignment per point, reachability."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attention.planning import BoxFovea, as_limits, plan_fixations, probe_extents
from attention.planning.fixations import clique_candidates
from attention.planning.setcover import solve_set_cover

pytestmark = pytest.mark.ideal_only("builds no servo")

FOVEA = BoxFovea.from_camera(58, 45, 0.5)


def check_valid(fs, targets, fovea=FOVEA):
    members = np.concatenate(fs.members) if fs.members else np.zeros(0, int)
    assert len(members) == len(set(members.tolist()))          # each point once
    assert set(members.tolist()) | set(fs.unreachable.tolist()) == set(range(len(targets)))
    assert not set(members.tolist()) & set(fs.unreachable.tolist())
    held = fovea.covers_targets(fs.poses, targets)
    for f, mem in enumerate(fs.members):
        assert held[f, mem].all()


def brute_min_cover(sets, universe):
    full = (1 << universe) - 1
    for r in range(1, len(sets) + 1):
        for combo in itertools.combinations(sets, r):
            acc = 0
            for s in combo:
                acc |= s
            if acc == full:
                return r
    raise AssertionError


@settings(max_examples=60, deadline=None)
@given(st.lists(st.integers(1, 255), min_size=1, max_size=9))
def test_set_cover_is_exact(sets):
    universe = max(s.bit_length() for s in sets)
    full = (1 << universe) - 1
    acc = 0
    for s in sets:
        acc |= s
    sets = sets + [1 << b for b in range(universe) if not acc >> b & 1]
    res = solve_set_cover(sets, universe)
    cov = 0
    for i in res.chosen:
        cov |= sets[i]
    assert cov == full
    assert res.optimal and len(res.chosen) == brute_min_cover(sets, universe) == res.lower


def test_every_maximal_clique_is_a_candidate():
    rng = np.random.default_rng(2)
    for _ in range(20):
        n = 7
        lo = rng.uniform(0, 1, (n, 2))
        hi = lo + rng.uniform(0.1, 0.6, (n, 2))
        member, centres = clique_candidates(lo, hi)
        # brute force: subsets with a common point (Helly: pairwise overlap suffices)
        def common(sub, lo=lo, hi=hi):
            return np.all(lo[list(sub)].max(0) <= hi[list(sub)].min(0))
        cliques = [frozenset(s) for r in range(1, n + 1)
                   for s in itertools.combinations(range(n), r) if common(s)]
        maximal = {c for c in cliques if not any(c < d for d in cliques)}
        found = {frozenset(np.flatnonzero(row).tolist()) for row in member}
        assert found == maximal
        for row, c in zip(member, centres):
            assert np.all((c >= lo[row] - 1e-12) & (c <= hi[row] + 1e-12))


def cover_size_by_brute_force(targets, fovea):
    lo = targets - fovea.half_extents(targets)
    hi = targets + fovea.half_extents(targets)
    member, centres = clique_candidates(lo, hi)
    masks = [int(sum(1 << i for i in np.flatnonzero(r))) for r in member]
    return brute_min_cover(masks, len(targets))


def test_cover_is_minimum_on_small_scenes():
    rng = np.random.default_rng(4)
    for _ in range(15):
        n = int(rng.integers(2, 9))
        targets = np.column_stack([rng.uniform(-0.6, 0.6, n), rng.uniform(-0.5, 0.2, n)])
        fs = plan_fixations(targets, FOVEA.bind(targets), FOVEA.half_extents(targets))
        check_valid(fs, targets)
        assert fs.optimal
        assert len(fs.poses) == cover_size_by_brute_force(targets, FOVEA)


def test_points_that_fit_share_one_fixation_and_far_ones_do_not():
    targets = np.array([[0.0, 0.0], [0.1, 0.05], [-0.1, -0.05], [1.2, 0.0]])
    fs = plan_fixations(targets, FOVEA.bind(targets), FOVEA.half_extents(targets))
    check_valid(fs, targets)
    groups = sorted(sorted(m.tolist()) for m in fs.members)
    assert groups == [[0, 1, 2], [3]]


def test_pan_width_grows_with_one_over_cos_tilt():
    f = BoxFovea(0.2, 0.1)
    e = f.half_extents(np.array([[0.0, 0.0], [0.0, 1.0], [0.0, -1.4], [0.0, math.pi / 2]]))
    assert e[0, 0] == pytest.approx(0.2)
    assert e[1, 0] == pytest.approx(0.2 / math.cos(1.0))
    assert e[2, 0] == pytest.approx(0.2 / math.cos(1.4))
    assert e[3, 0] == pytest.approx(math.pi)                 # capped at the pole
    assert np.all(e[:, 1] == 0.1)
    # the same pan offset is held high up but not at the horizon
    targets = np.array([[0.0, 0.0], [0.0, 1.0]])
    held = f.covers_targets(np.array([[0.3, 0.0], [0.3, 1.0]]), targets)
    assert not held[0, 0] and held[1, 1]


def test_unreachable_points_are_reported_never_assigned():
    limits = as_limits(((-1.0, 1.0), (-0.5, 0.5)))
    targets = np.array([[0.0, 0.0],
                        [1.1, 0.0],      # outside, but a clamped pose still holds it
                        [2.0, 0.0],      # too far outside the pan limit
                        [0.0, -1.2]])    # too far below the tilt limit
    fs = plan_fixations(targets, FOVEA.bind(targets), FOVEA.half_extents(targets), limits)
    check_valid(fs, targets)
    assert fs.unreachable.tolist() == [2, 3]
    assert np.all(fs.poses >= limits.lo - 1e-12) and np.all(fs.poses <= limits.hi + 1e-12)
    same = plan_fixations(targets, FOVEA.bind(targets), FOVEA.half_extents(targets),
                          ((-1.0, 1.0), (-0.5, 0.5)))       # raw limits mean the same
    assert same.unreachable.tolist() == [2, 3] and np.allclose(same.poses, fs.poses)
    with pytest.raises(ValueError):
        as_limits(((1.0, -1.0), (0.0, 0.1)))


def test_a_stricter_black_box_covers_is_respected():
    # The caller's exact test may be smaller than the boxes: candidates are verified.
    targets = np.array([[0.0, 0.0], [0.4, 0.0], [0.2, 0.0]])
    strict = BoxFovea(0.15, 0.1)
    loose = BoxFovea(0.25, 0.1)
    fs = plan_fixations(targets, strict.bind(targets), loose.half_extents(targets))
    check_valid(fs, targets, strict)


def test_probe_extents_recovers_a_box_fovea():
    targets = np.array([[0.0, 0.0], [0.5, -0.8]])
    est = probe_extents(FOVEA.bind(targets), targets, margin=1.0)
    assert np.allclose(est, FOVEA.half_extents(targets), rtol=1e-3)
    assert np.all(probe_extents(FOVEA.bind(targets), targets) >= FOVEA.half_extents(targets))


def test_big_scene_is_valid_and_fast_enough():
    rng = np.random.default_rng(0)
    targets = np.column_stack([rng.uniform(-1.6, 1.6, 200), rng.uniform(-1.0, 0.3, 200)])
    fs = plan_fixations(targets, FOVEA.bind(targets), FOVEA.half_extents(targets),
                        node_budget=500)
    check_valid(fs, targets)
