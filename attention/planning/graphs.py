"""Graph bounds the lower bound is built from: spanning trees, the Held-Karp 1-tree bound
on a Hamiltonian cycle, and independent sets of pairwise incompatible points.

Each returns a value no larger than the quantity it bounds (a tour is at least a spanning
tree; the 1-tree bound holds for any multipliers), which is what `bound.lower_bound`'s
proof needs of them.
"""

from __future__ import annotations

import numpy as np

from .setcover import SearchState

__all__ = ["greedy_independent", "max_independent_set", "mst_cost", "one_tree_bound"]


def mst_cost(W: np.ndarray) -> float:
    """Prim's minimum spanning tree weight of a symmetric matrix."""
    k = len(W)
    if k <= 1:
        return 0.0
    inside = np.zeros(k, dtype=bool)
    inside[0] = True
    best = W[0].astype(float).copy()
    total = 0.0
    for _ in range(k - 1):
        j = int(np.argmin(np.where(inside, np.inf, best)))
        total += best[j]
        inside[j] = True
        best = np.minimum(best, W[j])
    return float(total)


def _one_tree(W: np.ndarray) -> tuple[float, np.ndarray]:
    k = len(W)
    sub = W[1:, 1:]
    deg = np.zeros(k)
    inside = np.zeros(k - 1, dtype=bool)
    inside[0] = True
    best = sub[0].copy()
    parent = np.zeros(k - 1, dtype=int)
    total = 0.0
    for _ in range(k - 2):
        j = int(np.argmin(np.where(inside, np.inf, best)))
        total += best[j]
        deg[j + 1] += 1
        deg[parent[j] + 1] += 1
        inside[j] = True
        closer = sub[j] < best
        parent = np.where(closer, j, parent)
        best = np.minimum(best, sub[j])
    two = np.argsort(W[0, 1:])[:2] + 1
    total += W[0, two].sum()
    deg[0] = 2
    deg[two] += 1
    return float(total), deg


def one_tree_bound(W: np.ndarray, iterations: int = 60) -> float:
    """Held-Karp Lagrangian 1-tree lower bound on the shortest Hamiltonian cycle of a
    symmetric W (valid for any multipliers; subgradient steps improve it)."""
    k = len(W)
    if k <= 2:
        return float(2 * W[0, 1]) if k == 2 else 0.0
    pi = np.zeros(k)
    scale = float(np.mean(W)) or 1.0
    step = 0.1 * scale
    best = 0.0
    for _ in range(iterations):
        cost, deg = _one_tree(W + pi[:, None] + pi[None, :])
        best = max(best, cost - 2.0 * pi.sum())
        g = deg - 2.0
        if not g.any():
            break
        pi += step * g
        step *= 0.92
    return best


def max_independent_set(compat: np.ndarray, node_budget: int = 20000) -> tuple[list[int], bool]:
    """Maximum set of pairwise incompatible points (bitmask branch and bound)."""
    n = len(compat)
    adj = [sum(1 << int(j) for j in np.flatnonzero(compat[i]) if j != i) for i in range(n)]
    order = np.argsort(compat.sum(axis=1), kind="stable")
    best = greedy_independent(compat, order)
    state = SearchState(list(best))

    def search(cand: int, cur: list[int]) -> None:
        if not state.spend(node_budget):
            return
        if len(cur) + cand.bit_count() <= len(state.best):
            return
        if not cand:
            state.best = list(cur)
            return
        v = (cand & -cand).bit_length() - 1
        cur.append(v)
        search(cand & ~adj[v] & ~(1 << v), cur)
        cur.pop()
        if adj[v] & cand:               # excluding v only helps if it has a neighbour left
            search(cand & ~(1 << v), cur)

    search((1 << n) - 1, [])
    return sorted(state.best), not state.aborted


def greedy_independent(compat: np.ndarray, order) -> list[int]:
    free = np.ones(len(compat), dtype=bool)
    out = []
    for i in order:
        if free[i]:
            out.append(int(i))
            free &= ~compat[i]
    return sorted(out)
