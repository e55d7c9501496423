"""Part (d) of the lower bound (`bound`): the walk through the poses of a minimum cover.

The proof is in `bound`'s docstring. This module enumerates the minimum covers of a cell
model's rows (`min_covers`) and, for each, the shortest walk through the boxes of the
cells that can play each member (`cover_walk`)."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from .candidates import maximal_rows, unique_rows
from .fixations import _masks
from .setcover import solve_set_cover

__all__ = ["COVER_LIMIT", "cover_walk", "cover_walk_bound", "gap_times", "min_covers"]

#: Most minimum covers examined (more: part (d) gives nothing).
COVER_LIMIT = 2000


def gap_times(alo: np.ndarray, ahi: np.ndarray, blo: np.ndarray, bhi: np.ndarray,
              metric) -> np.ndarray:
    """(a, b) lower bounds on the move time between any pose of box a and any of box b."""
    gap = np.maximum(0.0, np.maximum(blo[None, :, :] - ahi[:, None, :],
                                     alo[:, None, :] - bhi[None, :, :]))
    t = np.asarray(metric.profile_time(gap[..., 0], gap[..., 1]), dtype=float)
    excess = float(getattr(metric, "excess", 0.0))
    return np.where(gap.max(axis=2) > 0, t + excess, 0.0)


def min_covers(sets: np.ndarray, size: int, *, limit: int = COVER_LIMIT,
               node_budget: int = 200_000) -> list[tuple[int, ...]] | None:
    """Every cover of the columns by exactly ``size`` of the rows of ``sets`` (bool), each
    once; None when there are more than ``limit`` or the search runs out of nodes (the
    caller must then not rely on the list being complete)."""
    n = sets.shape[1]
    holders = [np.flatnonzero(sets[:, e]) for e in range(n)]
    found: list[tuple[int, ...]] = []
    nodes = [0]

    def search(uncovered: np.ndarray, chosen: list[int], banned: set[int]) -> bool:
        nodes[0] += 1
        if nodes[0] > node_budget or len(found) > limit:
            return False
        if not uncovered.any():
            found.append(tuple(sorted(chosen)))
            return True
        if len(chosen) == size:
            return True
        # Every cover holds the lowest uncovered column through one of its holders; a
        # holder tried in an earlier branch is banned in the later ones (no cover twice).
        e = int(np.argmax(uncovered))
        tried = set(banned)
        for h in holders[e]:
            if int(h) in tried:
                continue
            chosen.append(int(h))
            ok = search(uncovered & ~sets[h], chosen, tried)
            chosen.pop()
            if not ok:
                return False
            tried.add(int(h))
        return True

    if not search(np.ones(n, dtype=bool), [], set()) or len(found) > limit:
        return None
    return found


def cover_walk(may: np.ndarray, clo: np.ndarray, chi: np.ndarray, vlo: np.ndarray,
               vhi: np.ndarray, size: int, metric, *, limit: int = COVER_LIMIT
               ) -> tuple[float, np.ndarray] | None:
    """The least, over the minimum covers (of ``size`` rows) of the cell rows ``may``
    (cells x points, boxes [clo, chi]), of the shortest walk that starts in a cell able to
    play one member, passes through one able to play each other member and ends in the
    region box [vlo, vhi] of a point that member may hold; with the cover that gives it
    (its rows, distinct maximal rows of ``may``). None when the covers cannot all be examined."""
    rows = may[may.any(axis=1)]
    sets = rows[unique_rows(rows)]
    sets = sets[maximal_rows(sets)]
    covers = min_covers(sets, size, limit=limit)
    if not covers or min(len(c) for c in covers) < size:
        return None                       # ``size`` is not the minimum: no privacy
    boxes: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def class_box(private: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = np.packbits(private).tobytes()
        if key not in boxes:
            hit = may[:, private].all(axis=1)
            boxes[key] = ((clo[hit].min(axis=0), chi[hit].max(axis=0)) if hit.any()
                          else (np.full(2, np.inf), np.full(2, -np.inf)))
        return boxes[key]

    if size > ORDER_LIMIT:
        return None
    best: tuple[float, np.ndarray] | None = None
    for cover in covers:
        value = _walk(sets, list(cover), class_box, vlo, vhi, metric)
        if best is None or value < best[0]:
            best = (value, sets[list(cover)])
    return best


#: Largest cover whose walk is bounded over every order of its members (k! orders).
ORDER_LIMIT = 8


def _walk(sets: np.ndarray, cover: Sequence[int], class_box, vlo: np.ndarray,
          vhi: np.ndarray, metric) -> float:
    k = len(cover)
    S = sets[list(cover)]
    count = S.sum(axis=0)
    lo = np.empty((k, 2))
    hi = np.empty((k, 2))
    for i in range(k):
        private = S[i] & (count == 1)     # no other member holds these: the cell must
        lo[i], hi[i] = class_box(private)
    if np.any(lo > hi):
        return float("inf")               # some member no cell can play: no such walk
    best = float("inf")
    for a in range(k):
        for v in np.flatnonzero(S[a]):
            # The walk starts at a pose of a cell playing a that holds v, ends in R_v.
            slo, shi = lo.copy(), hi.copy()
            with_v = (S[a] & (count == 1)).copy()
            with_v[v] = True
            slo[a], shi[a] = class_box(with_v)
            if np.any(slo[a] > shi[a]):
                continue
            G = gap_times(slo, shi, slo, shi, metric)
            end = gap_times(slo, shi, vlo[v:v + 1], vhi[v:v + 1], metric)
            best = min(best, _order_bound(G, end, a))
    return best


def _order_bound(G: np.ndarray, end: np.ndarray, a: int) -> float:
    """min over the orders of the members starting with ``a`` and over the end points v of
    the longest chain start -> some members in order -> v's box (gap times ``G`` between
    members, ``end`` from member to v): the triangle inequality lets a walk skip members."""
    k = len(G)
    if k == 1:
        return float(end[a].min())
    rest = [i for i in range(k) if i != a]
    orders = np.array(list(itertools.permutations(rest)), dtype=int).reshape(-1, k - 1)
    order = np.column_stack([np.full(len(orders), a), orders])        # (P, k)
    chain = np.zeros((len(order), k))          # longest chain from the start to position j
    for j in range(1, k):
        cols = [chain[:, i] + G[order[:, i], order[:, j]] for i in range(j)]
        chain[:, j] = np.max(cols, axis=0)
    # Closing into v's box from any position (the end of the walk is in R_v).
    total = (chain[:, :, None] + end[order]).max(axis=1)            # (P, V)
    return float(total.min())


def cover_walk_bound(cells: Any, keep: np.ndarray, lo: np.ndarray, hi: np.ndarray, metric,
                      dwell: float, walk: float, node_budget: int
                      ) -> tuple[float, list[int]] | None:
    """Part (d): min(walk through a minimum cover + (k - 1) dwells, C(Q) + k dwells), k the
    minimum cover of the cells' rows; with a private point of each member of the cover."""
    may = np.asarray(cells.may, dtype=bool)[:, keep]
    clo = np.asarray(cells.centres) - np.asarray(cells.half)
    chi = np.asarray(cells.centres) + np.asarray(cells.half)
    rows = may[may.any(axis=1)]
    if not rows.any(axis=0).all():
        return None
    sets = rows[unique_rows(rows)]
    res = solve_set_cover(_masks(sets[maximal_rows(sets)]), len(keep), node_budget=node_budget)
    if not res.optimal:
        return None
    k = len(res.chosen)
    vlo, vhi = lo.copy(), hi.copy()      # R_v lies in its box and in its cells' box
    for v in range(len(keep)):
        hit = may[:, v]
        vlo[v] = np.maximum(vlo[v], clo[hit].min(axis=0))
        vhi[v] = np.minimum(vhi[v], chi[hit].max(axis=0))
    cw = cover_walk(may, clo, chi, vlo, vhi, k, metric)
    if cw is None:
        return None
    S = cw[1]
    private = S & (S.sum(axis=0) == 1)
    witness = [int(np.argmax(row)) for row in private]
    return min(cw[0] + (k - 1) * dwell, walk + k * dwell), witness
