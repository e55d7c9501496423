"""How the attention server waits: through the clock, in ticks, until the run's end.

A :class:`Ticker` wait sleeps in steps of at most ``tick`` seconds, ends exactly at its own
deadline, wakes exactly when a hook's ``next_due()`` says it has work (a scenario event),
and after every step runs the tick hooks and then the server's per-tick step. It holds
the run's start (:meth:`Ticker.run_time`: what logs print) and end time and the stop
request; reaching the end or a stop inside a wait raises :class:`Deadline`, so the run
unwinds from whatever it waited in. The rule: never spin -
every wait passes simulated or real time through ``clock.sleep``.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["Deadline", "Ticker"]


class Deadline(Exception):
    """The run's end time was reached inside a wait."""


class Ticker:
    """Waits on ``clock`` in ticks of at most ``tick`` s; calls ``on_tick(now)`` after each,
    once the hooks ran."""

    def __init__(self, clock: Any, tick: float, on_tick: Callable[[float], None]):
        self.clock = clock
        self.tick = float(tick)
        self.hooks: list[Callable[[float], None]] = []
        self.deadline = math.inf     # the run's end time (inf: no run, waits are unbounded)
        self.t0 = clock.now()        # the run's start (the server's start() sets it)
        # An Event, so that request_stop() is safe from any thread; it stays set.
        self.stop = threading.Event()
        self._on_tick = on_tick

    def run_time(self, t: float) -> float:
        """Clock time ``t`` as seconds since the run started (a real clock's raw value is
        the host's uptime, which says nothing to a reader of the log)."""
        return t - self.t0

    def run_hooks(self, now: float) -> None:
        for hook in self.hooks:
            hook(now)

    def wait_until(self, t_end: float, until: Callable[[], bool] | None = None) -> bool:
        """Sleep in ticks until ``t_end`` (or until ``until()`` holds after a tick): True if
        ``until()`` held. Raises :class:`Deadline` at the run's end time or a stop request."""
        clock = self.clock
        while True:
            now = clock.now()
            if now >= self.deadline - 1e-12 or self.stop.is_set():
                raise Deadline
            if now >= t_end - 1e-12:
                return False
            step = min(self.tick, t_end - now, self.deadline - now)
            # A hook may say when it next has work (a scenario event): wake up exactly then.
            for hook in self.hooks:
                due = getattr(hook, "next_due", None)
                t_due = due() if due is not None else math.inf
                if now + 1e-12 < t_due < now + step:
                    step = t_due - now
            clock.sleep(step)
            now = clock.now()
            self.run_hooks(now)
            self._on_tick(now)
            if until is not None and until():
                return True

    def bare_tick(self) -> float:
        """Sleep one tick (at most to the run's end time) and run the hooks, without the
        per-tick step: for a caller that reads the head its own way (a head that does not
        answer). Returns the time; raises :class:`Deadline` like :meth:`wait_until`."""
        clock = self.clock
        now = clock.now()
        if now >= self.deadline - 1e-12 or self.stop.is_set():
            raise Deadline
        clock.sleep(min(self.tick, self.deadline - now))
        now = clock.now()
        self.run_hooks(now)
        return now
