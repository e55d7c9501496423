"""Candidate fixations from the exact fovea test: poses searched inside the regions' boxes.

A fixation is worth what the caller's ``covers`` says its pose holds, never what boxes
suggest: the boxes only say where to look. For a group of points whose boxes share a common
box (a clique), :func:`central_poses` searches that box for the pose that keeps every
member furthest inside the fovea (maximising the least ``covers.slack``; a max of a min of
concave slacks, so a compass search converges), and the common box's corners and edge
midpoints are tried too: where regions only overlap in a sliver near their edges, the box
centre holds nothing useful. A clique no pose holds whole is searched again less one
member, and peeled member by member; and a grid of poses (:data:`GRID_STEP`) over the
boxes catches what the searches miss. :func:`candidate_sets` turns those poses into the
distinct maximal sets of points a pose holds, each with its most central pose. A covers
without ``slack`` (a plain callable) gets the sampled poses only.

Big groups degrade: beyond :data:`CLIQUE_LIMIT` points a component has no cliques (no
quadratic blow-up) but a coarser grid, and the cover is greedy.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .fovea import Covers, boxes_overlap

__all__ = ["CLIQUE_LIMIT", "candidate_sets", "central_poses", "components", "grid_poses",
           "held_matrix", "maximal_rows", "unique_rows"]

#: Most points in a component whose candidates come from its box cliques.
CLIQUE_LIMIT = 48
#: Most cliques searched per component (the largest first); the rest keep their centres.
SEARCH_LIMIT = 400
#: Spacing (rad) of the grid of poses tried over a component's boxes, and the most
#: pose-point pairs it may cost (a coarser grid beyond).
GRID_STEP = 0.01
GRID_PAIRS = 8_000_000
#: Most pose-point pairs per call of the fovea test (memory: ~100 bytes a pair).
BLOCK_PAIRS = 500_000
_DIRS = np.array([[1, 0], [-1, 0], [0, 1], [0, -1], [1, 1], [1, -1], [-1, 1], [-1, -1]],
                 dtype=float)


def held_matrix(covers: Covers, poses: np.ndarray, points: Sequence[int] | np.ndarray
                ) -> np.ndarray:
    """(m, len(idx)) bool, in blocks of poses of at most BLOCK_PAIRS pose-point pairs (the
    fovea test keeps a dozen float arrays of that size alive)."""
    idx = np.asarray(points, dtype=int)
    poses = np.asarray(poses, dtype=float).reshape(-1, 2)
    block = max(1, BLOCK_PAIRS // max(1, len(idx)))
    parts = [np.asarray(covers(poses[s:s + block], idx), dtype=bool).reshape(-1, len(idx))
             for s in range(0, len(poses), block)]
    return np.vstack(parts) if parts else np.zeros((0, len(idx)), dtype=bool)


def _least_slack(covers: Any, poses: np.ndarray, idx: np.ndarray,
                 pairs: tuple[np.ndarray, np.ndarray], rows: int) -> np.ndarray:
    """Per row r of ``rows``: min of the slack of point idx[c] at poses[r] over the member
    pairs (r, c) (inf: no member). Only those pairs are evaluated (``covers.slack_pairs``
    when it has one, else blocks of ``covers.slack``)."""
    r, c = pairs
    out = np.full(rows, np.inf)
    if not len(r):
        return out
    one = getattr(covers, "slack_pairs", None)
    v = np.empty(len(r))
    if one is not None:
        for start in range(0, len(r), BLOCK_PAIRS):
            sl = slice(start, start + BLOCK_PAIRS)
            v[sl] = one(poses[r[sl]], idx[c[sl]])
    else:                                   # blocks of rows against every point
        block = max(1, BLOCK_PAIRS // max(1, len(idx)))
        for start in range(0, rows, block):
            sel = (r >= start) & (r < start + block)
            full = np.asarray(covers.slack(poses[start:start + block], idx), dtype=float)
            v[sel] = full[r[sel] - start, c[sel]]
    np.minimum.at(out, r, np.nan_to_num(v, nan=-np.inf))
    return out


def central_poses(covers: Any, start: np.ndarray, member: np.ndarray, idx: np.ndarray,
                  lo: np.ndarray, hi: np.ndarray, iterations: int = 18
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Per row: the pose in the box [lo[r], hi[r]] where the least slack of the points
    ``idx[member[r]]`` is largest, by compass search from ``start[r]``; returns (poses,
    least slack). Needs ``covers.slack``."""
    pose = np.clip(np.asarray(start, dtype=float).reshape(-1, 2), lo, hi)
    q = len(pose)
    if q == 0:
        return pose, np.zeros(0)
    r, c = np.nonzero(member)
    value = _least_slack(covers, pose, idx, (r, c), q)
    k = len(_DIRS)
    # Every member pair once per direction: trial row r * k + d.
    rk = (r[:, None] * k + np.arange(k)[None]).ravel()
    ck = np.repeat(c, k)
    step = np.maximum(0.25 * (hi - lo), 1e-4)
    for _ in range(iterations):
        trial = np.clip(pose[:, None, :] + step[:, None, :] * _DIRS[None], lo[:, None, :],
                        hi[:, None, :])                                   # (q, 8, 2)
        v = _least_slack(covers, trial.reshape(-1, 2), idx, (rk, ck), q * k).reshape(q, k)
        j = np.argmax(v, axis=1)
        best = v[np.arange(q), j]
        up = best > value + 1e-15
        pose[up] = trial[np.flatnonzero(up), j[up]]
        value = np.where(up, best, value)
        step = np.where(up[:, None], step, 0.5 * step)
    return pose, value


def _clique_searches(covers: Any, member: np.ndarray, idx: np.ndarray, lo: np.ndarray,
                     hi: np.ndarray, peel: int = 8, branch: int = 16) -> list[np.ndarray]:
    """Poses searched for each clique, and for the cliques no pose holds whole (boxes
    overlapping where the regions do not), for their sub-cliques: each clique less one
    member (cliques of up to ``branch`` points), and the clique peeled member by member,
    always the one least inside the fovea, until a pose holds the rest."""
    def search(mem: np.ndarray, start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        qlo = np.where(mem[:, :, None], lo[None], -np.inf).max(axis=1)
        qhi = np.where(mem[:, :, None], hi[None], np.inf).min(axis=1)
        qhi = np.maximum(qhi, qlo)
        first = 0.5 * (qlo + qhi) if start is None else start
        return central_poses(covers, first, mem, idx, qlo, qhi)

    out = []
    pose, value = search(member)
    out.append(pose)
    failed = np.flatnonzero(value < 0)
    small = failed[member[failed].sum(axis=1) <= branch]
    if len(small):
        subs = [np.flatnonzero(row) for row in member[small]]
        drop = np.zeros((sum(len(m) for m in subs), member.shape[1]), dtype=bool)
        r = 0
        for row, m in zip(member[small], subs):
            for j in m:
                drop[r] = row
                drop[r, j] = False
                r += 1
        keep = drop.any(axis=1)
        out.append(search(drop[keep])[0])
    mem, at = member[failed].copy(), pose[failed]
    for _ in range(peel):
        if not len(mem):
            break
        s = np.where(mem, np.asarray(covers.slack(at, idx), dtype=float), np.inf)
        worst = np.argmin(np.nan_to_num(s, nan=-np.inf), axis=1)
        mem[np.arange(len(mem)), worst] = False
        alive = mem.any(axis=1)
        mem, at = mem[alive], at[alive]
        if not len(mem):
            break
        at, value = search(mem, at)
        out.append(at)
        mem, at = mem[value < 0], at[value < 0]
    return out


def _box_samples(qlo: np.ndarray, qhi: np.ndarray) -> np.ndarray:
    """(q, 9, 2): each common box's corners, edge midpoints and centre."""
    f = np.array([0.0, 0.5, 1.0])
    fx, fy = np.meshgrid(f, f)
    frac = np.column_stack([fx.ravel(), fy.ravel()])                     # (9, 2)
    return qlo[:, None, :] + frac[None] * (qhi - qlo)[:, None, :]


def grid_poses(lo: np.ndarray, hi: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Poses on a grid of spacing ``step`` over the box [lo.min, hi.max] of these boxes."""
    a, b = lo.min(axis=0), hi.max(axis=0)
    axes = [np.linspace(a[k], b[k], max(2, int(np.ceil((b[k] - a[k]) / step[k])) + 1))
            for k in range(2)]
    g = np.meshgrid(*axes)
    return np.column_stack([g[0].ravel(), g[1].ravel()])


def candidate_sets(covers: Covers, idx: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                   start: np.ndarray, member: np.ndarray | None, qlo: np.ndarray | None,
                   qhi: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The distinct maximal sets of the points ``idx`` that some searched pose holds.

    ``lo``/``hi``: the points' boxes (rows aligned with ``idx``); ``start``: one pose per
    point inside its box; ``member``/``qlo``/``qhi``: the cliques and their common boxes
    (None: a big component, sampled on a grid). Returns (held (q, c) bool, poses (q, 2),
    least slack (q,); -inf without ``covers.slack``): one row per maximal set."""
    c = len(idx)
    has_slack = callable(getattr(covers, "slack", None))
    poses = [start]
    if member is not None and qlo is not None and qhi is not None:
        poses.append(_box_samples(qlo, qhi).reshape(-1, 2))
        if has_slack and len(member):
            order = np.argsort(-member.sum(axis=1), kind="stable")[:SEARCH_LIMIT]
            poses.extend(_clique_searches(covers, member[order], idx, lo, hi))
        step = np.full(2, GRID_STEP)
    else:
        step = np.maximum(0.25 * np.median(hi - lo, axis=0), GRID_STEP)
    # A grid over the boxes: what the searches miss where regions overlap in slivers.
    grid = grid_poses(lo, hi, step)
    if len(grid) * c > GRID_PAIRS:
        grid = grid_poses(lo, hi, step * np.sqrt(len(grid) * c / GRID_PAIRS))
    inside = np.zeros(len(grid), dtype=bool)
    for s in range(0, c, 64):
        inside |= np.all((grid[:, None, :] >= lo[None, s:s + 64] - 1e-9)
                         & (grid[:, None, :] <= hi[None, s:s + 64] + 1e-9), axis=2).any(axis=1)
    poses.append(grid[inside])
    P = np.vstack(poses)
    held = held_matrix(covers, P, idx)
    rows = np.flatnonzero(held.any(axis=1))
    rows = rows[unique_rows(held[rows])]
    if c <= 4 * CLIQUE_LIMIT:       # big groups: the greedy cover never picks a subset
        rows = rows[maximal_rows(held[rows])]
    held, reps = held[rows], P[rows]
    value = np.full(len(held), -np.inf)
    if has_slack and len(held) and c <= 4 * CLIQUE_LIMIT:
        # Each set's most central pose: the least slack of its members, searched inside
        # the common box of their boxes (which holds every pose that holds them all).
        box_lo = np.where(held[:, :, None], lo[None], -np.inf).max(axis=1)
        box_hi = np.where(held[:, :, None], hi[None], np.inf).min(axis=1)
        box_lo, box_hi = np.minimum(box_lo, reps), np.maximum(box_hi, reps)
        reps, value = central_poses(covers, reps, held, idx, box_lo, box_hi)
    return held, reps, value


def components(lo: np.ndarray, hi: np.ndarray) -> list[np.ndarray]:
    """Connected components of the boxes' overlap graph (local indices), by a sweep over
    pan with blocks of the overlap test and a vectorised union-find: memory stays linear
    in the number of boxes."""
    n = len(lo)
    parent = np.arange(n)

    def roots(i: np.ndarray) -> np.ndarray:
        r = parent[i]
        while True:
            up = parent[r]
            if np.array_equal(up, r):
                return r
            r = up

    order = np.argsort(lo[:, 0], kind="stable")
    starts = lo[order, 0]
    for s in range(0, n, 256):
        rows = order[s:s + 256]
        # Candidates: boxes starting before these rows' pan ends (sorted by pan start).
        end = int(np.searchsorted(starts, hi[rows, 0].max(), side="right"))
        cols = order[:end]
        a, b = np.nonzero(boxes_overlap(lo[rows], hi[rows], lo[cols], hi[cols]))
        a, b = rows[a], cols[b]
        while len(a):
            ra, rb = roots(a), roots(b)
            differ = ra != rb
            if not differ.any():
                break
            ra, rb = ra[differ], rb[differ]
            # Hook the larger root under the smaller; a root hooked twice keeps one, and
            # the next round joins the rest.
            np.minimum.at(parent, np.maximum(ra, rb), np.minimum(ra, rb))
            a, b = a[differ], b[differ]
    labels = roots(np.arange(n))
    return [np.flatnonzero(labels == r) for r in np.unique(labels)]


def unique_rows(rows: np.ndarray) -> np.ndarray:
    """Indices of the first occurrence of each distinct row of a bool matrix, in row order
    (deduplicated on packed bytes: much faster than np.unique(axis=0) on booleans)."""
    if len(rows) == 0:
        return np.zeros(0, dtype=int)
    packed = np.ascontiguousarray(np.packbits(rows, axis=1))
    keys = packed.view(np.dtype((np.void, packed.shape[1])))[:, 0]
    _, first = np.unique(keys, return_index=True)
    return np.sort(first)


def maximal_rows(sets: np.ndarray) -> np.ndarray:
    """Indices of the rows of a DISTINCT-row bool matrix that no other row contains."""
    if len(sets) <= 1:
        return np.arange(len(sets))
    m = sets.astype(np.float32)             # BLAS matmul; counts < 2^24 are exact
    out = np.ones(len(sets), dtype=bool)
    for s in range(0, len(sets), 2048):     # blocks: never a (q, q) matrix of q^2 > 4M
        outside = m[s:s + 2048] @ (1.0 - m).T            # |S_i minus S_j|
        np.fill_diagonal(outside[:, s:s + 2048], 1.0)
        out[s:s + 2048] = ~np.any(outside < 0.5, axis=1)
    return np.flatnonzero(out)
