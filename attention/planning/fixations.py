"""Fixations: group points into head poses whose fovea holds several of them at once.

:func:`plan_fixations` finds a minimum (or near-minimum) set of fixations holding every
reachable point, assigns each point to exactly ONE of them (the one the tour credits it to,
for fairness) and reports the unreachable ones. Candidates are the maximal cliques of the
overlap graph of the points' pose boxes (axis-parallel boxes that intersect pairwise share
a point), each found from the lower-left corner of a pair's intersection; a candidate's
pose is the centre of its common box, clamped into the limits, and what the caller's exact
``covers`` says it holds is what it is worth. Each connected component is covered on its
own (``setcover``, exact within a node budget). A point no verified candidate holds is
unreachable: reported, never assigned.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .fovea import Covers, as_limits, boxes_overlap, clamp_to_limits, pose_boxes
from .setcover import solve_set_cover

__all__ = ["FixationSet", "plan_fixations", "clique_candidates", "components",
           "assign_and_centre"]


@dataclass(frozen=True)
class FixationSet:
    """Result of `plan_fixations` (indices refer to the caller's target array).

    poses: (k, 2) fixation poses. members: per fixation, the sorted point indices it is
    credited with (disjoint; their union is every reachable point of the request).
    unreachable: sorted indices of points no pose can hold. optimal: every component's cover
    was proven minimum among the candidates."""

    poses: np.ndarray
    members: tuple[np.ndarray, ...]
    unreachable: np.ndarray
    optimal: bool


def components(overlap: np.ndarray) -> list[np.ndarray]:
    """Connected components of a symmetric bool adjacency matrix (local indices)."""
    n = len(overlap)
    label = np.full(n, -1)
    comps: list[np.ndarray] = []
    for s in range(n):
        if label[s] >= 0:
            continue
        frontier = np.zeros(n, dtype=bool)
        frontier[s] = True
        seen = frontier.copy()
        while frontier.any():
            nxt = overlap[frontier].any(axis=0) & ~seen
            seen |= nxt
            frontier = nxt
        label[seen] = len(comps)
        comps.append(np.flatnonzero(seen))
    return comps


def clique_candidates(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maximal cliques of boxes (see module docstring): (membership (q, c) bool, centres (q, 2))."""
    c = len(lo)
    ov = boxes_overlap(lo, hi)
    ii, jj = np.nonzero(np.triu(ov))
    corners = np.maximum(lo[ii], lo[jj])
    inside = np.all((corners[:, None, :] >= lo[None] - 1e-9)
                    & (corners[:, None, :] <= hi[None] + 1e-9), axis=2)
    member = inside[_unique_rows(inside)]
    member = member[_maximal(member)]
    qlo = np.where(member[:, :, None], lo[None], -np.inf).max(axis=1)
    qhi = np.where(member[:, :, None], hi[None], np.inf).min(axis=1)
    return member.reshape(-1, c), 0.5 * (qlo + qhi)


def _unique_rows(rows: np.ndarray) -> np.ndarray:
    """Indices of the first occurrence of each distinct row of a bool matrix, in row order
    (deduplicated on packed bytes: much faster than np.unique(axis=0) on booleans)."""
    if len(rows) == 0:
        return np.zeros(0, dtype=int)
    packed = np.ascontiguousarray(np.packbits(rows, axis=1))
    keys = packed.view(np.dtype((np.void, packed.shape[1])))[:, 0]
    _, first = np.unique(keys, return_index=True)
    return np.sort(first)


def _maximal(sets: np.ndarray) -> np.ndarray:
    """Indices of the rows of a DISTINCT-row bool matrix that no other row contains."""
    if len(sets) <= 1:
        return np.arange(len(sets))
    m = sets.astype(np.float32)             # BLAS matmul; counts < 2^24 are exact
    outside = m @ (1.0 - m).T               # |S_i minus S_j|
    np.fill_diagonal(outside, 1.0)
    return np.flatnonzero(~np.any(outside < 0.5, axis=1))


def _masks(held: np.ndarray) -> list[int]:
    packed = np.packbits(held, axis=1, bitorder="little")
    return [int.from_bytes(row.tobytes(), "little") for row in packed]


def assign_and_centre(poses: np.ndarray, held: np.ndarray, targets: np.ndarray,
                      extents: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      covers: Covers, idx: np.ndarray, limits) -> tuple[np.ndarray, list[np.ndarray]]:
    """Credit each point of `idx` to one chosen pose and re-centre the poses on their members.

    held (k, len(idx)) says which chosen pose holds which point. A point goes to the pose that
    holds it most centrally (smallest offset relative to its extents), so it keeps a margin.
    Each pose then moves to the centre of its members' common box if `covers` confirms it
    still holds all of them (a centred pose survives model error and small motion best)."""
    t = targets[idx]
    scale = np.maximum(extents[idx], 1e-12)
    off = np.max(np.abs(poses[:, None, :] - t[None]) / scale[None], axis=2)
    off = np.where(held, off, np.inf)
    owner = np.argmin(off, axis=0)
    out_poses = poses.copy()
    members: list[np.ndarray] = []
    for f in range(len(poses)):
        mem = idx[owner == f]
        members.append(mem)
        if len(mem) == 0:
            continue
        centre = clamp_to_limits(0.5 * (lo[mem].max(axis=0) + hi[mem].min(axis=0)), limits)
        if np.all(covers(centre[None], mem)):
            out_poses[f] = centre
    keep = [f for f in range(len(poses)) if len(members[f])]
    return out_poses[keep], [members[f] for f in keep]


def plan_fixations(targets, covers: Covers, extents, limits=None, *,
                   idx: Sequence[int] | None = None, node_budget: int = 4000) -> FixationSet:
    """Minimum (near-minimum for big components) fixations holding the points `idx` (all by
    default). `limits`: anything `fovea.as_limits` takes."""
    limits = as_limits(limits)
    targets = np.asarray(targets, dtype=float).reshape(-1, 2)
    extents = np.asarray(extents, dtype=float).reshape(-1, 2)
    sel = np.arange(len(targets)) if idx is None else np.asarray(idx, dtype=int)
    lo, hi, nonempty = pose_boxes(targets, extents, limits)
    cand = sel[nonempty[sel]]
    unreachable = [sel[~nonempty[sel]]]
    all_poses: list[np.ndarray] = []
    all_members: list[np.ndarray] = []
    optimal = True
    if len(cand):
        for comp in components(boxes_overlap(lo[cand], hi[cand])):
            g = cand[comp]
            member, centres = clique_candidates(lo[g], hi[g])
            poses = np.vstack([clamp_to_limits(centres, limits),
                               clamp_to_limits(targets[g], limits)])
            held = np.asarray(covers(poses, g), dtype=bool).reshape(len(poses), len(g))
            ok = held.any(axis=0)
            unreachable.append(g[~ok])
            if not ok.any():
                continue
            g, held = g[ok], held[:, ok]
            first = _unique_rows(held)
            held, poses = held[first], poses[first]
            keep = _maximal(held)
            held, poses = held[keep], poses[keep]
            chosen, proven, _ = solve_set_cover(_masks(held), len(g), node_budget=node_budget)
            optimal &= proven
            p, mem = assign_and_centre(poses[chosen], held[chosen], targets, extents,
                                       lo, hi, covers, g, limits)
            all_poses.append(p)
            all_members.extend(mem)
    poses_out = np.vstack(all_poses) if all_poses else np.zeros((0, 2))
    unr = np.sort(np.concatenate(unreachable)) if unreachable else np.zeros(0, dtype=int)
    return FixationSet(poses_out, tuple(np.sort(m) for m in all_members),
                       unr.astype(int), optimal)
