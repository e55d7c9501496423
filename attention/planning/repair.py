"""Incremental repair of a fixation tour: the pure steps :class:`planner.CoveragePlanner` composes.

Re-centring a fixation on its members, absorbing new points into existing fixations (as
is, or by shifting a fixation inside the common box of its members and the newcomers),
and dissolving a fixation whose points the others can take - without that, covers drift
away from minimum as points come and go. Each step touches only the fixations involved;
splicing out of the tour is the cursor's, so the walk keeps its place. A fixation during
repair is a :class:`Fix` (its pose and the indices of its points in the current update's
arrays); a tour is a list of fixation keys.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .fovea import Covers, clamp_to_limits

__all__ = ["Fix", "common_box", "recentre", "best_absorb", "insertion_cost", "try_dissolve",
           "neighbours", "fixation_boxes"]


@dataclass
class Fix:
    """pose (2,); members: indices into the current update's arrays; ids: the same points'
    ids, the identity that survives between updates (indices are re-derived from it)."""

    pose: np.ndarray
    members: list[int] = field(default_factory=list)
    ids: list[str] = field(default_factory=list)


def common_box(lo: np.ndarray, hi: np.ndarray, idx: Sequence[int]
               ) -> tuple[np.ndarray, np.ndarray]:
    rows = np.asarray(idx, dtype=int)
    return lo[rows].max(axis=0), hi[rows].min(axis=0)


def recentre(fix: Fix, lo, hi, covers: Covers, limits) -> bool:
    """Move `fix` to the centre of its members' common box if `covers` agrees; True if moved."""
    if not fix.members:
        return False
    blo, bhi = common_box(lo, hi, fix.members)
    if np.any(blo > bhi + 1e-9):
        return False
    centre = clamp_to_limits(0.5 * (blo + bhi), limits)
    if np.allclose(centre, fix.pose, rtol=0.0, atol=1e-12):
        return False
    if np.all(covers(centre[None], fix.members)):
        fix.pose = centre
        return True
    return False


def insertion_cost(metric_matrix, tour_poses: np.ndarray, pose: np.ndarray) -> float:
    """Extra travel of inserting `pose` at its cheapest place in the cycle of `tour_poses`."""
    k = len(tour_poses)
    if k == 0:
        return 0.0
    if k == 1:
        return float(2 * metric_matrix(tour_poses, pose[None])[0, 0])
    to = metric_matrix(tour_poses, pose[None])[:, 0]
    nxt = np.roll(np.arange(k), -1)
    base = metric_matrix(tour_poses, tour_poses)[np.arange(k), nxt]
    return float(np.min(to + to[nxt] - base))


def fixation_boxes(tour: list[int], fixes: dict[int, Fix], lo, hi
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per fixation of the tour: the common box of its points (where it may move and still
    hold them all) and the union box (what it could reach), as (clo, chi, ulo, uhi)."""
    sizes = np.array([len(fixes[k].members) for k in tour])
    k = len(tour)
    clo = np.full((k, 2), -np.inf)
    chi = np.full((k, 2), np.inf)
    ulo = np.full((k, 2), np.inf)
    uhi = np.full((k, 2), -np.inf)
    has = np.flatnonzero(sizes > 0)
    if len(has):
        flat = np.concatenate([fixes[tour[i]].members for i in has]).astype(int)
        starts = np.concatenate([[0], np.cumsum(sizes[has])[:-1]])
        clo[has] = np.maximum.reduceat(lo[flat], starts, axis=0)
        chi[has] = np.minimum.reduceat(hi[flat], starts, axis=0)
        ulo[has] = np.minimum.reduceat(lo[flat], starts, axis=0)
        uhi[has] = np.maximum.reduceat(hi[flat], starts, axis=0)
    return clo, chi, ulo, uhi


def best_absorb(group: Sequence[int], tour: list[int], fixes: dict[int, Fix],
                lo, hi, covers: Covers, limits, metric_matrix
                ) -> tuple[int, np.ndarray, float] | None:
    """The existing fixation that can take every point of `group` with the least extra travel.

    A fixation qualifies when the common box of its members and the group is non-empty and
    `covers` confirms that its centre holds them all. Returns (key, new pose, extra travel of
    the tour legs touching it) or None. One `covers` call for all candidates."""
    if not tour:
        return None
    group = list(group)
    glo, ghi = common_box(lo, hi, group)
    clo, chi, _, _ = fixation_boxes(tour, fixes, lo, hi)
    nlo, nhi = np.maximum(clo, glo), np.minimum(chi, ghi)
    feasible = np.flatnonzero(np.all(nlo <= nhi + 1e-9, axis=1))
    if len(feasible) == 0:
        return None
    centres = clamp_to_limits(0.5 * (nlo[feasible] + nhi[feasible]), limits)
    union = sorted(set(group).union(*(fixes[tour[f]].members for f in feasible)))
    col = {m: j for j, m in enumerate(union)}
    held = np.asarray(covers(centres, union), dtype=np.bool_).reshape(len(centres), len(union))
    gcols = [col[m] for m in group]
    ok = np.array([held[r, gcols].all() and held[r, [col[m] for m in fixes[tour[f]].members]].all()
                   for r, f in enumerate(feasible)])
    if not ok.any():
        return None
    feasible, centres = feasible[ok], centres[ok]
    k = len(tour)
    if k == 1:
        return tour[int(feasible[0])], centres[0], 0.0
    P = np.array([fixes[t].pose for t in tour])
    prev, nxt, cur = P[(feasible - 1) % k], P[(feasible + 1) % k], P[feasible]
    def pair(A, B):
        return np.diagonal(metric_matrix(A, B))
    extra = pair(prev, centres) + pair(centres, nxt) - pair(prev, cur) - pair(cur, nxt)
    b = int(np.argmin(extra))
    return tour[int(feasible[b])], centres[b], float(extra[b])


def neighbours(keys: Sequence[int], tour: list[int], fixes: dict[int, Fix], lo, hi) -> list[int]:
    """Fixations whose points' boxes touch those of `keys` (the only ones that could take
    their points or give them theirs), `keys` included, in tour order."""
    pos = [tour.index(k) for k in keys if k in fixes and k in tour]
    if not pos:
        return []
    _, _, ulo, uhi = fixation_boxes(tour, fixes, lo, hi)
    near = np.all((ulo[None, :, :] <= uhi[pos][:, None, :] + 1e-9)
                  & (ulo[pos][:, None, :] <= uhi[None, :, :] + 1e-9), axis=2).any(axis=0)
    return [tour[i] for i in np.flatnonzero(near)]


def try_dissolve(key: int, tour: list[int], fixes: dict[int, Fix], lo, hi, covers: Covers,
                 limits, metric_matrix, dwell: float) -> bool:
    """Hand every point of fixation `key` to the other fixations (as they are, or shifted
    by `best_absorb`) if that costs less travel than the dwell and legs it saves. On success
    the members have moved and the caller splices `key` out; on failure nothing changed."""
    if len(tour) < 2 or key not in fixes:
        return False
    fix = fixes[key]
    i = tour.index(key)
    others = tour[:i] + tour[i + 1:]
    P = np.array([fixes[k].pose for k in others])
    prev, nxt = fixes[tour[i - 1]].pose, fixes[tour[(i + 1) % len(tour)]].pose
    around = metric_matrix(np.array([prev, nxt]), fix.pose[None])[:, 0].sum()
    saved = dwell + around - (metric_matrix(prev[None], nxt[None])[0, 0] if len(tour) > 2
                              else 0.0)
    members = list(fix.members)
    # Cheap necessary condition first: each point must fit some other fixation's common box.
    clo, chi, _, _ = fixation_boxes(others, fixes, lo, hi)
    rows = np.asarray(members, dtype=int)
    fits = np.all((np.maximum(clo[:, None, :], lo[rows][None]) <=
                   np.minimum(chi[:, None, :], hi[rows][None]) + 1e-9), axis=2)
    if not fits.any(axis=0).all():
        return False
    held = np.asarray(covers(P, members), dtype=np.bool_).reshape(len(P), len(members))
    backup = {k: (fixes[k].pose.copy(), list(fixes[k].members)) for k in others}
    rest = []
    for j, m in enumerate(members):
        h = np.flatnonzero(held[:, j])
        if len(h):
            fixes[others[int(h[0])]].members.append(m)
        else:
            rest.append(m)
    cost, ok = 0.0, True
    groups = [rest] if rest else []
    while groups and ok:
        g = groups.pop()
        hit = best_absorb(g, others, fixes, lo, hi, covers, limits, metric_matrix)
        if hit is None:
            if len(g) == 1:
                ok = False
            else:
                groups.extend([[m] for m in g])
            continue
        fixes[hit[0]].pose = hit[1]
        fixes[hit[0]].members.extend(g)
        cost += hit[2]
        ok = cost < saved
    if not ok or cost >= saved:
        for k, (pose, mem) in backup.items():
            fixes[k].pose, fixes[k].members = pose, mem
        return False
    fix.members = []
    return True
