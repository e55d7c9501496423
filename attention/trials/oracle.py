"""The best schedule an exhaustive search finds for a small static scene: the test oracle.

:func:`oracle` searches every cover of the scene's points by sets a head pose holds - up
to the minimum cover size + 1 - with poses from a fine grid, finds each cover's exact
shortest cyclic tour, and scores the best few schedules by the simulator (the whole stack,
as :func:`attention.trials.simulate.simulate` runs any policy), returning the lowest
max unattended (seen) time. It is how the tests and ``tools/bench_attention.py`` know how
far the coverage policy is from the best a periodic dwelling schedule can do.

The search, and where it stops being exhaustive:

- Poses: a grid of ``step`` rad over the aim limits, tested with the planner's fovea (the
  head's one test, shrunk by one encoder step). The distinct sets the grid poses hold are
  reduced to the maximal ones; a cover uses maximal sets only.
- Each set may be looked at from several of its grid poses: the most central one and the
  extreme ones in eight directions (where the moves to the neighbours are shortest).
- Each cover's tour is the exact shortest cycle over the choice of one pose per set
  (a Held-Karp dynamic programme over (set, pose) states), legs by the move-time metric.
- Covers are ranked by their cycle (legs plus a dwell per fixation, the schedule's
  largest credited gap plus one dwell); the best ``simulate`` of them, in both
  directions, are run and the lowest simulated max is the oracle's answer.

It is exponential (covers, 2^k subsets): small scenes only (a few tables).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..kinematics import HeadModel
from ..movetime import MoveTimeModel
from ..planning import ProfileMetric, probe_extents
from ..planning.candidates import held_matrix, maximal_rows, unique_rows
from ..planning.fixations import _masks
from ..planning.graphs import mst_cost
from ..planning.setcover import enumerate_covers, solve_set_cover
from ..policies import Context, Decision, HeadState, PointView, Policy
from ..sight import sight

__all__ = ["OracleResult", "Schedule", "TourPolicy", "oracle", "search_schedules"]

#: Most covers whose exact tour is computed (the best by a lower bound first).
COVER_LIMIT = 4000


@dataclass(frozen=True)
class Schedule:
    """A periodic schedule: fixation poses in tour order, the point ids each credits, and
    its model cycle time (legs plus a dwell per fixation)."""

    poses: tuple[tuple[float, float], ...]
    members: tuple[tuple[str, ...], ...]
    cycle_s: float


@dataclass(frozen=True)
class OracleResult:
    """best_s: the lowest simulated max unattended (seen) time of the points in reach
    (``Report.in_reach_max_s``); schedule: the schedule that
    got it; cover_size: the minimum cover size; covers: covers searched; ranked: the
    schedules by cycle time (the best first); simulated: (cycle_s, max seen) of each run."""

    best_s: float
    schedule: Schedule
    cover_size: int
    covers: int
    ranked: tuple[Schedule, ...]
    simulated: tuple[tuple[float, float], ...]


class TourPolicy(Policy):
    """Walks a fixed cyclic tour from the fixation nearest the head, dwelling at each and
    crediting its points (and, as the coverage policy does, every point seen meanwhile)."""

    name = "oracle-tour"

    def __init__(self, schedule: Schedule, reverse: bool = False):
        poses, members = list(schedule.poses), list(schedule.members)
        if reverse:
            poses, members = poses[::-1], members[::-1]
        self.poses, self.members = poses, members
        self._next: int | None = None

    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        if self._next is None:
            d = [ctx.move_time.time(state.pan, state.tilt, p, t) for p, t in self.poses]
            self._next = int(np.argmin(d))
        i = self._next
        self._next = (i + 1) % len(self.poses)
        live = set(view.ids)
        return Decision(self.poses[i][0], self.poses[i][1],
                        targets=tuple(p for p in self.members[i] if p in live),
                        credit_fovea="dwell", note=f"oracle fixation {i}")

    def reset(self) -> None:
        self._next = None


def _options(held_rows: np.ndarray, grid: np.ndarray, slack: np.ndarray,
             target: np.ndarray) -> np.ndarray:
    """Up to nine poses of the grid poses holding exactly ``target``: the most central
    (the largest least slack) and the extreme ones in eight directions."""
    rows = np.flatnonzero((held_rows == target[None]).all(axis=1))
    P = grid[rows]
    picks = {int(np.argmax(slack[rows]))}
    for u in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
        picks.add(int(np.argmax(P @ np.asarray(u, dtype=float))))
    return P[sorted(picks)]


def _gtsp(D: np.ndarray, cluster: np.ndarray, k: int) -> tuple[float, list[int]]:
    """Exact shortest cycle visiting one node of each of the k clusters (node i is in
    cluster[i]): (cost, nodes in tour order)."""
    n = len(D)
    if k == 1:
        return 0.0, [0]
    full = 1 << k
    bit = (1 << cluster).astype(np.int64)
    best: tuple[float, list[int]] = (math.inf, [])
    pop = np.array([bin(m).count("1") for m in range(full)])
    for s in np.flatnonzero(cluster == 0):
        dp = np.full((full, n), np.inf)
        par = np.full((full, n), -1, dtype=np.int64)
        dp[1, s] = 0.0
        for size in range(1, k):
            for m in np.flatnonzero((pop == size) & (np.arange(full) & 1 == 1)):
                row = dp[m]
                if not np.isfinite(row).any():
                    continue
                tot = row[:, None] + D                       # from i to j
                j_best = np.argmin(tot, axis=0)
                val = tot[j_best, np.arange(n)]
                free = (bit & m) == 0
                nm = m | bit
                better = free & (val < dp[nm, np.arange(n)])
                cols = np.flatnonzero(better)
                dp[nm[cols], cols] = val[cols]
                par[nm[cols], cols] = j_best[cols]
        last = dp[full - 1] + D[:, s]
        e = int(np.argmin(last))
        if last[e] < best[0]:
            order: list[int] = []
            mask, c = full - 1, e
            while c >= 0:
                order.append(c)
                pc = int(par[mask, c])
                mask ^= int(bit[c])
                c = pc
            best = (float(last[e]), order[::-1])
    return best


def search_schedules(head: HeadModel, model: MoveTimeModel, ids: Sequence[str],
                     xyz: np.ndarray, dwell: float, *, step: float = 0.01, keep: int = 8
                     ) -> tuple[list[Schedule], int, int]:
    """The ``keep`` best schedules by cycle time (see the module docstring), the minimum
    cover size and the number of covers searched. Points no pose holds are left out."""
    s = sight(head, xyz)
    rows = np.flatnonzero(s.reachable)
    ids = [ids[int(i)] for i in rows]
    xyz = np.asarray(xyz, dtype=float)[rows]
    n = len(ids)
    if n == 0:
        return [], 0, 0
    covers = head.covers(xyz, head.fovea_margin)
    centre = np.column_stack([s.centre_pan[rows], s.centre_tilt[rows]])
    ext = probe_extents(covers, centre)
    (plo, phi), (tlo, thi) = head.aim_limits
    lo = np.maximum((centre - ext).min(axis=0), (plo, tlo))
    hi = np.minimum((centre + ext).max(axis=0), (phi, thi))
    axes = [np.append(np.arange(lo[k], hi[k], step), hi[k]) for k in range(2)]
    g = np.meshgrid(*axes)
    grid = np.column_stack([g[0].ravel(), g[1].ravel()])
    held = held_matrix(covers, grid, np.arange(n))
    useful = held.any(axis=1)
    grid, held = grid[useful], held[useful]
    least = np.where(held, covers.slack(grid, np.arange(n)), np.inf).min(axis=1)
    sets = held[unique_rows(held)]
    sets = sets[maximal_rows(sets)]
    masks = _masks(sets)
    k_min = len(solve_set_cover(masks, n, node_budget=10**6).chosen)
    options = [_options(held, grid, least, row) for row in sets]
    metric = ProfileMetric.from_model(model)
    all_covers = enumerate_covers(masks, n, size=k_min, extra=1, limit=COVER_LIMIT,
                                  node_budget=10**6)
    # Rank covers by a lower bound of their cycle: the dwells plus a spanning tree of the
    # least leg between each pair of sets (a tour is at least a spanning tree).
    ranked_bounds = []
    for cov in all_covers:
        opts = [options[c] for c in cov]
        w = np.array([[metric.matrix(a, b).min() if i != j else 0.0
                       for j, b in enumerate(opts)] for i, a in enumerate(opts)])
        ranked_bounds.append((mst_cost(w) + len(cov) * dwell, cov))
    ranked_bounds.sort(key=lambda x: x[0])
    found: list[Schedule] = []
    for lb, cov in ranked_bounds:
        if len(found) >= keep and lb >= found[keep - 1].cycle_s - 1e-9:
            break
        opts = [options[c] for c in cov]
        nodes = np.vstack(opts)
        cluster = np.concatenate([np.full(len(o), i) for i, o in enumerate(opts)])
        cost, order = _gtsp(metric.matrix(nodes, nodes), cluster, len(cov))
        members = [tuple(ids[i] for i in np.flatnonzero(sets[c])) for c in cov]
        sched = Schedule(tuple((float(nodes[i, 0]), float(nodes[i, 1])) for i in order),
                         tuple(members[cluster[i]] for i in order),
                         cost + len(cov) * dwell)
        found.append(sched)
        found.sort(key=lambda x: x.cycle_s)
        found = found[:keep]
    return found, k_min, len(all_covers)




def oracle(scenario: Any, *, duration: float | None = None, dwell: float = 1.0,
           step: float = 0.01, simulate: int = 3, seed: int = 0) -> OracleResult:
    """The oracle of a static scenario (see the module docstring): its points as the
    scene's first phase holds them, the head of the scenario's head file."""
    from .bounds import scene_phases
    from .simulate import simulate as run

    config = scenario.head_config()
    head, model = HeadModel.from_config(config), MoveTimeModel.from_config(config)
    phase = scene_phases(scenario)[0]
    ranked, k_min, n_covers = search_schedules(head, model, list(phase.ids), phase.xyz, dwell,
                                               step=step)
    if not ranked:
        raise ValueError("no point of the scene is reachable")
    results = []
    for sched in ranked[:simulate]:
        for reverse in (False, True):
            r = run(scenario, TourPolicy(sched, reverse), duration=duration, dwell=dwell,
                    seed=seed)
            results.append((sched.cycle_s, r.report.in_reach_max_s, sched))
    best = min(results, key=lambda x: x[1])
    return OracleResult(best[1], best[2], k_min, n_covers, tuple(ranked),
                        tuple((c, m) for c, m, _ in results))
