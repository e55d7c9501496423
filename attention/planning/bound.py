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
any points x, y and any p in R_x, q in R_y, per axis |p_i - q_i| >= g_i(x, y), the gap
between the boxes' intervals (0 if they overlap), and since the axis times are
nondecreasing,

    d(p, q) >= w(x, y) := profile_time(g_pan, g_tilt) + excess   (x, y incompatible)

(the per-move excess is paid because p != q, R_x and R_y being disjoint; `profile_time`
adds a joint's own excess only when its gap is > 0, and then that joint must move).
Set w(x, y) = 0 for compatible pairs; d(p, q) >= w(x, y) holds for every pair.

Theorem. Let S be any set of pairwise incompatible points, H(S) a lower bound on the
shortest Hamiltonian CYCLE through S under w, K a lower bound on the minimum number of
poses whose fovea together hold every point, and Q any set of points, with

    C(Q) = min over points v of  min over orders u_1..u_m of Q of
           w(v, u_1) + w(u_1, u_2) + ... + w(u_m, v)

(the shortest closed walk under w that starts in v's region, visits the region of every
member of Q and comes back to v's region). Then every schedule has a gap of at least

    max( H(S) + (|S| - 1) dwell ,  C(Q) + (K - 1) dwell ).

Proof. Fix a schedule; let T be the end of a dwell late enough that every point was
credited before T. For each point u let e_u be the end of u's last crediting dwell ending
at or before T. For a set X of points let v be the member of X minimising e_u and s the
start of v's next crediting dwell: dwells do not overlap and none straddles T, so s >= T
and v has a gap s - e_v spanning [e_v, T]. Every dwell ending in (e_v, T] starts after e_v
(it cannot overlap v's dwell), so it lies inside that gap; moves and dwells do not overlap.
(a) X = S. The points of S are pairwise incompatible, so no dwell credits two of them: the
|S| - 1 dwells ending at e_u (u in S, u != v) are distinct and lie inside the gap, `dwell`
each. In the gap the head goes from a pose of R_v through a pose of each R_u (u in S), in
the order of e_u, back to a pose of R_v; each step is a chain of moves between poses of two
incompatible regions, taking >= w by the triangle inequality. The steps form a Hamiltonian
cycle of S, so the gap is at least H(S) + (|S| - 1) dwell.
(b) X = all points. The dwells ending in [e_v, T] credit every point (e_u >= e_v for all
u), so their poses form a cover and there are at least K of them; all but v's own lie
inside the gap: (K - 1) dwells. The head is at a pose of R_v at e_v and again at s; in
between it stands, for each u in Q, at the pose of the dwell ending at e_u, which is in R_u
(for e_u = e_v: v's own pose, where the walk starts). Taken in time order these poses form
a walk from R_v through every R_u (u in Q) back to R_v; consecutive poses p in R_a, q in R_b
are joined by moves taking >= d(p, q) >= w(a, b). So the moving time in the gap is at
least that walk's w-length, >= C(Q) (v is some point), and the K - 1 dwells come on
top.  QED

Which numbers are used. H: exact Held-Karp DP (`tour.held_karp`) for |S| <= 12, else the
Held-Karp 1-tree bound with subgradient steps (any multipliers give a valid bound on the
cycle). C(Q): exact, from the shortest Hamiltonian paths between every pair of members of
Q (`tour.all_pairs_paths`) and the least w(v, a) + path(a, b) + w(b, v) over v, for a few Q
of up to `WALK_LIMIT` points: the regions furthest out in each direction (the walk must
reach them all), grown by the region furthest (in w) from those chosen, and each set S
tried for (a). K: the exact minimum cover of the BOXES (every pose holds a clique of boxes,
so candidates at the maximal cliques suffice, see `fixations.py`; boxes contain the
regions, so this is <= the true minimum), or, where the branch and bound runs out of
nodes, its packing lower bound, or for a component of over `candidates.CLIQUE_LIMIT`
points the size of a set of pairwise incompatible ones; and never less than |S| for any S
tried (one pose per member of S is needed). S: the best of a few maximal independent sets
of the compatibility graph (exact maximum for small graphs, greedy by degree, greedy in
random orders). Points whose box is empty inside the limits are left out: no schedule
credits them, and a bound for a subset of the points is a bound for all of them (the
largest gap over more points is no smaller). That is also how a big scene degrades: over
`POINT_LIMIT` points the bound is that of a spread-out subset of that many (reported).

Caveats. The bound is for the credited (dwell) notion of attention; a metric that also
counts a point passing through the fovea during a move, or credits the slow tail of a move
as "settled", can come out lower. It is only as sound as the extents: BoxFovea's are exact;
`fovea.probe_extents` estimates a black box's with a margin.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .candidates import CLIQUE_LIMIT, components, maximal_rows, unique_rows
from .fixations import _masks, clique_candidates
from .fovea import as_limits, boxes_overlap, pose_boxes
from .graphs import greedy_independent, max_independent_set, one_tree_bound
from .setcover import solve_set_cover
from .tour import all_pairs_paths, held_karp

__all__ = ["LowerBound", "NOTE", "POINT_LIMIT", "WALK_LIMIT", "lower_bound", "region_times",
           "walk_bound"]

#: Most members of a walk set Q (exact all-pairs paths: 2^k k^3).
WALK_LIMIT = 10
#: Most points the bound is computed over; a bigger scene's is its spread subset's.
POINT_LIMIT = 400

#: What a reported bound is about (the summary's ``lower_bound.note``).
NOTE = ("lower bound on the largest gap of dwell-credited attention (any schedule, this "
        "head, fovea and dwell); the seen metric also counts points passing through the "
        "fovea during moves and can come out lower. Changing scenes: maximum over static "
        "phases")


@dataclass(frozen=True)
class LowerBound:
    """seconds: the bound. witness: the point indices S (part (a)) or Q (part (b)) of the
    value. argument: "cycle" (part (a)) or "cover" (part (b)) gave it. cycle_s: H(S) of
    the best S; path_s: C(Q) of the best Q (the walk). cover_lb: K. exact: H was computed
    exactly. points: how many points the bound was computed over (fewer than given: a big
    scene's spread subset, see POINT_LIMIT)."""

    seconds: float
    witness: tuple[int, ...]
    argument: str
    cycle_s: float
    path_s: float
    cover_lb: int
    exact: bool
    points: int = 0


def region_times(lo: np.ndarray, hi: np.ndarray, metric) -> tuple[np.ndarray, np.ndarray]:
    """(w, compatible): lower-bounded move times between regions, and box overlap."""
    compat = boxes_overlap(lo, hi)
    gap = np.maximum(0.0, np.maximum(lo[None, :, :] - hi[:, None, :],
                                     lo[:, None, :] - hi[None, :, :]))
    w = np.asarray(metric.profile_time(gap[..., 0], gap[..., 1]), dtype=float)
    w = w + float(getattr(metric, "excess", 0.0))
    return np.where(compat, 0.0, w), compat


def _cover_lower_bound(lo, hi, compat, node_budget: int) -> int:
    total = 0
    for comp in components(lo, hi):
        if len(comp) > CLIQUE_LIMIT:      # big: pairwise incompatible points each need one
            sub = compat[np.ix_(comp, comp)]
            total += len(greedy_independent(sub, np.argsort(sub.sum(axis=1), kind="stable")))
            continue
        member, _ = clique_candidates(lo[comp], hi[comp])
        res = solve_set_cover(_masks(member), len(comp), node_budget=node_budget)
        total += res.lower
    return total


def _gap_times(alo, ahi, blo, bhi, metric) -> np.ndarray:
    """(a, b) lower bounds on the move time between any pose of box a and any of box b."""
    gap = np.maximum(0.0, np.maximum(blo[None, :, :] - ahi[:, None, :],
                                     alo[:, None, :] - bhi[None, :, :]))
    t = np.asarray(metric.profile_time(gap[..., 0], gap[..., 1]), dtype=float)
    excess = float(getattr(metric, "excess", 0.0))
    return np.where(gap.max(axis=2) > 0, t + excess, 0.0)


#: Most assignments of the points compatible with several members of S that part (c) tries.
ASSIGNMENTS = 256


def shared_cycle_bound(witness: Sequence[int], lo: np.ndarray, hi: np.ndarray,
                       compat: np.ndarray, w: np.ndarray, metric, dwell: float,
                       group_box: Any = None) -> float:
    """Part (c) of the theorem for the independent set S (see the module docstring)."""
    S = np.asarray(witness, dtype=int)
    k = len(S)
    if k > 12:
        return 0.0
    cs = compat[:, S].copy()
    cs[S] = False
    options = [np.flatnonzero(row) for row in cs]
    # Y: the points compatible with one member of S, then those with several, as long as
    # their assignments stay few enough to try them all (the rest are left out).
    singles = [y for y in range(len(lo)) if len(options[y]) == 1]
    Y = list(singles)
    count = 1
    for y in sorted((y for y in range(len(lo)) if len(options[y]) > 1),
                    key=lambda y: len(options[y])):
        if count * len(options[y]) > ASSIGNMENTS:
            break
        count *= len(options[y])
        Y.append(y)
    # More points constrain case (i) more but give case (ii) more starts: try both sets.
    return max(_shared(S, Y, options, lo, hi, w, metric, dwell, group_box) for Y in
               ([singles, Y] if len(Y) > len(singles) else [Y]))


def _shared(S: np.ndarray, Y: list[int], options: list[np.ndarray], lo: np.ndarray,
            hi: np.ndarray, w: np.ndarray, metric, dwell: float, group_box: Any) -> float:
    k = len(S)
    # Case (ii): some y's last crediting dwell is not one of S's: |S| dwells in the gap.
    cyc = held_karp(w[np.ix_(S, S)])[0]
    starts = [cyc]
    for v in Y[:64]:
        idx = np.r_[[v], S]
        starts.append(walk_bound(w[np.ix_(idx, idx)], np.arange(1, k + 1)))
    if len(Y) > 64:          # starts not examined: the weakest walk (none)
        starts.append(0.0)
    case_two = k * dwell + min(starts)
    # Case (i): every y shares the last dwell of one member of S (one assignment of each
    # y to a compatible member): the cycle runs through the boxes shrunk by the groups
    # and closes into the box of the point whose gap it is.
    case_one = np.inf
    choice = [options[y] for y in Y]
    for assign in itertools.product(*choice):
        slo, shi = lo[S].copy(), hi[S].copy()
        groups: list[list[int]] = [[int(S[j])] for j in range(k)]
        for y, j in zip(Y, assign):
            slo[j] = np.maximum(slo[j], lo[y])
            shi[j] = np.minimum(shi[j], hi[y])
            groups[j].append(int(y))
        if group_box is not None:
            for j, members in enumerate(groups):
                if len(members) > 1:
                    glo, ghi = group_box(members)
                    slo[j], shi[j] = np.maximum(slo[j], glo), np.minimum(shi[j], ghi)
        if np.any(slo > shi + 1e-12):
            continue                      # no dwell credits that group: not this case
        W = _gap_times(slo, shi, slo, shi, metric)
        P = all_pairs_paths(W) if k > 1 else np.zeros((1, 1))
        close = np.full((k, k), np.inf)                   # [last b, first a]
        for a, members in enumerate(groups):
            close[:, a] = _gap_times(slo, shi, lo[members], hi[members], metric).min(axis=1)
        case_one = min(case_one, float((P + close.T).min()) + (k - 1) * dwell)
        if case_one <= case_two:
            break
    return min(case_one, case_two)


def walk_bound(w: np.ndarray, members: Sequence[int] | np.ndarray) -> float:
    """C(Q) of the theorem: the shortest closed walk under ``w`` from some point's region
    through every region of ``Q`` (``members``) and back (the least over the start)."""
    Q = np.asarray(members, dtype=int)
    if len(Q) == 0:
        return 0.0
    P = all_pairs_paths(w[np.ix_(Q, Q)])
    if len(Q) == 1:
        P = np.zeros((1, 1))
    out = w[:, Q][:, :, None] + P[None] + w[Q, :].T[:, None, :]     # (v, a, b)
    return float(out.min())


def _spread(w: np.ndarray, start: Sequence[int], size: int) -> list[int]:
    """``start`` grown to ``size`` points, each time by the point furthest (in w) from the
    ones chosen."""
    chosen = list(dict.fromkeys(int(i) for i in start))[:size]
    if not chosen:
        chosen = [0]
    far = w[chosen].min(axis=0)
    while len(chosen) < min(size, len(w)):
        j = int(np.argmax(far))
        if far[j] <= 0 and j in chosen:
            break
        chosen.append(j)
        far = np.minimum(far, w[j])
        far[chosen] = -1.0
    return chosen


def _subset(targets: np.ndarray, size: int) -> np.ndarray:
    """A spread-out subset of ``size`` rows (farthest-point order from the first)."""
    chosen = [0]
    far = np.abs(targets - targets[0]).max(axis=1)
    for _ in range(size - 1):
        j = int(np.argmax(far))
        chosen.append(j)
        far = np.minimum(far, np.abs(targets - targets[j]).max(axis=1))
    return np.sort(np.array(chosen, dtype=int))


def lower_bound(targets, extents, metric, dwell: float, *, limits=None, velocities=None,
                idx: Sequence[int] | None = None, exact_limit: int = 12, tries: int = 8,
                seed: int = 0, node_budget: int = 4000, held_sets: Any = None,
                group_box: Any = None) -> LowerBound | None:
    """Lower bound (seconds) on the largest gap of any schedule; None when points move.

    targets (n, 2) target poses; extents (n, 2) conservative half-extents of the regions;
    metric: a `ProfileMetric` (needs `profile_time` and `excess`); limits: anything
    `fovea.as_limits` takes; idx: restrict to these points (e.g. the reachable ones: a bound for a
    subset is a bound for the whole). Points whose box is empty in the limits are skipped;
    over POINT_LIMIT points the bound is a spread subset's.

    A finer model of the regions than boxes may come in two optional forms, both over the
    rows of ``targets`` and both required to be supersets of the truth: ``held_sets`` a
    bool matrix whose rows include, for every pose, a superset of the points it holds (K
    is then also their minimum cover), and ``group_box(rows) -> (lo, hi)`` a box containing
    every pose that holds all of those points (part (c) shrinks its boxes to it)."""
    if velocities is not None and np.any(np.asarray(velocities, dtype=float) != 0):
        return None
    limits = as_limits(limits)
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    sel = np.arange(len(targets)) if idx is None else np.asarray(idx, dtype=int)
    lo, hi, ok = pose_boxes(targets[sel], np.asarray(extents, dtype=float).reshape(-1, 2)[sel],
                            limits)
    keep = sel[ok]
    lo, hi = lo[ok], hi[ok]
    if len(keep) > POINT_LIMIT:
        rows = _subset(0.5 * (lo + hi), POINT_LIMIT)
        keep, lo, hi = keep[rows], lo[rows], hi[rows]
    n = len(keep)
    if n <= 1:
        return LowerBound(0.0, tuple(int(i) for i in keep), "cycle", 0.0, 0.0, n, True, n)
    w, compat = region_times(lo, hi, metric)
    K = _cover_lower_bound(lo, hi, compat, node_budget)
    if held_sets is not None:
        sets = np.asarray(held_sets, dtype=bool)[:, keep]
        sets = sets[sets.any(axis=1)]
        if sets.any(axis=0).all():
            sets = sets[unique_rows(sets)]
            sets = sets[maximal_rows(sets)]
            K = max(K, solve_set_cover(_masks(sets), n, node_budget=node_budget).lower)
    box_of = None
    if group_box is not None:
        def box_of(rows: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
            return group_box([int(keep[r]) for r in rows])
    candidates = {tuple(max_independent_set(compat, node_budget)[0])}
    candidates.add(tuple(greedy_independent(compat, np.argsort(compat.sum(axis=1),
                                                                kind="stable"))))
    rng = np.random.default_rng(seed)
    for _ in range(tries):
        candidates.add(tuple(greedy_independent(compat, rng.permutation(n))))
    # Any cover needs a pose per member of an independent set, so K >= |S| too.
    K = max(K, max(len(S) for S in candidates))
    best: LowerBound | None = None
    for S in sorted(candidates):
        Wsub = w[np.ix_(S, S)]
        exact = len(S) <= exact_limit
        cyc = held_karp(Wsub)[0] if exact else one_tree_bound(Wsub)
        value = cyc + (len(S) - 1) * dwell
        arg = "cycle"
        shared = shared_cycle_bound(S, lo, hi, compat, w, metric, dwell, box_of)
        if shared > value + 1e-12:
            value, arg = shared, "shared"
        if best is None or value > best.seconds + 1e-12:
            best = LowerBound(float(value), tuple(int(keep[i]) for i in S), arg,
                              float(cyc), 0.0, int(K), exact, n)
    assert best is not None
    # Part (b): walks that must reach the regions furthest out, and the sets of part (a).
    extremes = [int(np.argmin(hi[:, 0])), int(np.argmax(lo[:, 0])),
                int(np.argmin(hi[:, 1])), int(np.argmax(lo[:, 1]))]
    walks = [_spread(w, extremes, WALK_LIMIT)]
    walks += [_spread(w, S, WALK_LIMIT) for S in sorted(candidates)[:4]]
    walk, witness = 0.0, walks[0]
    for Q in walks:
        c = walk_bound(w, Q)
        if c > walk:
            walk, witness = c, Q
    value = walk + (K - 1) * dwell
    if value > best.seconds + 1e-12:
        best = LowerBound(float(value), tuple(int(keep[i]) for i in witness), "cover",
                          best.cycle_s, float(walk), int(K), best.exact, n)
    else:
        best = LowerBound(best.seconds, best.witness, best.argument, best.cycle_s, float(walk),
                          best.cover_lb, best.exact, n)
    return best
