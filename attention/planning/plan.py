"""The planner's results: `Fixation`, `Plan` (what `CoveragePlanner.update` returns) and
`Target` (what `CoveragePlanner.next_fixation` returns), as plain frozen records.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Fixation", "Plan", "Target"]


@dataclass(frozen=True)
class Fixation:
    """key: stable across repairs. pose: (pan, tilt). point_ids: the points this fixation is
    credited with by the tour. holds: every current point its fovea holds (run-time credit)."""

    key: int
    pose: tuple[float, float]
    point_ids: tuple[str, ...]
    holds: tuple[str, ...]


@dataclass(frozen=True)
class Plan:
    """fixations in tour order (walked cyclically, always in this direction); legs_s[i] is
    the move time from fixation i to i + 1 (the last to the first); cycle_time_s = sum of
    legs + len(fixations) * dwell_s; unreachable: ids no pose within the limits holds;
    rebuilt: this plan came from a full build rather than a repair."""

    fixations: tuple[Fixation, ...]
    legs_s: tuple[float, ...]
    dwell_s: float
    cycle_time_s: float
    unreachable: tuple[str, ...]
    rebuilt: bool

    @property
    def max_gap_s(self) -> float:
        """Largest gap (end of a crediting dwell to the start of the next) of a point credited
        once per cycle: the cycle time minus one dwell."""
        return max(0.0, self.cycle_time_s - self.dwell_s) if self.fixations else 0.0

    @property
    def order(self) -> tuple[int, ...]:
        return tuple(f.key for f in self.fixations)


@dataclass(frozen=True)
class Target:
    """Where to look next: the fixation, the aimed pose (moving points predicted), the
    predicted move time from the current pose, the points this visit credits, the cycle."""

    fixation: Fixation
    pose: tuple[float, float]
    move_time_s: float
    credit: tuple[str, ...]
    cycle: int
