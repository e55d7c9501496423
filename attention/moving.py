"""How the attention server moves the head: command a move, wait for it, check it arrived.

Owns :class:`Moving`, the part of :class:`attention.server.AttentionServer` that commands
``neck.move_to`` and waits until the arrival time it returns (the servo profile's
prediction), checks arrival against the measured state (both joints within
``arrive_tolerance`` of the goal and slower than ``settle_velocity``), keeps waiting until
a watchdog deadline (``watchdog_s``, or ``watchdog_factor`` of the move's predicted time if
longer) and reports a head that never arrives (``on_watchdog``, ``watchdog_events``); it
remembers the latest move's goal and targets (the fault riding blocks them after an
overload), and holds the head still after a fault (:meth:`Moving._settle`).

It does not choose the goal (the policies), credit anything (the server, only when a move
arrived), or know how a wait ticks (:mod:`attention.waiting`). A mixin rather than a
collaborator: it acts on the loop's shared state (the latest sample, the run's waits), which
the server owns.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from neck_driver.errors import LimitError

__all__ = ["Moving"]

# The server's logger: its records keep the name they had before this module was split off.
logger = logging.getLogger("attention.server")


class Moving:
    """Moves and arrival checks; mixed into :class:`attention.server.AttentionServer`."""

    # Provided by the server: the head, the clock, the tolerances and the loop's state.
    neck: Any
    clock: Any
    tick: float
    arrive_tolerance: float
    settle_velocity: float
    watchdog_s: float
    watchdog_factor: float
    watchdog_events: int
    _state: Any                                                  # the latest state read
    _moved_for: tuple[tuple[str, ...], float, float] | None      # (targets, pan, tilt)
    _wait_until: Callable[..., bool]
    _emit: Callable[..., None]

    def _arrived(self, pan: float, tilt: float) -> bool:
        s = self._state
        tol, vmax = self.arrive_tolerance, self.settle_velocity
        return (abs(s.pan.position - pan) <= tol and abs(s.tilt.position - tilt) <= tol
                and abs(s.pan.velocity) < vmax and abs(s.tilt.velocity) < vmax)

    def _move(self, pan: float, tilt: float, velocity: float | None = None,
              targets: tuple[str, ...] = ()) -> bool:
        """Command a move (for ``targets``) and wait for it; False (and a watchdog report)
        if it never arrives."""
        t0 = self.clock.now()
        self._moved_for = (targets, pan, tilt)
        try:
            arrival = float(self.neck.move_to(pan, tilt, velocity=velocity))
        except LimitError as exc:
            logger.warning("move to (%.3f, %.3f) refused: %s", pan, tilt, exc)
            return False
        self._wait_until(arrival)
        if self._arrived(pan, tilt):
            return True
        deadline = arrival + max(self.watchdog_s, self.watchdog_factor * (arrival - t0))
        if self._wait_until(deadline, lambda: self._arrived(pan, tilt)):
            return True
        self.watchdog_events += 1
        logger.warning("head did not reach (%.3f, %.3f) by %.3f s", pan, tilt, deadline)
        self._emit("on_watchdog", (pan, tilt), self._state, self.clock.now())
        return False

    def _settle(self, timeout: float = 1.0) -> None:
        """Hold, and wait (bounded) until both joints are still. After a fault the head may
        be mid-move, and a goal sent then is re-planned by the servo from its present
        velocity with the new move's acceleration - which the two-joint plan may have scaled
        far down for the shorter joint: a long overshoot."""
        self.neck.stop()
        since: list[float] = []

        def still() -> bool:
            # Still for a few ticks: the velocity also passes zero while the servo swings
            # back to the held goal.
            s = self._state
            if s.moving or s.pan.velocity != 0.0 or s.tilt.velocity != 0.0:
                since.clear()
                return False
            since.append(s.timestamp)
            return s.timestamp - since[0] >= 2 * self.tick - 1e-9

        self._wait_until(self.clock.now() + timeout, still)
