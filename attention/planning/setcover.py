"""Minimum set cover over small universes, as Python-int bitmasks.

:func:`solve_set_cover`: greedy, redundancy pruning and "two sets for one" swaps, then a
depth-first branch and bound seeded with that cover and stopped by a node budget, then
the swaps again if it was stopped. It prunes with :func:`packing_lower_bound`: elements no
candidate set holds two of need one set each; picking the element with the fewest
co-coverable ones first makes the packing larger and the bound stronger. It knows no
poses: ``fixations`` turns candidate poses into sets. :func:`enumerate_covers` lists the
irredundant covers up to a size, for choosing a cover together with its tour.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

__all__ = ["solve_set_cover", "packing_lower_bound", "greedy_cover", "swap_two_for_one",
           "enumerate_covers", "CoverResult"]


class CoverResult(NamedTuple):
    chosen: list[int]     # indices of the chosen sets
    optimal: bool         # proven minimum
    lower: int            # proven lower bound on the minimum cover size (= len(chosen) if optimal)


def _bits(mask: int):
    while mask:
        low = mask & -mask
        yield low.bit_length() - 1
        mask ^= low


def _co_cover(sets: Sequence[int], universe: int) -> list[int]:
    co = [0] * universe
    for s in sets:
        for e in _bits(s):
            co[e] |= s
    return co


def packing_lower_bound(uncovered: int, co: Sequence[int]) -> int:
    """Number of sets any cover of `uncovered` needs at least (see module docstring)."""
    count = 0
    rem = uncovered
    while rem:
        e = (rem & -rem).bit_length() - 1
        rem &= ~co[e]
        count += 1
    return count


def _relabel(sets: list[int], universe: int) -> list[int]:
    """The same sets with elements renumbered by increasing co-coverable count (the set
    indices, which the caller gets back, do not change)."""
    co = _co_cover(sets, universe)
    order = sorted(range(universe), key=lambda e: (co[e].bit_count(), e))
    rank = [0] * universe
    for r, e in enumerate(order):
        rank[e] = r
    out = []
    for s in sets:
        m = 0
        for e in _bits(s):
            m |= 1 << rank[e]
        out.append(m)
    return out


def greedy_cover(sets: Sequence[int], target: int) -> list[int]:
    """Classic greedy (most new elements first; ties to the lower index), then drop sets made
    redundant by later choices."""
    chosen: list[int] = []
    uncovered = target
    while uncovered:
        best, gain = -1, 0
        for i, s in enumerate(sets):
            g = (s & uncovered).bit_count()
            if g > gain:
                best, gain = i, g
        if best < 0:
            raise ValueError("some element is in no set")
        chosen.append(best)
        uncovered &= ~sets[best]
    # Redundancy: a set whose elements the others all cover can go (try smallest first).
    for i in sorted(chosen, key=lambda c: (sets[c] & target).bit_count()):
        rest = 0
        for j in chosen:
            if j != i:
                rest |= sets[j]
        if target & ~rest == 0:
            chosen.remove(i)
    return chosen


def swap_two_for_one(sets: Sequence[int], chosen: Sequence[int], target: int) -> list[int]:
    """Local improvement: while some pair of chosen sets can be replaced by ONE set that
    covers what only they cover, do it (each swap saves a fixation)."""
    chosen = list(chosen)
    improved = True
    while improved and len(chosen) > 1:
        improved = False
        for a in range(len(chosen)):
            for b in range(a + 1, len(chosen)):
                rest = 0
                for c, idx in enumerate(chosen):
                    if c != a and c != b:
                        rest |= sets[idx]
                need = target & ~rest
                hit = next((i for i, s in enumerate(sets) if need & ~s == 0), None)
                if hit is not None:
                    chosen = [x for c, x in enumerate(chosen) if c not in (a, b)] + [hit]
                    improved = True
                    break
            if improved:
                break
    return chosen


@dataclass
class SearchState:
    """A branch and bound's running state: the best solution so far, nodes used, stopped."""

    best: list[int]
    nodes: int = 0
    aborted: bool = False

    def spend(self, budget: int) -> bool:
        """Count one node; False once the search was stopped or has used ``budget`` nodes."""
        if self.aborted:
            return False
        self.nodes += 1
        if self.nodes > budget:
            self.aborted = True
        return not self.aborted


def solve_set_cover(sets: Sequence[int], universe: int, *, node_budget: int = 20000
                    ) -> CoverResult:
    """Minimum cover of {0..universe-1} by `sets`.

    Exact when the branch and bound finishes within `node_budget` nodes (always for the small
    components of attention scenes); otherwise the best cover found, never worse than greedy.
    """
    target = (1 << universe) - 1
    if universe == 0:
        return CoverResult([], True, 0)
    sets = _relabel(list(sets), universe)
    best = greedy_cover(sets, target)
    co = _co_cover(sets, universe)
    root_lb = packing_lower_bound(target, co)
    if len(best) <= root_lb:
        return CoverResult(best, True, len(best))
    best = swap_two_for_one(sets, best, target)
    if len(best) <= root_lb:
        return CoverResult(best, True, len(best))
    # For each element, the sets containing it, biggest first (good covers found early).
    holders: list[list[int]] = [[] for _ in range(universe)]
    for i in sorted(range(len(sets)), key=lambda i: -sets[i].bit_count()):
        for e in _bits(sets[i]):
            holders[e].append(i)
    max_size = max(s.bit_count() for s in sets)
    state = SearchState(list(best))

    def search(uncovered: int, chosen: list[int]) -> None:
        if not state.spend(node_budget):
            return
        if not uncovered:
            if len(chosen) < len(state.best):
                state.best = list(chosen)
            return
        need = max(packing_lower_bound(uncovered, co),
                   -(-uncovered.bit_count() // max_size))
        if len(chosen) + need >= len(state.best):
            return
        # Branch on the uncovered element with the fewest holders: every cover contains one.
        options: list[int] | None = None
        for e in _bits(uncovered):
            h = holders[e]
            if options is None or len(h) < len(options):
                options = h
                if len(h) == 1:
                    break
        assert options is not None      # uncovered is not empty
        ranked = sorted(options, key=lambda i: -(sets[i] & uncovered).bit_count())
        seen_gain = set()
        for i in ranked:
            gain = sets[i] & uncovered
            if gain in seen_gain:        # same effect as a sibling already explored
                continue
            seen_gain.add(gain)
            chosen.append(i)
            search(uncovered & ~sets[i], chosen)
            chosen.pop()

    search(target, [])
    best = state.best
    if state.aborted:
        return CoverResult(swap_two_for_one(sets, best, target), False, root_lb)
    return CoverResult(best, True, len(best))


def enumerate_covers(sets: Sequence[int], universe: int, *, size: int, extra: int = 1,
                     limit: int = 32, node_budget: int = 20000) -> list[list[int]]:
    """Irredundant covers of {0..universe-1} with at most ``size + extra`` sets, each once
    (sorted by size; at most ``limit``). ``size`` is the minimum (or the best known) cover
    size. Branches on the lowest uncovered element; a sibling's holder is forbidden in the
    later branches, so no cover is found twice. Stops at ``node_budget`` nodes."""
    target = (1 << universe) - 1
    if universe == 0:
        return [[]]
    top = size + extra
    co = _co_cover(sets, universe)
    holders: list[list[int]] = [[] for _ in range(universe)]
    for i in sorted(range(len(sets)), key=lambda i: -sets[i].bit_count()):
        for e in _bits(sets[i]):
            holders[e].append(i)
    found: list[list[int]] = []
    state = SearchState([], 0, False)

    def irredundant(chosen: list[int]) -> bool:
        for a in chosen:
            rest = 0
            for b in chosen:
                if b != a:
                    rest |= sets[b]
            if target & ~rest == 0:
                return False
        return True

    def search(uncovered: int, chosen: list[int], forbidden: set[int]) -> None:
        if not state.spend(node_budget):
            return
        if not uncovered:
            if irredundant(chosen):
                found.append(sorted(chosen))
            return
        if len(chosen) + packing_lower_bound(uncovered, co) > top:
            return
        e = (uncovered & -uncovered).bit_length() - 1
        banned = set(forbidden)
        for h in holders[e]:
            if h in banned:
                continue
            chosen.append(h)
            search(uncovered & ~sets[h], chosen, banned)
            chosen.pop()
            banned.add(h)

    search(target, [], set())
    found.sort(key=len)
    return found[:limit]
