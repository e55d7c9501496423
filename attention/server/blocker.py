"""When the attention server stops trying a target: a stop the head keeps meeting.

:class:`Blocker` decides when the head has met a hard stop and blocks what lies behind it
(through :class:`attention.server.reach.Reach`, for the fault policy's ``blocked_s``). The
evidence is one: a joint seen *stalled short of its goal under load* - slower than the
settle velocity, farther from the goal than the arrival tolerance, its load at least the
policy's ``stall_load`` (a head whose readings carry no load counts a still joint short
of its goal). It blocks after an overload recovery whose joint was stalled so just before
the alert, and after ``stall_arrivals`` moves that ended stalled against the same stop
(same joint, side and position) - the stall that never overloads because every new goal
restarts the servo's overload timer. What it blocks: the move's targets, and every point
beyond where the joint stopped. It owns the stalls seen and not yet acted on.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..faults import FaultMonitor
from .head import HeadReading
from .reach import BLOCKED, STALLED, Reach
from .store import PointStore

__all__ = ["Blocker", "Stall"]

# One logger for the loop and its parts.
logger = logging.getLogger("attention.server")


@dataclass(frozen=True)
class Stall:
    """A joint stopped at ``position`` short of its goal, which lies on ``side`` (+1/-1)."""

    joint: str
    position: float
    side: float
    time: float


class Blocker:
    """Blocks of ``store``'s points in ``reach`` by the policy of ``faults``; a joint is
    in place within ``arrive_tolerance`` rad and still below ``settle_velocity`` rad/s;
    ``run_time(t)`` turns clock times into run times for the log; ``emit(name, *args)``
    reaches the listeners."""

    def __init__(self, store: PointStore, reach: Reach, faults: FaultMonitor,
                 emit: Callable[..., None], run_time: Callable[[float], float], *,
                 arrive_tolerance: float, settle_velocity: float):
        self.store = store
        self.reach = reach
        self.faults = faults
        self._emit = emit
        self._run_time = run_time
        self.arrive_tolerance = float(arrive_tolerance)
        self.settle_velocity = float(settle_velocity)
        self._stalls: list[Stall] = []    # stalls against a stop, not yet blocked

    def stalled(self, s: HeadReading | None, pan: float, tilt: float,
                joint: str | None = None) -> Stall | None:
        """The joint of ``s`` (or ``joint``) stalled short of (pan, tilt) under load; of
        both, the one farther from its goal."""
        if s is None:
            return None
        best: tuple[float, str, float] | None = None    # (gap, joint, position)
        for name, goal in (("pan", pan), ("tilt", tilt)):
            if joint is not None and name != joint:
                continue
            j = s.joint(name)
            gap = goal - j.position
            load = getattr(j, "load", None)
            if (abs(gap) > self.arrive_tolerance and abs(j.velocity) < self.settle_velocity
                    and (load is None or abs(load) >= self.faults.policy.stall_load)
                    and (best is None or abs(gap) > abs(best[0]))):
                best = (gap, name, j.position)
        if best is None:
            return None
        gap, name, position = best
        return Stall(name, position, math.copysign(1.0, gap), s.timestamp)

    def failed_arrival(self, targets: Sequence[str], pan: float, tilt: float,
                       s: HeadReading | None, now: float) -> None:
        """A move to (pan, tilt) for ``targets`` never arrived (watchdog): if it ended
        stalled, and that stop stalled ``stall_arrivals`` moves, block behind it."""
        stall = self.stalled(s, pan, tilt)
        if stall is None:
            return
        self.faults.stalls += 1
        cool = self.faults.policy.blocked_s
        self._stalls = [p for p in self._stalls if now - p.time < cool]
        same = [p for p in self._stalls if p.joint == stall.joint and p.side == stall.side
                and abs(p.position - stall.position) <= 2 * self.arrive_tolerance]
        if len(same) + 1 < self.faults.policy.stall_arrivals:
            self._stalls.append(stall)
            logger.warning("the %s joint stalled at %+.3f rad short of its goal at %.3f s "
                           "(%d of %d before its targets are blocked)", stall.joint,
                           stall.position, self._run_time(now), len(same) + 1,
                           self.faults.policy.stall_arrivals)
            return
        self._stalls = [p for p in self._stalls if p not in same]
        self._block(targets, stall, now, STALLED)

    def arrived(self, pan: float, tilt: float) -> None:
        """The head arrived at (pan, tilt): no stop lies before it, so the stalls it went
        past are forgotten."""
        goal = {"pan": pan, "tilt": tilt}
        tol = self.arrive_tolerance
        self._stalls = [p for p in self._stalls
                        if not p.side * (goal[p.joint] - p.position) > tol]

    def after_overload(self, joint: str | None, before: HeadReading | None,
                       moved: tuple[tuple[str, ...], float, float] | None, now: float) -> None:
        """After an overload recovery of ``joint``: block behind the stop if the reading
        ``before`` the alert showed the joint stalled short of the latest move's goal
        (``moved``: targets, pan, tilt). An overload with the joint at its goal or moving
        freely says nothing of where the targets are, and blocks nothing."""
        if moved is None or joint not in ("pan", "tilt"):
            return
        targets, pan, tilt = moved
        stall = self.stalled(before, pan, tilt, joint)
        if stall is None:
            logger.info("the %s overload came with the joint not stalled short of its "
                        "goal: nothing is blocked", joint)
            return
        self._block(targets, stall, now, BLOCKED)

    def _block(self, targets: Sequence[str], stall: Stall, now: float, reason: str) -> None:
        cool = self.faults.policy.blocked_s
        if not cool > 0:
            return
        ids = [pid for pid in targets if self.store.index(pid) is not None]
        until = now + cool
        self.reach.block(until, ids, stall.joint, stall.side, stall.position, now, reason)
        self.faults.blocked += 1
        logger.warning("%s on the way to %s at %.3f s: blocked with every point beyond %s "
                       "%+.3f rad for %g s (a hard stop?); the loop goes on with the other "
                       "points", reason, ", ".join(ids) or "the goal", self._run_time(now),
                       stall.joint, stall.position, cool)
        info: dict[str, Any] = {"ids": ids, "until": until, "reason": reason,
                                "joint": stall.joint, "beyond": stall.position,
                                "side": stall.side}
        self._emit("on_fault", "blocked", info, now)
