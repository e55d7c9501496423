"""The recorder a run hands its records to: encode, serialize and write, off the loop.

:meth:`Recorder.record` is all the control loop calls: it queues the record and returns at
once (:class:`recording.pipe.Pipe`). The recorder's thread encodes it
(:class:`recording.topics.Encoder`), serializes with rosbags and writes
(:class:`recording.bag.BagWriter`). :meth:`Recorder.close` drains the queue and closes the
file; its :class:`RecordingStats` says what was written per topic and what was dropped, and
carries the error that stopped the writer, if one did (a full disk, say: the file then
keeps every chunk written before it).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .bag import CHUNK_RECORDS, BagWriter
from .records import HeadGeometry
from .topics import TOPICS, Encoder, Stamper
from .types import DEFAULT_DISTRO, types

__all__ = ["Recorder", "RecordingStats", "is_bag_directory"]


def is_bag_directory(path: str | os.PathLike[str]) -> bool:
    """A path not ending in ``.mcap`` names a rosbag2 bag directory (as ``ros2 bag record
    -o NAME`` makes); ``FILE.mcap`` names one file."""
    return Path(path).suffix.lower() != ".mcap"


@dataclass
class RecordingStats:
    path: Path
    messages: dict[str, int]                       # topic -> messages written
    dropped: dict[str, int] = field(default_factory=dict)   # record type -> dropped
    error: BaseException | None = None

    @property
    def dropped_total(self) -> int:
        return sum(self.dropped.values())

    def to_dict(self) -> dict[str, Any]:
        return {"path": str(self.path), "messages": dict(self.messages),
                "dropped": dict(self.dropped),
                "error": None if self.error is None else f"{type(self.error).__name__}: "
                                                         f"{self.error}"}


class Recorder:
    """Records to ``path`` (see :func:`is_bag_directory`). ``geometry`` gives the head's tf
    frames and the markers' frustum (without it neither is written); ``stamp_offset_s`` is
    added to the run's clock for stamps (0 for simulated time); ``lossless`` waits for room
    instead of dropping (simulated runs)."""

    def __init__(self, path: str | os.PathLike[str], *, geometry: HeadGeometry | None = None,
                 stamp_offset_s: float = 0.0, lossless: bool = False, maxsize: int = 4096,
                 chunk_period_s: float = 0.5, chunk_records: int = CHUNK_RECORDS,
                 marker_scale_s: float = 10.0, distro: str = DEFAULT_DISTRO):
        self.path = Path(path)
        self.types = types(distro)
        self.writer = BagWriter(self.path, TOPICS.values(), self.types,
                                directory=is_bag_directory(self.path),
                                chunk_period_s=chunk_period_s, chunk_records=chunk_records)
        self.encoder = Encoder(self.types, geometry, stamper=Stamper(stamp_offset_s),
                               marker_scale_s=marker_scale_s)
        from .pipe import Pipe

        self._pipe = Pipe(self._write, maxsize=maxsize, lossless=lossless,
                          idle=self.writer.flush, idle_s=chunk_period_s,
                          finish=self.writer.close, name="recorder")
        self._stats: RecordingStats | None = None

    @property
    def dropped(self) -> dict[str, int]:
        """Records dropped so far, by type name."""
        return dict(self._pipe.stats.dropped)

    def record(self, record: Any) -> bool:
        """Queue ``record`` (one of :mod:`recording.records`); False if it was dropped."""
        return self._pipe.put(record)

    def _write(self, record: Any) -> None:
        serialize = self.types.serialize
        for topic, ns, msg in self.encoder.encode(record):
            self.writer.write(topic.name, ns, serialize(msg))

    def close(self, timeout: float | None = None) -> RecordingStats:
        """Write what is queued, close the file, and say what was written and dropped."""
        if self._stats is None:
            stats = self._pipe.close(timeout)
            if stats.error is not None:
                self.writer.abort()
            self._stats = RecordingStats(self.path, dict(self.writer.counts),
                                         dict(stats.dropped), stats.error)
        return self._stats

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
