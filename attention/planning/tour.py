"""Cyclic tours over a move-time matrix: exact for small sizes, local search beyond.

Tour cost, exact Held-Karp dynamic programming (cycle and open path, also used by the
lower bound), nearest neighbour, best-improvement 2-opt and Or-opt (segments of 1-3),
cheapest insertion and orientation control. A tour is an int array of node indices into
the (k, k) matrix, read cyclically. The rule: the head walks a tour always in the same
direction, so nothing here flips one needlessly - a 2-opt move reverses the SHORTER arc,
Or-opt never reverses the rest, ``orient_like`` agrees with a reference. 2-opt assumes a
symmetric matrix; for an asymmetric one only Or-opt is used.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["cycle_cost", "held_karp", "held_karp_path", "nearest_neighbour", "two_opt_move",
           "or_opt_move", "improve", "solve_tour", "cheapest_insertion", "orient_like",
           "direction_vote", "legs", "all_pairs_paths"]

_EPS = 1e-12


def cycle_cost(D: np.ndarray, order) -> float:
    t = np.asarray(order, dtype=int)
    if len(t) < 2:
        return 0.0
    return float(D[t, np.roll(t, -1)].sum())


def legs(D: np.ndarray, order) -> np.ndarray:
    """Leg i: from order[i] to order[i + 1] (cyclically)."""
    t = np.asarray(order, dtype=int)
    if len(t) < 2:
        return np.zeros(len(t))
    return D[t, np.roll(t, -1)]


@lru_cache(maxsize=32)
def _layers(k: int):
    """Masks over k bits grouped by popcount, with their free bits, for the DP."""
    full = 1 << k
    masks = np.arange(full, dtype=np.int64)
    pop = np.zeros(full, dtype=np.int64)
    for b in range(k):
        pop += (masks >> b) & 1
    return [masks[pop == s] for s in range(k + 1)]


def _dp(D: np.ndarray, cycle: bool) -> tuple[float, np.ndarray]:
    k = len(D)
    full = 1 << k
    bits = (1 << np.arange(k)).astype(np.int64)
    dp = np.full((full, k), np.inf)
    par = np.full((full, k), -1, dtype=np.int64)
    if cycle:
        dp[1, 0] = 0.0
    else:
        dp[bits, np.arange(k)] = 0.0
    layers = _layers(k)
    for s in range(1, k):
        m = layers[s]
        if cycle:
            m = m[(m & 1) == 1]
        tot = dp[m][:, :, None] + D[None, :, :]            # (|m|, from j, to c)
        j = tot.argmin(axis=1)
        val = np.take_along_axis(tot, j[:, None, :], axis=1)[:, 0, :]
        free = (m[:, None] & bits[None, :]) == 0
        rows, cols = np.nonzero(free & np.isfinite(val))
        nm = m[rows] | bits[cols]
        dp[nm, cols] = val[rows, cols]                        # each (nm, c) has one source
        par[nm, cols] = j[rows, cols]
    last = dp[full - 1] + (D[:, 0] if cycle else 0.0)
    end = int(np.argmin(last))
    cost = float(last[end])
    order = []
    mask, c = full - 1, end
    while c >= 0:
        order.append(c)
        pc = int(par[mask, c])
        mask ^= 1 << c
        c = pc
    return cost, np.array(order[::-1], dtype=int)


def held_karp(D: np.ndarray) -> tuple[float, np.ndarray]:
    """Exact minimum Hamiltonian cycle: (cost, order starting at node 0). O(2^k k^2)."""
    D = np.asarray(D, dtype=float)
    k = len(D)
    if k <= 1:
        return 0.0, np.arange(k)
    if k == 2:
        return float(D[0, 1] + D[1, 0]), np.arange(2)
    return _dp(D, cycle=True)


def held_karp_path(D: np.ndarray) -> tuple[float, np.ndarray]:
    """Exact minimum Hamiltonian path with free endpoints: (cost, order)."""
    D = np.asarray(D, dtype=float)
    if len(D) <= 1:
        return 0.0, np.arange(len(D))
    return _dp(D, cycle=False)


def nearest_neighbour(D: np.ndarray, start: int = 0) -> np.ndarray:
    k = len(D)
    order = [start]
    free = np.ones(k, dtype=bool)
    free[start] = False
    cur = start
    for _ in range(k - 1):
        row = np.where(free, D[cur], np.inf)
        cur = int(np.argmin(row))
        order.append(cur)
        free[cur] = False
    return np.array(order, dtype=int)


def _two_opt_mask(k: int) -> np.ndarray:
    m = np.triu(np.ones((k, k), dtype=bool), 2)
    m[0, k - 1] = False
    return m


def two_opt_move(D: np.ndarray, t: np.ndarray) -> np.ndarray | None:
    """The best improving 2-opt move applied to t, or None when t is 2-opt optimal."""
    k = len(t)
    if k < 4:
        return None
    b = np.roll(t, -1)
    dab = D[t, b]
    delta = D[t[:, None], t[None, :]] + D[b[:, None], b[None, :]] - dab[:, None] - dab[None, :]
    delta = np.where(_two_opt_mask(k), delta, np.inf)
    flat = int(np.argmin(delta))
    if not delta.flat[flat] < -_EPS:
        return None
    i, j = divmod(flat, k)
    inner = j - i
    if inner <= k - inner:
        out = t.copy()
        out[i + 1:j + 1] = t[i + 1:j + 1][::-1]
        return out
    # Same cycle with the other (shorter) arc reversed, so the long arc keeps its direction.
    return np.concatenate([t[i + 1:j + 1], np.concatenate([t[j + 1:], t[:i + 1]])[::-1]])


def or_opt_move(D: np.ndarray, t: np.ndarray, max_seg: int = 3,
                allow_reverse: bool = True) -> np.ndarray | None:
    """The best improving Or-opt move (a segment of 1..max_seg nodes moved elsewhere, possibly
    reversed) applied to t, or None."""
    k = len(t)
    best, best_move = -_EPS, None
    pos = np.arange(k)
    nxt = np.roll(t, -1)
    dedge = D[t, nxt]                                          # edge j: t[j] -> t[j+1]
    for L in range(1, max_seg + 1):
        if k < L + 3:
            break
        s0 = t
        sL = t[(pos + L - 1) % k]
        prev = t[(pos - 1) % k]
        after = t[(pos + L) % k]
        gain = D[prev, s0] + D[sL, after] - D[prev, after]     # (k,) removal saving per start
        fwd = D[t[None, :], s0[:, None]] + D[sL[:, None], nxt[None, :]] - dedge[None, :]
        cost = fwd
        rev = None
        if allow_reverse and L > 1:
            rev = D[t[None, :], sL[:, None]] + D[s0[:, None], nxt[None, :]] - dedge[None, :]
            cost = np.minimum(fwd, rev)
        offs = (pos[None, :] - pos[:, None]) % k
        bad = (offs < L) | (offs == k - 1)
        delta = np.where(bad, np.inf, cost - gain[:, None])
        flat = int(np.argmin(delta))
        if delta.flat[flat] < best:
            best = delta.flat[flat]
            i, j = divmod(flat, k)
            reverse = rev is not None and rev[i, j] < fwd[i, j]
            best_move = (i, L, j, reverse)
    if best_move is None:
        return None
    i, L, j, reverse = best_move
    seg_pos = (i + np.arange(L)) % k
    seg = t[seg_pos]
    if reverse:
        seg = seg[::-1]
    anchor = t[j]
    rest = np.delete(t, seg_pos)
    at = int(np.flatnonzero(rest == anchor)[0]) + 1
    return np.concatenate([rest[:at], seg, rest[at:]])


def improve(D: np.ndarray, order, max_moves: int = 10_000) -> np.ndarray:
    """Best-improvement local search with Or-opt and 2-opt until neither improves (or the move
    budget is spent). Never makes the tour worse."""
    t = np.asarray(order, dtype=int).copy()
    symmetric = np.allclose(D, D.T)
    for _ in range(max_moves):
        cur = cycle_cost(D, t)
        cands = [c for c in (or_opt_move(D, t, allow_reverse=symmetric),
                             two_opt_move(D, t) if symmetric else None) if c is not None]
        if not cands:
            break
        costs = [cycle_cost(D, c) for c in cands]
        b = int(np.argmin(costs))
        if not costs[b] < cur - _EPS:
            break
        t = cands[b]
    return t


def solve_tour(D: np.ndarray, *, exact_limit: int = 9, starts: int = 4) -> np.ndarray:
    """A short cyclic tour: exact (Held-Karp) up to `exact_limit` nodes, else the best of
    nearest neighbour from `starts` start nodes, each improved by Or-opt + 2-opt."""
    D = np.asarray(D, dtype=float)
    k = len(D)
    if k <= 3:
        return np.arange(k)
    if k <= exact_limit:
        return held_karp(D)[1]
    best, best_cost = None, np.inf
    for s in np.linspace(0, k - 1, min(starts, k)).astype(int):
        t = improve(D, nearest_neighbour(D, int(s)))
        c = cycle_cost(D, t)
        if c < best_cost - _EPS:
            best, best_cost = t, c
    assert best is not None          # one start at least, and a finite cost
    return best


def cheapest_insertion(D: np.ndarray, order, node: int) -> np.ndarray:
    """Insert `node` where it lengthens the cycle least (ties: earliest edge)."""
    t = np.asarray(order, dtype=int)
    if len(t) < 2:
        return np.append(t, node)
    nxt = np.roll(t, -1)
    extra = D[t, node] + D[node, nxt] - D[t, nxt]
    j = int(np.argmin(extra))
    return np.insert(t, j + 1, node)


def direction_vote(ranks, m: int) -> int:
    """Agreement of a cyclic sequence of reference positions (0..m-1) with the reference
    direction: each consecutive pair votes +1 if its shorter way round the reference goes
    forward, -1 if backward (ties and repeats abstain). Negative means "reversed"."""
    seq = list(ranks)
    vote = 0
    for a, b in zip(seq, seq[1:] + seq[:1]):
        d = (b - a) % m
        if d and 2 * d != m:
            vote += 1 if d < m - d else -1
    return vote


def orient_like(order, reference) -> np.ndarray:
    """`order` or its reverse, whichever agrees better with the cyclic direction of
    `reference` on their common nodes (see `direction_vote`)."""
    t = np.asarray(order, dtype=int)
    ref = np.asarray(reference, dtype=int)
    if len(t) < 3 or len(ref) < 3:
        return t
    rank = {int(x): i for i, x in enumerate(ref)}
    seq = [rank[int(x)] for x in t if int(x) in rank]
    if direction_vote(seq, len(ref)) < 0:
        return t[::-1].copy()
    return t


def all_pairs_paths(W: np.ndarray) -> np.ndarray:
    """(k, k): the shortest Hamiltonian path from node a to node b over all k nodes (exact
    dynamic programme, every start at once; inf on the diagonal for k > 1). O(2^k k^3)."""
    W = np.asarray(W, dtype=float)
    k = len(W)
    if k == 1:
        return np.zeros((1, 1))
    full = 1 << k
    bits = (1 << np.arange(k)).astype(np.int64)
    dp = np.full((k, full, k), np.inf)          # [start, visited, end]
    dp[np.arange(k), bits, np.arange(k)] = 0.0
    layers = _layers(k)
    for s in range(1, k):
        m = layers[s]
        cur = dp[:, m, :]                                    # (k, |m|, k end)
        tot = cur[:, :, :, None] + W[None, None, :, :]       # (start, |m|, from, to)
        val = tot.min(axis=2)                                # (start, |m|, to)
        free = (m[:, None] & bits[None, :]) == 0             # (|m|, to)
        rows, cols = np.nonzero(free)
        nm = m[rows] | bits[cols]
        dp[:, nm, cols] = np.minimum(dp[:, nm, cols], val[:, rows, cols])
    out = dp[:, full - 1, :]
    np.fill_diagonal(out, np.inf)
    return out
