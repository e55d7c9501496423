"""Fixations: group points into head poses whose fovea holds several of them at once.

:func:`plan_fixations` finds a minimum (or near-minimum) set of fixations holding every
reachable point, assigns each point to exactly ONE of them (the one the tour credits it to,
for fairness) and reports the unreachable ones. Where to look comes from the points' pose
boxes - the maximal cliques of their overlap graph (axis-parallel boxes that intersect
pairwise share a point), each found from the lower-left corner of a pair's intersection -
but what a pose is worth comes from the caller's exact ``covers``: poses are searched
inside each clique's common box, near its edges as well as its centre
(``candidates.py``). Each connected component is covered on its own (``setcover``, exact
within a node budget; greedy for components over ``CLIQUE_LIMIT`` points), and with
``alternatives`` the other covers of the minimum size and one more are returned too, for
the caller to choose a cover together with its tour. A point no searched pose holds is
unreachable: reported, never assigned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .candidates import (
    CLIQUE_LIMIT,
    candidate_sets,
    central_poses,
    components,
    maximal_rows,
    unique_rows,
)
from .fovea import Covers, as_limits, boxes_overlap, clamp_to_limits, pose_boxes
from .setcover import enumerate_covers, greedy_cover, solve_set_cover

__all__ = ["FixationSet", "plan_fixations", "clique_boxes", "clique_candidates", "components",
           "assign_and_centre"]


@dataclass(frozen=True)
class FixationSet:
    """Result of `plan_fixations` (indices refer to the caller's target array).

    poses: (k, 2) fixation poses. members: per fixation, the sorted point indices it is
    credited with (disjoint; their union is every reachable point of the request).
    unreachable: sorted indices of points no pose can hold. optimal: every component's cover
    was proven minimum among the candidates (False: a node budget ran out, or a component
    was too big and got a greedy cover). alternatives: other covers (see `plan_fixations`)."""

    poses: np.ndarray
    members: tuple[np.ndarray, ...]
    unreachable: np.ndarray
    optimal: bool
    alternatives: tuple[FixationSet, ...] = ()


def clique_candidates(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maximal cliques of boxes (see module docstring): (membership (q, c) bool, centres (q, 2))."""
    member, qlo, qhi = clique_boxes(lo, hi)
    return member, 0.5 * (qlo + qhi)


def clique_boxes(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Maximal cliques of boxes: (membership (q, c) bool, common boxes' lo and hi (q, 2))."""
    c = len(lo)
    ov = boxes_overlap(lo, hi)
    ii, jj = np.nonzero(np.triu(ov))
    corners = np.maximum(lo[ii], lo[jj])
    inside = np.all((corners[:, None, :] >= lo[None] - 1e-9)
                    & (corners[:, None, :] <= hi[None] + 1e-9), axis=2)
    member = inside[unique_rows(inside)]
    member = member[maximal_rows(member)].reshape(-1, c)
    qlo = np.where(member[:, :, None], lo[None], -np.inf).max(axis=1)
    qhi = np.where(member[:, :, None], hi[None], np.inf).min(axis=1)
    return member, qlo, qhi


def _masks(held: np.ndarray) -> list[int]:
    packed = np.packbits(held, axis=1, bitorder="little")
    return [int.from_bytes(row.tobytes(), "little") for row in packed]


def assign_and_centre(poses: np.ndarray, held: np.ndarray, targets: np.ndarray,
                      extents: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      covers: Covers, idx: np.ndarray, limits) -> tuple[np.ndarray, list[np.ndarray]]:
    """Credit each point of `idx` to one chosen pose and re-centre the poses on their members.

    held (k, len(idx)) says which chosen pose holds which point. A point goes to the pose that
    holds it most centrally (the largest ``covers.slack``; without one, the smallest offset
    relative to its extents), so it keeps a margin. Each pose then moves to where its
    members are furthest inside the fovea (searched in their common box; without a slack,
    its centre if ``covers`` confirms it holds them all)."""
    slack = getattr(covers, "slack", None)
    if callable(slack):
        off = -np.asarray(slack(poses, idx), dtype=float).reshape(len(poses), len(idx))
    else:
        t = targets[idx]
        scale = np.maximum(extents[idx], 1e-12)
        off = np.max(np.abs(poses[:, None, :] - t[None]) / scale[None], axis=2)
    off = np.where(held, off, np.inf)
    owner = np.argmin(off, axis=0)
    out_poses = poses.copy()
    members = [idx[owner == f] for f in range(len(poses))]
    keep = [f for f in range(len(poses)) if len(members[f])]
    if callable(slack) and keep:
        local = {int(p): j for j, p in enumerate(idx)}
        mem = np.zeros((len(keep), len(idx)), dtype=bool)
        for r, f in enumerate(keep):
            mem[r, [local[int(p)] for p in members[f]]] = True
        blo = np.array([lo[members[f]].max(axis=0) for f in keep])
        bhi = np.array([hi[members[f]].min(axis=0) for f in keep])
        start = out_poses[keep]
        blo, bhi = np.minimum(blo, start), np.maximum(bhi, start)
        out_poses[keep], _ = central_poses(covers, start, mem, idx, blo, bhi)
    else:
        for f in keep:
            centre = clamp_to_limits(0.5 * (lo[members[f]].max(axis=0)
                                            + hi[members[f]].min(axis=0)), limits)
            if np.all(covers(centre[None], members[f])):
                out_poses[f] = centre
    return out_poses[keep], [members[f] for f in keep]


def _component_covers(held: np.ndarray, g: np.ndarray, node_budget: int, alternatives: int
                      ) -> tuple[list[list[int]], bool]:
    """Covers (row lists) of one component's candidate sets: the best first; proven."""
    masks = _masks(held)
    if len(g) > CLIQUE_LIMIT:
        return [greedy_cover(masks, (1 << len(g)) - 1)], False
    chosen, proven, _ = solve_set_cover(masks, len(g), node_budget=node_budget)
    options = [sorted(chosen)]
    if alternatives:
        for cov in enumerate_covers(masks, len(g), size=len(chosen), limit=alternatives,
                                    node_budget=node_budget):
            if cov not in options:
                options.append(cov)
    return options, proven


def plan_fixations(targets, covers: Covers, extents, limits=None, *,
                   idx: Sequence[int] | None = None, node_budget: int = 4000,
                   alternatives: int = 0) -> FixationSet:
    """Minimum (near-minimum for big components) fixations holding the points `idx` (all by
    default). `limits`: anything `fovea.as_limits` takes. `alternatives`: how many other
    covers per component (up to the minimum size + 1) to return in
    :attr:`FixationSet.alternatives`, each the best cover with one component's replaced."""
    limits = as_limits(limits)
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    extents = np.asarray(extents, dtype=float).reshape(-1, 2)
    sel = np.arange(len(targets)) if idx is None else np.asarray(idx, dtype=int)
    lo, hi, nonempty = pose_boxes(targets, extents, limits)
    cand = sel[nonempty[sel]]
    unreachable = [sel[~nonempty[sel]]]
    parts: list[tuple[tuple[np.ndarray, list[np.ndarray]], ...]] = []
    optimal = True
    if len(cand):
        for comp in components(lo[cand], hi[cand]):
            g = cand[comp]
            start = np.clip(clamp_to_limits(targets[g], limits), lo[g], hi[g])
            if callable(getattr(covers, "slack", None)):
                start, _ = central_poses(covers, start, np.eye(len(g), dtype=bool), g,
                                         lo[g], hi[g])
            if len(g) <= CLIQUE_LIMIT:
                member, qlo, qhi = clique_boxes(lo[g], hi[g])
                held, poses, _ = candidate_sets(covers, g, lo[g], hi[g], start, member, qlo, qhi)
            else:
                held, poses, _ = candidate_sets(covers, g, lo[g], hi[g], start, None, None, None)
            ok = held.any(axis=0)
            unreachable.append(g[~ok])
            if not ok.any():
                continue
            g, held = g[ok], held[:, ok]
            options, proven = _component_covers(held, g, node_budget, alternatives)
            optimal &= proven
            parts.append(tuple(assign_and_centre(poses[rows], held[rows], targets, extents,
                                                 lo, hi, covers, g, limits)
                               for rows in options))
    unr = np.sort(np.concatenate(unreachable)) if unreachable else np.zeros(0, dtype=int)
    unr = unr.astype(int)

    def build(choice: Sequence[int]) -> tuple[np.ndarray, tuple[np.ndarray, ...]]:
        poses = [parts[c][o][0] for c, o in enumerate(choice)]
        members = [m for c, o in enumerate(choice) for m in parts[c][o][1]]
        return (np.vstack(poses) if poses else np.zeros((0, 2)),
                tuple(np.sort(m) for m in members))

    base = [0] * len(parts)
    poses_out, members_out = build(base)
    alts = []
    for c, opts in enumerate(parts):
        for o in range(1, len(opts)):
            choice = list(base)
            choice[c] = o
            p, m = build(choice)
            alts.append(FixationSet(p, m, unr, optimal))
    return FixationSet(poses_out, members_out, unr, optimal, tuple(alts[:alternatives]))
