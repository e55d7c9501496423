"""The host's receive side of the emulated line: replies in flight and bytes readable now.

A reply is queued whole with the bus-clock time it becomes readable; ``receive`` follows
pyserial's ``timeout`` semantics on that clock. Under a simulated clock a wait never
sleeps: the clock jumps to the next ready time, or by the whole timeout when nothing more
arrives in it. The caller holds the bus lock; ``cond`` is a condition on that lock.
"""

from __future__ import annotations

import threading
from typing import Protocol, cast

from neck_driver.clock import Clock


class _Settable(Protocol):
    def now(self) -> float: ...

    def set(self, t: float) -> None: ...


class ReplyQueue:
    """Replies in ready-time order and the bytes already readable."""

    def __init__(self, clock: Clock, cond: threading.Condition):
        self.clock = clock
        self.simulated = bool(getattr(clock, "simulated", False))
        self._cond = cond
        self._pending: list[tuple[float, bytes]] = []   # (ready time, bytes), in time order
        self._ready = bytearray()

    def push(self, ready: float, packet: bytes) -> None:
        pending = self._pending
        pending.append((ready, packet))
        if len(pending) > 1 and pending[-2][0] > ready:
            pending.sort(key=lambda item: item[0])

    def pending(self) -> int:
        return len(self._pending)

    def notify(self) -> None:
        self._cond.notify_all()

    def _collect(self, now: float) -> None:
        pending = self._pending
        if pending and pending[0][0] <= now:
            n = 0
            for ready, data in pending:
                if ready > now:
                    break
                self._ready += data
                n += 1
            del pending[:n]

    def next_ready_at(self) -> float | None:
        return self._pending[0][0] if self._pending else None

    def take_ready(self) -> bytes:
        self._collect(self.clock.now())
        out = bytes(self._ready)
        self._ready.clear()
        return out

    def in_waiting(self) -> int:
        self._collect(self.clock.now())
        return len(self._ready)

    def discard(self) -> None:
        self._collect(self.clock.now())
        self._ready.clear()

    def receive(self, size: int, timeout: float | None) -> bytes:
        now = self.clock.now()
        self._collect(now)
        ready = self._ready
        if len(ready) < size and timeout != 0:
            deadline = None if timeout is None else now + timeout
            if self.simulated:
                self._sim_wait(cast(_Settable, self.clock), size, deadline)
            else:
                self._real_wait(size, deadline)
        out = bytes(ready[:size])
        del ready[:size]
        return out

    def _sim_wait(self, clock: _Settable, size: int, deadline: float | None) -> None:
        while len(self._ready) < size:
            nxt = self._pending[0][0] if self._pending else None
            if nxt is None or (deadline is not None and nxt > deadline):
                if deadline is not None and deadline > clock.now():
                    clock.set(deadline)
                return
            if nxt > clock.now():
                clock.set(nxt)
            self._collect(nxt)

    def _real_wait(self, size: int, deadline: float | None) -> None:
        clock = self.clock
        while len(self._ready) < size:
            now = clock.now()
            wait = None if deadline is None else deadline - now
            if wait is not None and wait <= 0:
                return
            if self._pending:
                until = self._pending[0][0] - now
                wait = until if wait is None else min(wait, until)
            if wait is None or wait > 0:
                self._cond.wait(wait)
            self._collect(clock.now())
