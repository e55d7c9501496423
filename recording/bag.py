"""A rosbag2 MCAP recording written with rosbags' writer, readable after any interruption.

``BagWriter(path)`` writes ``path`` as one ``.mcap`` file, or - with ``directory=True`` - a
rosbag2 bag directory (``path/path.mcap`` and ``metadata.yaml``, what ``ros2 bag info/play``
open). rosbags' writer only makes bag directories, so a single file is its directory's
``.mcap`` renamed (a hard link, then the directory entry removed) as soon as it is created:
from then on every byte goes to ``path`` itself, and the empty directory is made again only
for the writer's ``metadata.yaml`` at the end and removed.

Chunks: rosbags closes a chunk at 1 MiB; this writer also closes one after
``chunk_period_s`` of wall time with data pending or after ``chunk_records`` messages
(what bounds a simulation's chunks, written faster than real time), and flushes it to the
file, so a killed
process or a full disk loses at most the chunk being filled - everything before is whole
records that an MCAP stream reader reads (the summary and footer come only at a clean
close). Chunks are zstd-compressed.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Literal

from .topics import Topic
from .types import Types

__all__ = ["BagWriter", "CHUNK_RECORDS", "RecordingError", "ROSBAG2_VERSION"]

# rosbag2 metadata version 8: what Jazzy's ros2 bag reads (version 9 is Kilted's).
ROSBAG2_VERSION: Literal[8] = 8
# A real run writes ~100 messages in 0.5 s; a simulation thousands: this bounds its loss.
CHUNK_RECORDS = 500


class RecordingError(OSError):
    """The recording cannot be made: the path exists or its directory is not writable."""


class BagWriter:
    """See the module docstring. Not thread-safe: one thread writes (the recorder's)."""

    def __init__(self, path: str | os.PathLike[str], topics: Iterable[Topic], ty: Types, *,
                 directory: bool = False, chunk_period_s: float = 0.5,
                 chunk_records: int = CHUNK_RECORDS, compress: bool = True):
        from rosbags.rosbag2 import Writer
        from rosbags.rosbag2.enums import CompressionFormat, CompressionMode, StoragePlugin

        self.path = Path(path)
        self.directory = directory
        self.chunk_period_s = float(chunk_period_s)
        if chunk_records < 1:
            raise ValueError(f"chunk_records must be >= 1, got {chunk_records}")
        self.chunk_records = int(chunk_records)
        if self.path.exists() or self.path.is_symlink():
            raise RecordingError(f"{self.path} exists; the recorder never overwrites a file")
        parent = self.path.parent
        if not parent.is_dir():
            raise RecordingError(f"{parent} is not a directory")
        bagdir = self.path if directory else parent / f".{self.path.name}.{os.getpid()}.bag"
        self._bagdir = bagdir
        self._writer = Writer(bagdir, version=ROSBAG2_VERSION, storage_plugin=StoragePlugin.MCAP)
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        try:
            self._writer.open()
        except Exception as exc:
            raise RecordingError(f"cannot create {bagdir}: {exc}") from exc
        storage: Any = self._writer.storage     # rosbags' McapWriter: close_chunk(), bio
        if not (callable(getattr(storage, "close_chunk", None)) and hasattr(storage, "bio")):
            self._writer.abort()
            raise RecordingError("this rosbags version's MCAP writer has no close_chunk(); "
                                 "install rosbags >=0.11,<0.12 (pip install -e '.[record]' from the checkout)")
        self._storage = storage
        if not directory:
            self._adopt_file()
        self._connections: dict[str, Any] = {}
        for topic in topics:
            self._connections[topic.name] = self._writer.add_connection(
                topic.name, topic.type, msgdef=ty.msgdef(topic.type),
                rihs01=ty.type_hash(topic.type), offered_qos_profiles=[_qos(topic)])
        self.counts: dict[str, int] = dict.fromkeys(self._connections, 0)
        self._pending = 0
        self._chunk_started = time.monotonic()
        self._closed = False
        self._storage.bio.flush()      # the header: a valid (empty) MCAP file from the start

    def _adopt_file(self) -> None:
        inner = self._storage.path
        try:
            os.link(inner, self.path)
        except FileExistsError:
            self._writer.abort()
            os.unlink(inner)
            os.rmdir(self._bagdir)
            raise RecordingError(f"{self.path} exists; the recorder never overwrites a "
                                 "file") from None
        except OSError:      # no hard links here (some filesystems): a rename does the same
            os.rename(inner, self.path)
        else:
            os.unlink(inner)
        os.rmdir(self._bagdir)

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], stamp_ns, data)
        self.counts[topic] += 1
        self._pending += 1
        if self._pending >= self.chunk_records \
                or time.monotonic() - self._chunk_started >= self.chunk_period_s:
            self.flush()

    def flush(self) -> None:
        """Close the chunk being filled (if any) and push it to the file."""
        if self._pending:
            self._storage.close_chunk()
            self._pending = 0
        self._storage.bio.flush()
        self._chunk_started = time.monotonic()

    def close(self) -> None:
        """Write the index, summary and footer (and ``metadata.yaml`` for a directory)."""
        if self._closed:
            return
        self._closed = True
        if self.directory:
            self._writer.close()
            return
        self._bagdir.mkdir()
        try:
            self._writer.close()
        finally:
            for leftover in self._bagdir.glob("*"):
                leftover.unlink()
            self._bagdir.rmdir()

    def abort(self) -> None:
        """Stop without a summary (after a write error): the file keeps its whole chunks."""
        if self._closed:
            return
        self._closed = True
        # After a failed write the buffered tail fails again on close; the descriptor is
        # closed all the same, and the file keeps what reached it.
        with contextlib.suppress(OSError):
            self._storage.bio.flush()
        with contextlib.suppress(OSError):
            self._writer.abort()


def _qos(topic: Topic) -> Any:
    """Reliable, keep-last; transient local for a latched topic (what a late subscriber of
    ``/tf_static`` needs; ``ros2 bag play`` re-offers it)."""
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    never = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, 1 if topic.latched else 10, QosReliability.RELIABLE,
               QosDurability.TRANSIENT_LOCAL if topic.latched else QosDurability.VOLATILE,
               never, never, QosLiveliness.AUTOMATIC, never, False)
