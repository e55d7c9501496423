"""The live view of a running command, and the pacer that plays a simulation at wall speed.

:class:`LiveView` draws records in rerun on a thread of its own behind a bounded, lossy
queue (:class:`recording.pipe.Pipe`): a viewer that falls behind drops frames, counted,
and never holds the loop up; it draws joint and point samples at most 20 times a second
of the run's clock. :class:`Pacer` is a tick hook that sleeps the loop's thread
so that simulated time runs at most ``speed`` times wall time - a simulation is otherwise
over before a viewer has drawn it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from .pipe import Pipe, PipeStats
from .records import HeadGeometry
from .rerun_view import RerunView, ViewSink

__all__ = ["LiveView", "Pacer"]


class LiveView:
    def __init__(self, sink: ViewSink, geometry: HeadGeometry, *, stamp_offset_s: float = 0.0,
                 maxsize: int = 1024, scale_s: float = 10.0, sample_period_s: float = 0.05):
        self.sink = sink
        self.view = RerunView(sink.stream, geometry, scale_s=scale_s,
                              stamp_offset_s=stamp_offset_s, sample_period_s=sample_period_s)
        self._pipe = Pipe(self.view.log, maxsize=maxsize, name="live-view")

    @property
    def address(self) -> str | None:
        return self.sink.address

    def put(self, record: Any) -> bool:
        return self._pipe.put(record)

    def close(self) -> PipeStats:
        """Draw what is queued, flush the stream; the view's drop counts and error (a
        viewer that went away is that error, never raised: the run's results stand)."""
        stats = self._pipe.close()
        try:
            self.sink.close()
        except Exception as exc:    # rerun's RuntimeError: no viewer to flush to
            if stats.error is None:
                stats.error = exc
        return stats


class Pacer:
    """``hook(now)``: wait until wall time catches up with ``(now - start) / speed``."""

    def __init__(self, speed: float, *, wall: Callable[[], float] = time.perf_counter,
                 sleep: Callable[[float], None] = time.sleep):
        if not speed > 0:
            raise ValueError(f"speed must be > 0, got {speed}")
        self.speed = float(speed)
        self._wall, self._sleep = wall, sleep
        self._start: tuple[float, float] | None = None

    def __call__(self, now: float) -> None:
        if self._start is None:
            self._start = (now, self._wall())
            return
        t0, w0 = self._start
        ahead = (now - t0) / self.speed - (self._wall() - w0)
        if ahead > 0:
            self._sleep(ahead)
