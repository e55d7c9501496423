"""Tours: exact DP equals brute force, local search is sound, direction is kept."""

import itertools

import numpy as np
import pytest

from attention.planning import ProfileMetric, cycle_cost, held_karp, held_karp_path, solve_tour
from attention.planning.tour import (
    cheapest_insertion,
    improve,
    nearest_neighbour,
    or_opt_move,
    orient_like,
    two_opt_move,
)

pytestmark = pytest.mark.ideal_only("builds no servo")

M = ProfileMetric(2.0, 8.0, 1.5, 6.0, excess=0.05)


def random_D(rng, k):
    P = np.column_stack([rng.uniform(-1.6, 1.6, k), rng.uniform(-1.0, 0.3, k)])
    return M.matrix(P, P)


def brute_cycle(D):
    k = len(D)
    return min(cycle_cost(D, (0,) + p) for p in itertools.permutations(range(1, k)))


def brute_path(D):
    k = len(D)
    return min(sum(D[p[i], p[i + 1]] for i in range(k - 1))
               for p in itertools.permutations(range(k)))


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5, 6, 7, 8])
def test_held_karp_equals_brute_force(k):
    rng = np.random.default_rng(k)
    for _ in range(3):
        D = random_D(rng, k)
        cost, order = held_karp(D)
        assert sorted(order.tolist()) == list(range(k))
        assert cost == pytest.approx(cycle_cost(D, order))
        assert cost == pytest.approx(brute_cycle(D) if k > 1 else 0.0)
        pcost, porder = held_karp_path(D)
        assert sorted(porder.tolist()) == list(range(k))
        assert pcost == pytest.approx(brute_path(D) if k > 1 else 0.0)


def test_held_karp_works_on_asymmetric_matrices():
    rng = np.random.default_rng(7)
    D = rng.uniform(0.1, 2.0, (6, 6))
    np.fill_diagonal(D, 0)
    assert held_karp(D)[0] == pytest.approx(brute_cycle(D))


def test_solve_tour_is_exact_up_to_the_limit_and_near_it_beyond():
    rng = np.random.default_rng(3)
    for k in (5, 8, 9):
        D = random_D(rng, k)
        assert cycle_cost(D, solve_tour(D)) == pytest.approx(brute_cycle(D))
    worse = []
    for _ in range(5):
        D = random_D(rng, 11)
        opt = held_karp(D)[0]
        heur = cycle_cost(D, solve_tour(D, exact_limit=0))
        assert heur >= opt - 1e-9
        worse.append(heur / opt)
    assert max(worse) < 1.15


def test_local_moves_never_worsen_and_keep_a_permutation():
    rng = np.random.default_rng(5)
    for _ in range(20):
        k = int(rng.integers(4, 25))
        D = random_D(rng, k)
        t = rng.permutation(k)
        for move in (two_opt_move, or_opt_move):
            out = move(D, t)
            if out is not None:
                assert sorted(out.tolist()) == list(range(k))
                assert cycle_cost(D, out) < cycle_cost(D, t)
        better = improve(D, t)
        assert sorted(better.tolist()) == list(range(k))
        assert cycle_cost(D, better) <= cycle_cost(D, t) + 1e-12
        assert two_opt_move(D, better) is None and or_opt_move(D, better) is None


def test_two_opt_reverses_the_shorter_arc():
    # A long tour with one crossing near the start: the fix must leave most nodes'
    # successors unchanged (same direction).
    k = 20
    ang = np.linspace(0, 2 * np.pi, k, endpoint=False)
    P = np.column_stack([np.cos(ang), np.sin(ang) * 0.5])
    D = M.matrix(P, P)
    t = np.arange(k)
    t[[3, 4]] = t[[4, 3]]
    out = improve(D, t)
    succ = {int(a): int(b) for a, b in zip(out, np.roll(out, -1))}
    forward = sum(succ[i] == (i + 1) % k for i in range(k))
    assert forward == k


def test_cheapest_insertion_and_orientation():
    rng = np.random.default_rng(9)
    D = random_D(rng, 10)
    t = solve_tour(D[:9, :9])
    ins = cheapest_insertion(D, t, 9)
    assert sorted(ins.tolist()) == list(range(10))
    best = min(cycle_cost(D, np.insert(t, j + 1, 9)) for j in range(len(t)))
    assert cycle_cost(D, ins) == pytest.approx(best)
    # orient_like flips a reversed tour back, and leaves an agreeing one alone
    ref = np.arange(10)
    flipped = orient_like(ref[::-1].copy(), ref)
    succ = {int(a): int(b) for a, b in zip(flipped, np.roll(flipped, -1))}
    assert all(succ[i] == (i + 1) % 10 for i in range(10))
    assert orient_like(np.roll(ref, 3), ref).tolist() == np.roll(ref, 3).tolist()


def test_nearest_neighbour_visits_everything():
    rng = np.random.default_rng(1)
    D = random_D(rng, 15)
    assert sorted(nearest_neighbour(D, 4).tolist()) == list(range(15))
