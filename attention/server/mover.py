"""How the attention server moves the head: command a move, wait for it, check it arrived.

:class:`Mover` commands ``head.move_to``, waits until the arrival time it returns (the
servo profile's prediction), then checks arrival against the measured state: both joints
within ``arrive_tolerance`` of the goal and slower than ``settle_velocity``. It keeps
waiting until a watchdog deadline (``watchdog_s``, or ``watchdog_factor`` of the move's
predicted time if longer) and reports a head that never arrives (to the listeners, and
to the :class:`attention.server.blocker.Blocker`, which blocks a target behind a stop the
head keeps stalling against). A reply lost during the move is a missing sample: the move
goes on and the next reading decides; only a reading of this tick counts as arrived. A
move to targets the :class:`attention.server.pursuit.Pursuit` follows starts towards where
they will be when the head gets there, the pursuit re-aims it every tick, and it has
arrived when the head is within ``arrive_tolerance`` of the targets' pose at the reading
and each joint's velocity within ``settle_velocity`` of theirs. It remembers the latest move's goal and targets for the fault rider, which blocks them after
an overload.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from neck_driver.errors import LimitError

from .blocker import Blocker
from .head import Head
from .pursuit import Pursuit
from .reader import HeadReader
from .ticker import Ticker

__all__ = ["Mover"]

# One logger for the loop and its parts.
logger = logging.getLogger("attention.server")


class Mover:
    """Moves of ``head``, waited for on ``ticker``, checked on ``reader``'s latest reading,
    failed arrivals told to ``blocker``; ``emit(name, *args)`` reaches the listeners."""

    def __init__(self, head: Head, reader: HeadReader, ticker: Ticker, blocker: Blocker,
                 clock: Any, emit: Callable[..., None], *, arrive_tolerance: float,
                 settle_velocity: float, watchdog_s: float, watchdog_factor: float):
        self.head = head
        self.reader = reader
        self.ticker = ticker
        self.blocker = blocker
        self.clock = clock
        self._emit = emit
        self.arrive_tolerance = float(arrive_tolerance)
        self.settle_velocity = float(settle_velocity)
        self.watchdog_s = float(watchdog_s)
        self.watchdog_factor = float(watchdog_factor)
        self.watchdog_events = 0
        # The latest move's (targets, pan, tilt), until the fault rider takes it.
        self._last: tuple[tuple[str, ...], float, float] | None = None

    def arrived(self, pan: float, tilt: float) -> bool:
        """The latest reading is from this tick (not a lost one's predecessor), at (pan,
        tilt) and still."""
        s = self.reader.latest
        tol, vmax = self.arrive_tolerance, self.settle_velocity
        return (s is not None and self.reader.fresh and abs(s.pan.position - pan) <= tol
                and abs(s.tilt.position - tilt) <= tol
                and abs(s.pan.velocity) < vmax and abs(s.tilt.velocity) < vmax)

    def on_target(self, follow: Pursuit) -> bool:
        """The latest reading is from this tick and shows the head on the followed targets:
        within ``arrive_tolerance`` of their pose at the reading, at their rate (within
        ``settle_velocity`` and the swing a tick of full acceleration gives): a static
        target's arrival, moving along."""
        s = self.reader.latest
        if s is None or not self.reader.fresh or not follow.active:
            return False
        pose, rate = follow.reference(s.timestamp)
        tol, vmax = self.arrive_tolerance, self.settle_velocity + follow.ripple_velocity
        return (abs(s.pan.position - pose[0]) <= tol and abs(s.tilt.position - pose[1]) <= tol
                and abs(s.pan.velocity - rate[0]) < vmax
                and abs(s.tilt.velocity - rate[1]) < vmax)

    def near(self, pan: float, tilt: float) -> bool:
        """The latest reading's pose is within ``arrive_tolerance`` of (pan, tilt)."""
        s = self.reader.latest
        tol = self.arrive_tolerance
        return s is not None and abs(s.pan.position - pan) <= tol \
            and abs(s.tilt.position - tilt) <= tol

    def move(self, pan: float, tilt: float, velocity: float | None = None,
             targets: tuple[str, ...] = (), follow: Pursuit | None = None) -> bool:
        """Command a move (for ``targets``; ``follow``: the pursuit that follows them) and
        wait for it; False (and a watchdog report) if it never arrives, or if the head
        refused the goal."""
        t0 = self.clock.now()
        chasing = follow is not None and follow.active
        if chasing:
            assert follow is not None
            pan, tilt = self._intercept(follow, t0)
        self._last = (targets, pan, tilt)
        try:
            arrival = float(self.head.move_to(pan, tilt, velocity=velocity))
        except LimitError as exc:
            logger.warning("move to (%.3f, %.3f) refused: %s", pan, tilt, exc)
            return False
        self._emit("on_move", targets, (pan, tilt), arrival, t0)
        deadline = arrival + max(self.watchdog_s, self.watchdog_factor * (arrival - t0))

        def there() -> bool:
            if follow is not None and follow.active:
                return self.on_target(follow)
            return self.arrived(pan, tilt)

        if not chasing:
            started = (lambda: follow.active) if follow is not None else None
            if self.ticker.wait_until(arrival, started) and follow is not None:
                # The watched targets were seen moving: chase them from here, honestly
                # timed from here (the pursuit re-aims every tick).
                now = self.clock.now()
                eta = self._intercept_time(follow, now)
                deadline = max(deadline, now + eta + max(self.watchdog_s,
                                                          self.watchdog_factor * eta))
        if there() or self.ticker.wait_until(deadline, there):
            self.blocker.arrived(pan, tilt)
            return True
        self.watchdog_events += 1
        now = self.clock.now()
        logger.warning("head did not reach (%.3f, %.3f) by %.3f s", pan, tilt,
                       self.ticker.run_time(deadline))
        self._emit("on_watchdog", (pan, tilt), self.reader.latest, now)
        self.blocker.failed_arrival(targets, pan, tilt, self.reader.latest, now)
        return False

    def idle(self, rest: tuple[float, float] | None, idle_s: float) -> None:
        """Nothing to look at: go to ``rest`` (``None``: stay), else wait ``idle_s``."""
        if rest is not None and self.reader.latest is not None:
            pan, tilt = rest
            if not self.near(pan, tilt):
                self.move(pan, tilt)
                return
        self.ticker.wait_until(self.clock.now() + idle_s)

    def _intercept(self, follow: Pursuit, t: float) -> tuple[float, float]:
        s = self.reader.latest
        if s is None:
            here = follow.reference(t)[0]
            return follow.intercept(t, (float(here[0]), float(here[1])))
        return follow.intercept(t, (s.pan.position, s.tilt.position))

    def _intercept_time(self, follow: Pursuit, t: float) -> float:
        """Seconds the head needs from its latest reading to where it meets the targets."""
        s = self.reader.latest
        goal = self._intercept(follow, t)
        if s is None:
            return 0.0
        return follow.move_seconds((s.pan.position, s.tilt.position), goal)

    def take_last_move(self) -> tuple[tuple[str, ...], float, float] | None:
        """The latest move's (targets, pan, tilt), once (``None`` after that)."""
        last, self._last = self._last, None
        return last

    def settle(self, timeout: float = 1.0) -> None:
        """Hold, and wait (bounded) until both joints are still for two ticks.

        After a fault the head may be mid-move, and a goal sent then is re-planned by the
        servo from its present velocity with the new move's acceleration - which the
        two-joint plan may have scaled far down for the shorter joint: a long overshoot.
        """
        self.head.stop()
        since: list[float] = []
        tick = self.ticker.tick

        def still() -> bool:
            # Still for a few ticks: the velocity also passes zero while the servo swings
            # back to the held goal.
            s = self.reader.latest
            assert s is not None
            if not self.reader.fresh:
                return False          # a lost reply says nothing either way
            if s.moving or s.pan.velocity != 0.0 or s.tilt.velocity != 0.0:
                since.clear()
                return False
            since.append(s.timestamp)
            return s.timestamp - since[0] >= 2 * tick - 1e-9

        self.ticker.wait_until(self.clock.now() + timeout, still)
