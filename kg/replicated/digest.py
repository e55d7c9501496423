"""The fingerprint of a replica's state that anti-entropy compares: a XOR per bucket.

Every element (a node id or an edge key) falls in one of :data:`BUCKETS` buckets by a
stable hash of its id; a bucket's digest is the XOR of the hashes of its elements'
canonical text, kept up to date as elements change. Two replicas holding the same
state have equal digests in every process, so the buckets that differ are exactly the
ones to exchange.
"""

from __future__ import annotations

import hashlib
import zlib
from collections.abc import Iterable

from ..model import Pose

__all__ = ["BUCKETS", "Digest", "bucket_of", "canonical", "element_hash"]

BUCKETS = 256


def bucket_of(element: tuple) -> int:
    """The element's bucket (a stable hash of its id, not Python's ``hash``)."""
    return zlib.crc32(repr(element).encode()) % BUCKETS


def _pose_key(p: Pose | None) -> tuple | None:
    return None if p is None else (p.xyz, p.rpy, p.quat)


def canonical(delta: tuple) -> str:
    """The canonical text of an element state: the ``repr`` of plain tuples of strings,
    ints and floats, the same in every process."""
    entries: list
    if delta[0] == "n":
        entries = sorted(delta[3])
    else:
        entries = sorted((c, i, j, s, _pose_key(p)) for c, i, j, s, p in delta[3])
    return repr((delta[0], delta[1], delta[2], entries))


def element_hash(delta: tuple) -> int:
    return int.from_bytes(hashlib.blake2b(canonical(delta).encode(), digest_size=16).digest(), "big")


class Digest:
    """Per-bucket digests of a set of elements, updated one element at a time."""

    __slots__ = ("buckets", "_hash")

    def __init__(self) -> None:
        self.buckets: list[int] = [0] * BUCKETS
        self._hash: dict[tuple, tuple[int, int]] = {}  # element -> (bucket, hash)

    def update(self, element: tuple, delta: tuple | None) -> None:
        """The element's state is now ``delta`` (``None``: it has none any more)."""
        old = self._hash.pop(element, None)
        if old is not None:
            self.buckets[old[0]] ^= old[1]
            bucket = old[0]
        else:
            bucket = bucket_of(element)
        if delta is None:
            return
        h = element_hash(delta)
        self._hash[element] = (bucket, h)
        self.buckets[bucket] ^= h

    def members(self, buckets: Iterable[int] | None = None) -> list[tuple]:
        """The elements held (optionally only those in ``buckets``), oldest first."""
        if buckets is None:
            return list(self._hash)
        wanted = set(buckets)
        return [e for e, (bucket, _) in self._hash.items() if bucket in wanted]

    def diff(self, other: list[int]) -> list[int]:
        """The buckets whose digest differs from ``other``'s."""
        return [i for i, (a, b) in enumerate(zip(self.buckets, other)) if a != b]
