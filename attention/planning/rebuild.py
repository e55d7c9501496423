"""What a plan update compares with the previous one: which points changed, and how a
rebuilt tour follows the old one.

Pure functions over the planner's arrays and fixations; `CoveragePlanner` owns the state.
A rebuilt tour keeps the old tour's direction and resumes where the old cursor was, so a
rebuild does not send the head back over points it just attended.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .repair import Fix
from .tour import direction_vote

__all__ = ["follow_old_tour", "point_changes"]


def point_changes(old_ids: Sequence[str], old_targets: np.ndarray, old_ext: np.ndarray,
                  ids: Sequence[str], targets: np.ndarray, ext: np.ndarray, tol: float
                  ) -> tuple[set[str], list[str], set[str]]:
    """(removed, added in order, moved): the points that left, the new ones, and those whose
    pose or region half-extents changed by more than ``tol``."""
    old_index = {pid: i for i, pid in enumerate(old_ids)}
    now, before, added = [], [], []
    for i, pid in enumerate(ids):
        j = old_index.get(pid)
        if j is None:
            added.append(pid)
        else:
            now.append(i)
            before.append(j)
    moved: set[str] = set()
    if now:
        change = np.maximum(np.abs(old_targets[before] - targets[now]),
                            np.abs(old_ext[before] - ext[now])).max(axis=1)
        moved = {ids[now[r]] for r in np.flatnonzero(change > tol)}
    kept = set(ids)
    removed = {pid for pid in old_ids if pid not in kept} if len(now) < len(old_ids) else set()
    return removed, added, moved


def follow_old_tour(old_tour: Sequence[int], old_fixes: Mapping[int, Fix], old_last: int | None,
                    fixes: Mapping[int, Fix], order: list[int], ids: Sequence[str]
                    ) -> tuple[list[int], int | None]:
    """(tour, cursor) of a rebuilt plan: ``order`` reversed when the old tour ran the other
    way (judged by where each new fixation's points stood in it), and the new fixation
    holding most of the old cursor's points (None when none does)."""
    old_rank = {}
    for r, k in enumerate(old_tour):
        for i in old_fixes[k].ids:
            old_rank[i] = r
    ranks = []
    for k in order:
        rs = [old_rank[ids[i]] for i in fixes[k].members if ids[i] in old_rank]
        if rs:
            ranks.append(int(np.median(rs)))
    if direction_vote(ranks, len(old_tour)) < 0:
        order = order[::-1]
    last = None
    if old_last is not None and old_last in old_fixes:
        last_ids = set(old_fixes[old_last].ids)
        score = [sum(ids[i] in last_ids for i in fixes[k].members) for k in order]
        if max(score) > 0:
            last = order[int(np.argmax(score))]
    return order, last
