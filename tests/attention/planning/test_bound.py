"""The lower bound: never above what an exhaustive schedule search achieves, tight where it
should be, and consistent with the planner's own schedules."""

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attention.planning import (
    BoxFovea,
    CoveragePlanner,
    ProfileMetric,
    as_limits,
    held_karp,
    held_karp_path,
    lower_bound,
)
from attention.planning.fixations import clique_candidates
from attention.planning.fovea import pose_boxes
from attention.planning.graphs import max_independent_set, mst_cost, one_tree_bound

METRIC = ProfileMetric(2.0, 8.0, 2.0, 8.0)


# ---------------------------------------------------------------- exhaustive schedules
def candidate_poses(targets, fovea, limits):
    """Poses a good schedule might dwell at: each point's own (clamped) pose, and the centre
    and the four corners of every maximal clique's common box (the extreme poses that make
    moves short)."""
    lo, hi, ok = pose_boxes(targets, fovea.half_extents(targets), limits)
    member, centres = clique_candidates(lo[ok], hi[ok])
    poses = [centres]
    for row in member:
        qlo, qhi = lo[ok][row].max(0), hi[ok][row].min(0)
        poses.append(np.array([[qlo[0], qlo[1]], [qlo[0], qhi[1]],
                               [qhi[0], qlo[1]], [qhi[0], qhi[1]]]))
    own = targets if limits is None else np.clip(targets, limits.lo, limits.hi)
    poses.append(own)
    P = np.unique(np.round(np.vstack(poses), 12), axis=0)
    return P


def periodic_max_gap(seqs, D, held, dwell):
    """Largest gap (end of a crediting dwell to the start of the next) of each periodic
    sequence of dwell poses; inf if some point is never credited. seqs (N, m)."""
    N, m = seqs.shape
    mv = D[seqs, np.roll(seqs, -1, axis=1)]                  # move after dwell i
    start = np.zeros((N, m))
    for i in range(1, m):
        start[:, i] = start[:, i - 1] + dwell + mv[:, i - 1]
    period = start[:, -1] + dwell + mv[:, -1]
    worst = np.zeros(N)
    for x in range(held.shape[1]):
        att = held[seqs, x]                                   # (N, m)
        never = ~att.any(axis=1)
        gx = np.zeros(N)
        for i in range(m):
            # gap from dwell i to the next crediting dwell after it (cyclically)
            found = np.zeros(N, dtype=bool)
            gap = np.full(N, np.inf)
            for o in range(1, m + 1):
                j = (i + o) % m
                hit = att[:, j] & ~found
                wrap = period if (i + o) >= m else 0.0
                g = start[:, j] + wrap - start[:, i] - dwell
                gap = np.where(hit, g, gap)
                found |= att[:, j]
            gx = np.where(att[:, i], np.maximum(gx, gap), gx)
        gx[never] = np.inf
        worst = np.maximum(worst, gx)
    return worst


def exhaustive_best(targets, fovea, metric, dwell, limits=None, budget=250_000):
    P = candidate_poses(targets, fovea, limits)
    held = fovea.covers_targets(P, targets)
    D = metric.matrix(P, P)
    c = len(P)
    best = np.inf
    m = 1
    while m <= 6 and c ** m <= budget:
        seqs = np.array(list(itertools.product(range(c), repeat=m)), dtype=int).reshape(-1, m)
        keep = seqs[:, 0] == seqs.min(axis=1)                 # one rotation of each cycle
        if m > 1:
            keep &= np.all(seqs != np.roll(seqs, -1, axis=1), axis=1)
        seqs = seqs[keep]
        seqs = seqs[held[seqs].any(axis=1).all(axis=1)]       # every point credited
        if len(seqs):
            best = min(best, float(periodic_max_gap(seqs, D, held, dwell).min()))
        m += 1
    return best, m - 1


def test_periodic_gap_evaluator_by_hand():
    # two poses, point 0 at pose 0 only, point 1 at both; dwell 1, moves 0.5
    D = np.array([[0.0, 0.5], [0.5, 0.0]])
    held = np.array([[True, True], [False, True]])
    g = periodic_max_gap(np.array([[0, 1]]), D, held, 1.0)
    # point 0: credited once per period 3.0 -> gap 2.0; point 1: gaps 0.5 each
    assert g[0] == pytest.approx(2.0)
    g = periodic_max_gap(np.array([[0, 1, 1]]), D, held, 1.0)
    assert g[0] == pytest.approx(3.0)        # period 1 + 0.5 + 1 + 0 + 1 + 0.5 = 4, minus a dwell


@pytest.mark.parametrize("seed", range(14))
def test_bound_never_exceeds_exhaustive_search(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(3, 6))
    fovea = BoxFovea(float(rng.uniform(0.12, 0.3)), float(rng.uniform(0.1, 0.2)))
    targets = np.column_stack([rng.uniform(-0.7, 0.7, n), rng.uniform(-0.5, 0.3, n)])
    metric = ProfileMetric(2.0, 8.0, 1.5, 6.0, excess=[0.0, 0.08][seed % 2])
    dwell = [1.0, 0.15, 0.5][seed % 3]
    raw = ((-0.5, 0.5), (-0.4, 0.25)) if seed % 4 == 3 else None
    lb = lower_bound(targets, fovea.half_extents(targets), metric, dwell, limits=raw)
    best, depth = exhaustive_best(targets, fovea, metric, dwell, as_limits(raw))
    assert depth >= 3
    assert lb.seconds <= best + 1e-9, (lb, best)
    # and the planner's own schedule is a schedule too
    plan = CoveragePlanner(metric, dwell, fovea=fovea, limits=raw).update(
        [f"p{i}" for i in range(n)], targets)
    if not plan.unreachable:
        assert lb.seconds <= plan.max_gap_s + 1e-9


def test_bound_is_useful_not_just_sound():
    # On the same kind of scenes the bound should be a sizeable fraction of the optimum.
    ratios = []
    for seed in range(6):
        rng = np.random.default_rng(7 + seed)
        targets = np.column_stack([rng.uniform(-0.7, 0.7, 4), rng.uniform(-0.5, 0.3, 4)])
        fovea = BoxFovea(0.2, 0.15)
        lb = lower_bound(targets, fovea.half_extents(targets), METRIC, 1.0)
        best, _ = exhaustive_best(targets, fovea, METRIC, 1.0, budget=60_000)
        if best > 0:
            ratios.append(lb.seconds / best)
    assert min(ratios) > 0.5


def test_bound_is_tight_for_well_separated_points():
    rng = np.random.default_rng(11)
    tiny = BoxFovea(1e-7, 1e-7)
    for n in (2, 4, 6, 8):
        targets = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-1.0, 0.3, n)])
        D = METRIC.matrix(targets, targets)
        tour = held_karp(D)[0]
        lb = lower_bound(targets, tiny.half_extents(targets), METRIC, 1.0)
        assert lb.seconds == pytest.approx(tour + (n - 1) * 1.0, abs=1e-5)
        assert lb.argument == "cycle" and len(lb.witness) == n
        plan = CoveragePlanner(METRIC, 1.0, fovea=tiny).update(
            [f"p{i}" for i in range(n)], targets)
        assert plan.max_gap_s == pytest.approx(lb.seconds, abs=1e-5)


def test_trivial_and_moving_cases():
    f = BoxFovea(0.2, 0.15)
    one = np.array([[0.1, 0.0]])
    assert lower_bound(one, f.half_extents(one), METRIC, 1.0).seconds == 0.0
    close = np.array([[0.0, 0.0], [0.05, 0.02], [-0.05, 0.0]])
    assert lower_bound(close, f.half_extents(close), METRIC, 1.0).seconds == 0.0
    assert lower_bound(close, f.half_extents(close), METRIC, 1.0,
                       velocities=np.array([[0, 0], [0.1, 0], [0, 0]])) is None
    assert lower_bound(close, f.half_extents(close), METRIC, 1.0,
                       velocities=np.zeros((3, 2))) is not None
    empty = np.zeros((0, 2))
    assert lower_bound(empty, empty, METRIC, 1.0).seconds == 0.0


def test_joint_limits_tighten_regions():
    # Two points whose boxes overlap only beyond the pan limit are incompatible inside it.
    f = BoxFovea(0.3, 0.2)
    targets = np.array([[0.9, 0.3], [0.9, -0.05]])
    free = lower_bound(targets, f.half_extents(targets), METRIC, 1.0)
    assert free.seconds == 0.0
    lim = as_limits(((-1.0, 1.0), (-0.5, 0.1)))
    # tilt limit 0.1: point 0's box is [0.1, 0.5] -> [0.1, 0.1]; point 1's [-0.25, 0.15]
    still = lower_bound(targets, f.half_extents(targets), METRIC, 1.0, limits=lim)
    assert still.seconds == 0.0
    lim = ((-1.0, 1.0), (-0.5, 0.5))                 # the raw form works as well
    far = np.array([[0.9, 0.45], [0.9, -0.0]])
    lb = lower_bound(far, f.half_extents(far), METRIC, 1.0, limits=lim)
    assert lb.seconds > 1.0


def test_relaxations_are_below_the_exact_values():
    rng = np.random.default_rng(3)
    for _ in range(10):
        k = int(rng.integers(3, 10))
        P = rng.uniform(-1, 1, (k, 2))
        W = METRIC.matrix(P, P)
        assert one_tree_bound(W) <= held_karp(W)[0] + 1e-9
        assert mst_cost(W) <= held_karp_path(W)[0] + 1e-9
    compat = np.eye(6, dtype=bool)
    compat[0, 1] = compat[1, 0] = True
    assert len(max_independent_set(compat)[0]) == 5


@settings(max_examples=25, deadline=None)
@given(st.integers(2, 30), st.integers(0, 10_000), st.sampled_from([0.2, 1.0]))
def test_bound_below_the_planners_schedule(n, seed, dwell):
    rng = np.random.default_rng(seed)
    targets = np.column_stack([rng.uniform(-1.6, 1.6, n), rng.uniform(-1.0, 0.3, n)])
    fovea = BoxFovea.from_camera(58, 45, 0.5)
    lb = lower_bound(targets, fovea.half_extents(targets), METRIC, dwell, tries=3)
    plan = CoveragePlanner(METRIC, dwell, fovea=fovea).update(
        [f"p{i}" for i in range(n)], targets)
    assert 0.0 <= lb.seconds <= plan.max_gap_s + 1e-9
