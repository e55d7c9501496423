"""Reading a recording back: messages in the order they were written, whole file or not.

:func:`read_messages` streams an MCAP file (or a bag directory's) record by record, so a
file without its summary - a killed recorder, a full disk - reads up to its last whole
chunk; :class:`Messages` then says it was cut short and where. Payloads are decoded with
our type store (:mod:`recording.types`); topics of a type it does not know are skipped and
counted. :func:`read_recording` turns the messages back into records
(:mod:`recording.decode`).
"""

from __future__ import annotations

import contextlib
import os
from collections import Counter
from collections.abc import Generator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .types import DEFAULT_DISTRO, Types, types

__all__ = ["Messages", "Message", "read_messages", "read_recording", "mcap_file",
           "RecordingFileError"]


class RecordingFileError(ValueError):
    """Not a recording we can read: no such file, not MCAP, not a ROS 2 profile."""


@dataclass(frozen=True)
class Message:
    topic: str
    type: str
    stamp_ns: int
    msg: Any


@dataclass
class Messages:
    """What :func:`read_messages` read: ``counts`` per topic, ``skipped`` (topic -> messages
    of unknown types), and, for a file that ends early, ``truncated_at`` (the byte offset
    after the last whole record)."""

    path: Path
    counts: Counter[str] = field(default_factory=Counter)
    skipped: Counter[str] = field(default_factory=Counter)
    types: dict[str, str] = field(default_factory=dict)      # topic -> type
    truncated_at: int | None = None
    complete: bool = False

    @property
    def truncated(self) -> bool:
        return not self.complete


def mcap_file(path: str | os.PathLike[str]) -> Path:
    """The ``.mcap`` of ``path``: the file itself, or the one in a bag directory."""
    p = Path(path)
    if p.is_dir():
        found = sorted(p.glob("*.mcap"))
        if len(found) != 1:
            raise RecordingFileError(f"{p} is a directory with {len(found)} .mcap files; a "
                                     "bag directory holds exactly one")
        return found[0]
    if not p.exists():
        raise RecordingFileError(f"{p}: no such file")
    return p


def read_messages(path: str | os.PathLike[str], *, ty: Types | None = None,
                  info: Messages | None = None) -> Generator[Message, None, None]:
    """Every message of the recording at ``path`` in file order, decoded. Pass ``info``
    (a :class:`Messages`) to learn the counts and whether the file was whole."""
    from mcap.records import Channel, Footer, Schema
    from mcap.records import Message as McapMessage
    from mcap.stream_reader import StreamReader

    ty = ty or types(DEFAULT_DISTRO)
    file = mcap_file(path)
    info = info if info is not None else Messages(file)
    info.path = file
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with open(file, "rb") as f:
        records = StreamReader(f).records
        try:
            first = next(records)
        except Exception:   # InvalidMagic, or too short to hold a header
            raise RecordingFileError(f"{file} is not an MCAP file: it does not begin with "
                                     "MCAP's magic bytes and header") from None
        if getattr(first, "profile", None) != "ros2":
            raise RecordingFileError(f"{file} is MCAP but not a ROS 2 recording (profile "
                                     f"{getattr(first, 'profile', '?')!r})")
        good = f.tell()
        while True:
            try:
                rec = next(records)
            except StopIteration:
                break
            except Exception:   # a record cut short: the file ends mid-chunk
                info.truncated_at = good
                return
            if isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif isinstance(rec, Channel):
                channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
            elif isinstance(rec, McapMessage):
                topic, typename = channels[rec.channel_id]
                if ty.unknown([typename]):
                    info.skipped[topic] += 1
                    continue
                info.types[topic] = typename
                info.counts[topic] += 1
                yield Message(topic, typename, rec.log_time, ty.deserialize(rec.data, typename))
            elif isinstance(rec, Footer):
                info.complete = True
            good = f.tell()


def read_recording(path: str | os.PathLike[str], *, ty: Types | None = None) -> Any:
    """The records of a recording (:class:`recording.decode.Recording`)."""
    from .decode import decode_messages

    info = Messages(Path(path))
    with contextlib.closing(read_messages(path, ty=ty, info=info)) as messages:
        return decode_messages(messages, info)
