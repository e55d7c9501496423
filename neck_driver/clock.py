"""Clocks: the one seam through which every component waits and timestamps.

A real clock sleeps; a simulated one advances at once when slept on, and the emulator's
motion reads the same clock, so a two-minute experiment runs in well under a second,
deterministically. Components call ``now()`` and ``sleep()``, nothing else.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """What components need of time: seconds since an arbitrary epoch, and a way to wait."""

    def now(self) -> float: ...

    def sleep(self, seconds: float) -> None: ...


class RealClock:
    """Wall time on ``time.monotonic``; ``sleep`` really sleeps."""

    simulated = False

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            time.sleep(seconds)


class SimClock:
    """Simulated time: ``sleep`` and ``advance`` move time forward at once.

    Thread-safe: the emulator may read it from a serving thread while the driver advances it.
    """

    simulated = True

    def __init__(self, start: float = 0.0):
        self._t = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._t

    def sleep(self, seconds: float) -> None:
        if seconds > 0:
            self.advance(seconds)

    def advance(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError(f"cannot advance a clock by a negative time ({seconds} s)")
        with self._lock:
            self._t += seconds

    def set(self, t: float) -> None:
        """Jump to ``t`` (never backwards)."""
        with self._lock:
            if t < self._t:
                raise ValueError(f"cannot move a clock backwards from {self._t} to {t}")
            self._t = float(t)


def default_clock() -> RealClock:
    return RealClock()
