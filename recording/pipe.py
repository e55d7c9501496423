"""A bounded queue drained by its own thread: how a recorder or viewer stays off the loop.

The producer (the control loop) only ever does :meth:`Pipe.put`, which never waits in the
default, lossy mode: when the queue is full the item is dropped and counted by its type
name. A *lossless* pipe waits for room instead, which is right when the producer's time is
simulated (a slower consumer slows only the wall clock, and a recording of a simulation must
be complete). Whatever the consumer raises stops it: the error is kept, and every item put
after it is counted as dropped, never raised into the loop.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

__all__ = ["Pipe", "PipeStats"]

_STOP = object()


@dataclass
class PipeStats:
    handled: int = 0
    dropped: Counter[str] = field(default_factory=Counter)   # type name -> count
    error: BaseException | None = None

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())


class Pipe:
    """``handle(item)`` for every item put, on a thread of its own (see the module
    docstring). ``idle(timeout)`` is called when no item came for ``idle_s`` seconds (a
    writer flushes then); ``finish()`` once at the end, after the last item."""

    def __init__(self, handle: Callable[[Any], None], *, maxsize: int = 4096,
                 lossless: bool = False, idle: Callable[[], None] | None = None,
                 idle_s: float = 0.5, finish: Callable[[], None] | None = None,
                 name: str = "pipe"):
        if maxsize < 1:
            raise ValueError(f"maxsize must be >= 1, got {maxsize}")
        self._handle = handle
        self._idle = idle
        self._idle_s = float(idle_s)
        self._finish = finish
        self.lossless = bool(lossless)
        self.stats = PipeStats()
        self._queue: queue.Queue[Any] = queue.Queue(maxsize)
        self._failed = threading.Event()
        self._closed = False
        self._stop_sent = False
        self._done = threading.Event()     # set by the consumer when it has finished
        self._lock = threading.Lock()    # the drop counter: producers and the consumer
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    def put(self, item: Any) -> bool:
        """Queue ``item``; False when it was dropped (full queue, or a failed consumer)."""
        if self._closed or self._failed.is_set():
            self._drop(item)
            return False
        if self.lossless:
            while not self._failed.is_set():
                try:
                    self._queue.put(item, timeout=0.1)
                    return True
                except queue.Full:
                    continue
            self._drop(item)
            return False
        try:
            self._queue.put_nowait(item)
            return True
        except queue.Full:
            self._drop(item)
            return False

    def close(self, timeout: float | None = None) -> PipeStats:
        """Let the consumer drain what is queued, finish, and stop; returns the stats.
        With a ``timeout`` that runs out, what is still queued is counted as dropped."""
        # Safe to call again after an interruption (a second Ctrl-C): it goes on waiting.
        self._closed = True
        while not self._stop_sent:
            try:
                self._queue.put(_STOP, timeout=0.1)
                self._stop_sent = True
            except queue.Full:
                if self._failed.is_set() or not self._thread.is_alive():
                    break
        # Wait on the consumer's own "done", not Thread.join: a join that a signal cut
        # short can report the thread finished while it is still writing the file's end.
        if not self._done.wait(timeout):
            self._failed.set()
            self._done.wait(1.0)
        self._drain_dropped()
        return self.stats

    @property
    def alive(self) -> bool:
        return not self._done.is_set()

    def _drop(self, item: Any) -> None:
        if item is _STOP:
            return
        with self._lock:
            self.stats.dropped[type(item).__name__] += 1

    def _drain_dropped(self) -> None:
        while True:
            try:
                self._drop(self._queue.get_nowait())
            except queue.Empty:
                return

    def _run(self) -> None:
        try:
            while not self._failed.is_set():
                try:
                    item = self._queue.get(timeout=self._idle_s)
                except queue.Empty:
                    if self._idle is not None:
                        self._idle()
                    continue
                if item is _STOP:
                    break
                self._handle(item)
                self.stats.handled += 1
                # Hand the GIL over between items: the producer is a control loop that
                # must not wait a whole switch interval (5 ms) behind this thread.
                time.sleep(0)
            if self._finish is not None:
                self._finish()
        except BaseException as exc:   # the loop must never see it: kept and reported
            self.stats.error = exc
            self._failed.set()
            self._drain_dropped()
        finally:
            self._done.set()
