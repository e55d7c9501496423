"""What of a dwell the readings saw: the head in place, away, or not known (a lost reply).

:class:`Dweller` carries out the loop's dwells on its ticker and owns the
:class:`DwellWatch` of the dwell under way, which every tick's reading (``None`` for a
reply lost on the line) feeds: the time since the previous reading goes to what this one
shows - in place (both joints within the tolerance of the dwell's pose), away, or
missing. A dwell is credited when the readings showed the head in place for the policy's
``dwell_seen`` share of it and the latest one does too: a lost reply is a missing sample,
not a failed dwell, since the goal has not changed and nothing says the head moved. Only
when too little was seen does it go on, by the time still missing. On followed targets
(:mod:`.pursuit`) the pose in place is theirs at each reading. The dweller also measures
how far off its pose the head rests at the end of a credited dwell on a still pose
(:attr:`Dweller.rest_error`, the largest so far): a real servo stops short of its goal
by a few encoder steps, which a policy planning at the fovea's edge must allow for. docs/design.md
("Attention", "Faults") says why half is enough.
"""

from __future__ import annotations

import logging
from typing import Any

from ..faults import FaultMonitor
from .head import HeadReading
from .pursuit import Pursuit
from .ticker import Ticker

__all__ = ["DwellWatch", "Dweller"]

# One logger for the loop and its parts.
logger = logging.getLogger("attention.server")


class DwellWatch:
    """One dwell of ``length`` s from ``start`` at ``pose`` (pan, tilt), in place within
    ``tolerance`` rad; ``in_place`` says whether the reading it starts from showed the
    head there (a fresh one); with ``follow`` the pose is the followed targets' at each
    reading."""

    def __init__(self, start: float, length: float, pose: tuple[float, float],
                 tolerance: float, seen: float, *, in_place: bool = True,
                 follow: Pursuit | None = None):
        self.start = float(start)
        self.length = float(length)
        self.pose = pose
        self.tolerance = float(tolerance)
        self.need = float(seen) * self.length
        self.seen = 0.0          # s the readings showed the head in place
        self.away = 0.0          # s they showed it elsewhere
        self.missing = 0.0       # s of lost replies
        self.closed = bool(in_place)   # the latest reading showed the head in place
        self.offset = 0.0        # rad, the latest in-place reading's distance (either joint)
        self.follow = follow
        self._t = self.start

    def note(self, t: float, s: HeadReading | None) -> None:
        """The reading taken at ``t`` (``None``: its reply was lost) stands for the time
        since the previous one."""
        dt = max(0.0, t - self._t)
        self._t = max(self._t, t)
        if s is None:
            self.missing += dt
            self.closed = False
        elif self.in_place(s):
            self.seen += dt
            self.closed = True
        else:
            self.away += dt
            self.closed = False

    @property
    def followed(self) -> bool:
        """The pose in place is followed targets' (it moves), not a still one."""
        return self.follow is not None and self.follow.active

    def in_place(self, s: HeadReading) -> bool:
        pan, tilt = self.pose
        if self.followed:
            assert self.follow is not None
            pan, tilt = self.follow.reference(s.timestamp)[0]
        offset = max(abs(s.pan.position - pan), abs(s.tilt.position - tilt))
        if offset <= self.tolerance:
            self.offset = offset
            return True
        return False

    @property
    def enough(self) -> bool:
        """Seen in place for the share it needs, and at the latest reading."""
        return self.closed and self.seen >= self.need - 1e-9

    @property
    def shortfall(self) -> float:
        """Seconds of the head seen in place still needed."""
        return max(0.0, self.need - self.seen)


class Dweller:
    """Dwells waited on ``ticker`` (and ``clock``), in place within ``tolerance`` rad, by the
    share of ``faults``' policy (``dwell_seen``); extended dwells are counted there.
    ``rest_error`` (rad, at most ``tolerance``): how far off its goals the head is known to
    rest (e.g. from its servos' In-Position window); :attr:`rest_error` is the larger of it
    and the most a credited dwell on a still pose measured."""

    def __init__(self, ticker: Ticker, clock: Any, faults: FaultMonitor, *, tolerance: float,
                 rest_error: float = 0.0):
        if not 0 <= rest_error <= tolerance:
            raise ValueError(f"rest_error must lie in [0, {tolerance}] rad (the arrive "
                             f"tolerance: a head resting further off never dwells), got "
                             f"{rest_error!r}")
        self.ticker = ticker
        self.clock = clock
        self.faults = faults
        self.tolerance = float(tolerance)
        self.watch: DwellWatch | None = None     # the dwell under way
        self.rest_error = float(rest_error)

    def note(self, t: float, s: HeadReading | None) -> None:
        """A tick's reading (``None``: lost), for the dwell under way if there is one."""
        if self.watch is not None:
            self.watch.note(t, s)

    def dwell(self, length: float, pose: tuple[float, float], *, in_place: bool,
              follow: Pursuit | None = None) -> bool:
        """Dwell ``length`` s at ``pose``: True when the readings showed the head in place
        for the policy's share of it and at its end; else it goes on by the time still
        missing, up to one more ``length`` (or tick), and False if even then too little
        was seen. ``in_place``: the reading it starts from is fresh and shows the pose;
        ``follow``: the pursuit whose targets' pose is the one in place."""
        now = self.clock.now()
        tick = self.ticker.tick
        watch = DwellWatch(now, length, pose, self.tolerance, self.faults.policy.dwell_seen,
                           in_place=in_place, follow=follow)
        wait = self.ticker.wait_until
        self.watch = watch
        try:
            wait(now + length)
            if watch.enough:
                return self._rested(watch)
            self.faults.extended_dwells += 1
            limit = now + length + max(length, tick)
            while self.clock.now() < limit - 1e-12:
                if wait(min(limit, self.clock.now() + max(watch.shortfall, tick)),
                        lambda: watch.enough):
                    return self._rested(watch)
            logger.warning("the dwell at (%.3f, %.3f) saw the head in place for %.2f of "
                           "%.2f s (%.2f s of lost replies): nothing credited", pose[0],
                           pose[1], watch.seen, watch.seen + watch.away + watch.missing,
                           watch.missing)
            return False
        finally:
            self.watch = None

    def _rested(self, watch: DwellWatch) -> bool:
        """A credited dwell: note how far off a still pose the head rested at its end."""
        if not watch.followed:
            self.rest_error = max(self.rest_error, watch.offset)
        return True
