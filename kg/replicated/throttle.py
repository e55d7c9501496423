"""Log lines about peers' bad input, at most one per peer per interval.

A peer can send a malformed message or query as often as it likes; the replica must say
so without letting it fill the log. :class:`LogThrottle` writes the first line for a key
at once, counts the rest, and writes the next line (with that count) once the interval has
passed; it also caps the lines per interval over all keys, so a peer that changes its
name every message gains nothing.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

__all__ = ["LogThrottle", "INTERVAL_S", "MAX_KEYS", "MAX_LINE"]

INTERVAL_S = 60.0   # one line per key per minute
MAX_KEYS = 10       # lines per interval over all keys
MAX_LINE = 300      # characters of the reason a line quotes


class LogThrottle:
    """``warn(key, what, reason)`` logs ``what`` from ``key`` on ``logger`` at WARNING,
    throttled as the module docstring says. ``clock`` (seconds) is injectable."""

    def __init__(self, logger: logging.Logger, *, interval: float = INTERVAL_S,
                 max_keys: int = MAX_KEYS, clock: Callable[[], float] = time.monotonic):
        self._logger = logger
        self._interval = interval
        self._max_keys = max_keys
        self._clock = clock
        self._last: dict[str, float] = {}      # key -> when its last line was written
        self._held: dict[str, int] = {}        # key -> events not written since its line
        self._others = 0                       # events held back by the cap on all keys
        self._window = -float("inf")           # start of the interval the cap counts in
        self._lines = 0
        self._lock = threading.Lock()  # Zenoh calls in on several threads

    def warn(self, key: str, what: str, reason: object, *, exc_info: bool = False) -> bool:
        """Log (or count) one event; True if a line was written."""
        with self._lock:
            line = self._admit(key)
        if line is None:
            return False
        text = str(reason)
        if len(text) > MAX_LINE:
            text = text[:MAX_LINE - 3] + "..."
        tail = f" (and {line} more held back since the last report)" if line else ""
        self._logger.warning("%s from %s: %s%s", what, key, text, tail, exc_info=exc_info)
        return True

    def _admit(self, key: str) -> int | None:
        """None to stay quiet, else how many events were held back before this line."""
        now = self._clock()
        if now - self._window >= self._interval:
            self._window, self._lines = now, 0
            # Bounded memory: a key quiet for ten intervals is forgotten with its count.
            stale = [k for k, t in self._last.items() if now - t >= 10 * self._interval]
            for k in stale:
                del self._last[k]
                self._held.pop(k, None)
        last = self._last.get(key)
        if last is not None and now - last < self._interval:
            self._held[key] = self._held.get(key, 0) + 1
            return None
        if self._lines >= self._max_keys:
            self._others += 1  # not per key: a peer could make up a new name each time
            return None
        self._last[key] = now
        self._lines += 1
        more = self._held.pop(key, 0) + self._others
        self._others = 0
        return more
