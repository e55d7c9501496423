"""The fairness cursor: where the cyclic walk over a tour is, and who was credited this cycle.

The rule (the paper's fairness: within a cycle no point is credited twice before every
point was once): walk the tour cyclically from the successor of the last fixation
returned and take the first fixation with a point not yet credited this cycle; when none
has one, a new cycle starts. A point that appears mid-cycle is due in the current cycle;
one that disappears is forgotten; when the last fixation returned is spliced out, the walk
continues with its old successor. It knows no poses: the planner passes the tour (fixation
keys) and each fixation's point ids.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence

__all__ = ["Cursor"]


class Cursor:
    def __init__(self) -> None:
        self.last: int | None = None
        self.done: set[str] = set()
        self.cycle = 0

    def next(self, tour: Sequence[int], ids_of: Callable[[int], Sequence[str]],
             start: int = 0) -> tuple[int, tuple[str, ...]]:
        """(key, credited ids) of the next fixation. `start`: tour position to begin at when
        there is no last fixation (e.g. the one nearest to the head)."""
        if not tour:
            raise ValueError("empty tour")
        tour = list(tour)
        if self.last is None or self.last not in tour:
            walk = tour[start:] + tour[:start]
        else:
            p = tour.index(self.last)
            walk = tour[p + 1:] + tour[:p + 1]
        pick = next((k for k in walk if any(pid not in self.done for pid in ids_of(k))), None)
        if pick is None:
            self.done = set()
            self.cycle += 1
            pick = walk[0]
        credit = tuple(sorted(pid for pid in ids_of(pick) if pid not in self.done))
        self.done.update(credit)
        self.last = pick
        return pick, credit

    def spliced(self, tour: list[int], key: int) -> None:
        """Remove `key` from `tour` (in place) and keep the walk's place."""
        i = tour.index(key)
        pred = tour[i - 1] if len(tour) > 1 else None
        tour.pop(i)
        if self.last == key:
            self.last = pred

    def forget(self, ids: Iterable[str]) -> None:
        self.done.difference_update(ids)

    def keep_only(self, ids: Iterable[str]) -> None:
        self.done.intersection_update(ids)

    def mark(self, ids: Iterable[str]) -> None:
        self.done.update(ids)
