"""A lower bound on the maximum unattended time that ANY schedule must let some point reach.

`lower_bound` needs only the points' target poses, conservative region extents, the
move-time metric and the dwell; it does not plan. The proof below is what makes the number
sound: change the code only with it.

Schedule model
--------------
The head alternates rest-to-rest moves and rests. A move from pose p to pose q takes at
least d(p, q), the move-time metric (`metric.ProfileMetric`; a metric, so a chain of moves
p -> ... -> q takes at least d(p, q) and at least one move's excess when p != q). A *dwell*
is a rest of length >= `dwell` at one pose, within the joint limits; a point is *credited*
by a dwell when the fovea at that pose holds it (static points: for the whole dwell). The
*gap* of a point is the time from the end of a dwell crediting it to the start of the next
dwell crediting it; the bound is on the largest gap in any schedule that credits every
point again and again (in particular every periodic schedule, such as the coverage tour,
whose largest gap is its cycle time minus one dwell). Points are static; with moving
points `lower_bound` returns None.

Regions. R_x = poses within the limits whose fovea holds x. The caller's extents give a box
B_x containing R_x (clipped to the limits); extents must never be smaller than the truth.
Two points are *incompatible* when their boxes are disjoint (then no pose holds both). For
incompatible x, y and any p in R_x, q in R_y, per axis |p_i - q_i| >= g_i(x, y), the gap
between the boxes' intervals, and since the axis times are nondecreasing,

    d(p, q) >= w(x, y) := profile_time(g_pan, g_tilt) + excess

(the per-move excess is paid because p != q, R_x and R_y being disjoint; `profile_time`
adds a joint's own excess only when its gap is > 0, and then that joint must move).

Set w(x, y) = 0 for compatible pairs.

Theorem. Let S be any set of pairwise incompatible points, H(S) a lower bound on the
shortest Hamiltonian CYCLE through S under w, P(S) one on the shortest Hamiltonian PATH,
and K a lower bound on the minimum number of poses whose fovea together hold every point.
Then every schedule has a gap of at least

    max( H(S) + (|S| - 1) dwell ,  P(S) + (K - 1) dwell ).

Proof. Fix a schedule; let T be the end of a dwell late enough that every point was
credited before T. For a set Q of points let e_u be the end of u's last crediting dwell
ending at or before T, and v the point of Q minimising e_u. No dwell straddles T, so v's
next crediting dwell starts at some s >= T, and v's gap s - e_v spans [e_v, T].
(a) Q = S. The points of S are pairwise incompatible, so no dwell credits two of them: the
|S| - 1 dwells ending at e_u (u in S, u != v) are distinct from v's and from each other,
end after e_v and so lie inside [e_v, T], and last `dwell` each. Moves and dwells do not
overlap in time. In [e_v, s] the head goes from a pose of R_v through a pose of each R_u, in
the order of e_u, back to a pose of R_v; each step between consecutive ones is a chain of
moves between poses of two incompatible regions, taking >= d(p, q) >= w by the triangle
inequality. The steps form a Hamiltonian cycle of S, so s - e_v >= H(S) + (|S| - 1) dwell.
(b) Q = all points. The dwells ending in [e_v, T] credit every point (e_u >= e_v for all
u), so their poses form a cover and there are at least K of them; all but v's own lie
inside [e_v, T], giving (K - 1) dwells. Every u in S is credited by one of these dwells
(possibly v's own), and between the dwells crediting consecutive members of S (in time
order) the head moves for at least w: a Hamiltonian path of S, so s - e_v >= P(S) +
(K - 1) dwell.  QED

Which numbers are used. H and P: exact Held-Karp DP (`tour.held_karp*`) for |S| <= 12,
else the Held-Karp 1-tree bound with subgradient steps (any multipliers give a valid bound
on the cycle) and the minimum spanning tree (a Hamiltonian path is a spanning tree). K: the
exact minimum cover of the BOXES (every pose holds a clique of boxes, so candidates at the
maximal cliques suffice, see `fixations.py`; boxes contain the regions, so this is <= the
true minimum), or, where the branch and bound runs out of nodes, its packing lower bound;
and never less than |S| for any S tried (one pose per member of S is needed). S: the best
of a few maximal independent sets of the compatibility graph (exact maximum for small
graphs, greedy by degree, greedy in random orders). Points whose box is empty inside the
limits are left out: no schedule credits them, and a bound for a subset of the points is
a bound for all of them (the largest gap over more points is no smaller).

Caveats. The bound is for the credited (dwell) notion of attention; a metric that also
counts a point passing through the fovea during a move, or credits the slow tail of a move
as "settled", can come out lower. It is only as sound as the extents: BoxFovea's are exact;
`fovea.probe_extents` estimates a black box's with a margin.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .fixations import _masks, clique_candidates, components
from .fovea import as_limits, boxes_overlap, pose_boxes
from .setcover import SearchState, solve_set_cover
from .tour import held_karp, held_karp_path

__all__ = ["LowerBound", "NOTE", "lower_bound", "one_tree_bound", "mst_cost", "region_times",
           "max_independent_set"]

#: What a reported bound is about (the summary's ``lower_bound.note``).
NOTE = ("lower bound on the largest gap of dwell-credited attention (any schedule, this "
        "head, fovea and dwell); the seen metric also counts points passing through the "
        "fovea during moves and can come out lower. Changing scenes: maximum over static "
        "phases")


@dataclass(frozen=True)
class LowerBound:
    """seconds: the bound. witness: the point indices S. argument: "cycle" (part (a)) or
    "cover" (part (b)) gave the value. cycle_s / path_s: H(S), P(S). cover_lb: K.
    exact: H and P were computed exactly for this S."""

    seconds: float
    witness: tuple[int, ...]
    argument: str
    cycle_s: float
    path_s: float
    cover_lb: int
    exact: bool


def region_times(lo: np.ndarray, hi: np.ndarray, metric) -> tuple[np.ndarray, np.ndarray]:
    """(w, compatible): lower-bounded move times between regions, and box overlap."""
    compat = boxes_overlap(lo, hi)
    gap = np.maximum(0.0, np.maximum(lo[None, :, :] - hi[:, None, :],
                                     lo[:, None, :] - hi[None, :, :]))
    w = np.asarray(metric.profile_time(gap[..., 0], gap[..., 1]), dtype=float)
    w = w + float(getattr(metric, "excess", 0.0))
    return np.where(compat, 0.0, w), compat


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
    adj = [int(sum(1 << j for j in np.flatnonzero(compat[i]) if j != i)) for i in range(n)]
    order = np.argsort(compat.sum(axis=1), kind="stable")
    best = _greedy_independent(compat, order)
    state = SearchState(list(best))

    def search(cand: int, cur: list[int]) -> None:
        state.nodes += 1
        if state.nodes > node_budget:
            state.aborted = True
        if state.aborted:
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


def _greedy_independent(compat: np.ndarray, order) -> list[int]:
    free = np.ones(len(compat), dtype=bool)
    out = []
    for i in order:
        if free[i]:
            out.append(int(i))
            free &= ~compat[i]
    return sorted(out)


def _cover_lower_bound(lo, hi, node_budget: int) -> int:
    total = 0
    for comp in components(boxes_overlap(lo, hi)):
        member, _ = clique_candidates(lo[comp], hi[comp])
        res = solve_set_cover(_masks(member), len(comp), node_budget=node_budget)
        total += res.lower
    return total


def lower_bound(targets, extents, metric, dwell: float, *, limits=None, velocities=None,
                idx: Sequence[int] | None = None, exact_limit: int = 12, tries: int = 8,
                seed: int = 0, node_budget: int = 4000) -> LowerBound | None:
    """Lower bound (seconds) on the largest gap of any schedule; None when points move.

    targets (n, 2) target poses; extents (n, 2) conservative half-extents of the regions;
    metric: a `ProfileMetric` (needs `profile_time` and `excess`); limits: anything
    `fovea.as_limits` takes; idx: restrict to these points (e.g. the reachable ones: a bound for a
    subset is a bound for the whole). Points whose box is empty in the limits are skipped."""
    if velocities is not None and np.any(np.asarray(velocities, dtype=float) != 0):
        return None
    limits = as_limits(limits)
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    sel = np.arange(len(targets)) if idx is None else np.asarray(idx, dtype=int)
    lo, hi, ok = pose_boxes(targets[sel], np.asarray(extents, dtype=float).reshape(-1, 2)[sel],
                            limits)
    keep = sel[ok]
    lo, hi = lo[ok], hi[ok]
    n = len(keep)
    if n <= 1:
        return LowerBound(0.0, tuple(int(i) for i in keep), "cycle", 0.0, 0.0, n, True)
    w, compat = region_times(lo, hi, metric)
    K = _cover_lower_bound(lo, hi, node_budget)
    candidates = {tuple(max_independent_set(compat, node_budget)[0])}
    candidates.add(tuple(_greedy_independent(compat, np.argsort(compat.sum(axis=1),
                                                                kind="stable"))))
    rng = np.random.default_rng(seed)
    for _ in range(tries):
        candidates.add(tuple(_greedy_independent(compat, rng.permutation(n))))
    # Any cover needs a pose per member of an independent set, so K >= |S| too.
    K = max(K, max(len(S) for S in candidates))
    best: LowerBound | None = None
    for S in sorted(candidates):
        Wsub = w[np.ix_(S, S)]
        exact = len(S) <= exact_limit
        if exact:
            cyc = held_karp(Wsub)[0]
            path = held_karp_path(Wsub)[0]
        else:
            cyc, path = one_tree_bound(Wsub), mst_cost(Wsub)
        a = cyc + (len(S) - 1) * dwell
        b = path + (K - 1) * dwell
        value, arg = (a, "cycle") if a >= b else (b, "cover")
        if best is None or value > best.seconds + 1e-12:
            best = LowerBound(float(value), tuple(int(keep[i]) for i in S), arg,
                              float(cyc), float(path), int(K), exact)
    return best
