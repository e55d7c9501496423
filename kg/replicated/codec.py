"""The wire format of the replicated graph: CRDT deltas and digests as JSON, read with limits.

Everything that arrives from a peer is validated here, so the CRDT only ever sees
well-formed deltas, and a payload is refused (:class:`CodecError`) before it can cost
more than its size: at most :data:`MAX_MESSAGE_BYTES`, nested no deeper than the format
(:data:`MAX_DEPTH`), every stamp integer within ``0..MAX_STAMP``, every pose number a
finite float. A message is one JSON object, UTF-8::

    {"v": 1, "r": "<replica id>", "d": [delta, ...]}        mutations, state replies
    {"v": 1, "r": "<replica id>", "digest": "<hex>"}        digest replies

    delta  = ["n", id, removed, [[c, type], ...]]
           | ["e", [source, target, kind, content | null], removed,
                   [[c, inc_source, inc_target, stamp, pose | null], ...]]
    stamp  = [wall_ns, counter, replica_id]        (removed, c, inc_*: stamp or null)
    pose   = {"xyz": [x, y, z], "rpy": [r, p, y]} | {"xyz": [...], "quat": [x, y, z, w]}

The digest is the CRDT's per-bucket digest, 32 hex digits per bucket.
"""

from __future__ import annotations

import json
import re
from typing import Any

from ..errors import GraphError
from ..model import EDGE_KINDS, TEXT, Pose
from .digest import BUCKETS

__all__ = ["VERSION", "MAX_MESSAGE_BYTES", "MAX_DEPTH", "MAX_STAMP", "CodecError", "encode",
           "decode", "encode_digest", "decode_digest"]

VERSION = 1
# A state reply of a 100,000-edge graph is some 25 MB; a larger payload is refused unread.
MAX_MESSAGE_BYTES = 32 * 1024 * 1024
# How deep the format nests: message, deltas, delta, registers, register, pose, xyz.
MAX_DEPTH = 7
# Stamps are 64-bit signed integers in other languages' hands: wall_ns and counter fit.
MAX_STAMP = 2**63 - 1


class CodecError(ValueError):
    """A message from a peer that does not follow the format (``where`` names the part;
    ``replica`` is the sender's id if the message got as far as naming it)."""

    def __init__(self, message: str, where: str = "", replica: str | None = None):
        super().__init__(f"{where}: {message}" if where else message)
        self.where = where
        self.replica = replica


def _stamp_out(s: Any) -> list | None:
    return None if s is None else [s[0], s[1], s[2]]


def _delta_out(d: tuple) -> list:
    if d[0] == "n":
        return ["n", d[1], _stamp_out(d[2]), [[_stamp_out(c), t] for c, t in d[3]]]
    return ["e", list(d[1]), _stamp_out(d[2]),
            [[_stamp_out(c), _stamp_out(i), _stamp_out(j), _stamp_out(s), None if p is None else p.to_dict()]
             for c, i, j, s, p in d[3]]]


def encode(replica_id: str, deltas: list[tuple]) -> bytes:
    return json.dumps({"v": VERSION, "r": replica_id, "d": [_delta_out(d) for d in deltas]},
                      separators=(",", ":")).encode()


def encode_digest(replica_id: str, digest: list[int]) -> bytes:
    return json.dumps({"v": VERSION, "r": replica_id,
                       "digest": "".join(f"{h:032x}" for h in digest)}).encode()


_NOT_BRACKETS = bytes(b for b in range(256) if b not in b"[]{}")
_PAIR = re.compile(rb"\[\]|\{\}")
_STRING = re.compile(rb'"[^"\\]*(?:\\.[^"\\]*)*"')


def _shallow(text: bytes) -> bool:
    """Whether the brackets in ``text`` nest at most MAX_DEPTH deep (each pass removes the
    innermost level; a pass is one regex scan, so this costs a few scans of the brackets)."""
    brackets = text.translate(None, _NOT_BRACKETS)
    for _ in range(MAX_DEPTH):
        if not brackets:
            return True
        brackets = _PAIR.sub(b"", brackets)
    return not brackets


def _message(payload: bytes) -> dict:
    if not isinstance(payload, bytes):
        raise CodecError(f"a message is bytes, got {type(payload).__name__}")
    if len(payload) > MAX_MESSAGE_BYTES:
        raise CodecError(f"{len(payload)} bytes, more than the {MAX_MESSAGE_BYTES} a message may have")
    # Brackets inside strings count in the first, cheap look; only a payload that fails it
    # is looked at again without its strings.
    if not _shallow(payload) and not _shallow(_STRING.sub(b'""', payload)):
        raise CodecError(f"nested deeper than the format's {MAX_DEPTH} levels (or unbalanced)")
    try:
        msg = json.loads(payload)
    except (UnicodeDecodeError, ValueError) as exc:  # also ints beyond Python's digit limit
        raise CodecError(f"not JSON: {exc}") from None
    except RecursionError:  # unreachable after the depth check; never a dead thread
        raise CodecError("nested too deeply to parse") from None
    if not isinstance(msg, dict):
        raise CodecError("a message is a JSON object")
    replica = msg.get("r")
    if not isinstance(replica, str) or not replica:
        raise CodecError("missing replica id", "r")
    if msg.get("v") != VERSION:
        raise CodecError(f"unsupported version {_short(msg.get('v'))} (this replica speaks "
                         f"{VERSION})", "v", replica)
    return msg


def decode_digest(payload: bytes) -> tuple[str, list[int]]:
    msg = _message(payload)
    text = msg.get("digest")
    if not isinstance(text, str) or len(text) != 32 * BUCKETS:
        raise CodecError(f"expected {BUCKETS} buckets of 32 hex digits", "digest", msg["r"])
    try:
        return msg["r"], [int(text[i:i + 32], 16) for i in range(0, len(text), 32)]
    except ValueError:
        raise CodecError("not hexadecimal", "digest", msg["r"]) from None


def _stamp(v: Any, where: str, optional: bool = False) -> tuple | None:
    if type(v) is list and len(v) == 3:
        wall, counter, replica = v
        if (type(wall) is int and type(counter) is int and 0 <= wall <= MAX_STAMP
                and 0 <= counter <= MAX_STAMP and type(replica) is str and replica):
            return (wall, counter, replica)
    if v is None and optional:
        return None
    raise CodecError(f"expected a stamp [wall_ns, counter, replica] of integers 0..{MAX_STAMP}, "
                     f"got {_short(v)}", where)


def _short(v: Any) -> str:
    # A hostile value can be megabytes long; a log line cannot.
    text = repr(v)
    return text if len(text) <= 80 else text[:77] + "..."


def _name(v: Any, where: str) -> str:
    if isinstance(v, str) and v:
        return v
    raise CodecError(f"expected a non-empty string, got {_short(v)}", where)


def _list(v: Any, where: str) -> list:
    if isinstance(v, list):
        return v
    raise CodecError(f"expected a list, got {_short(v)}", where)


def _pose(v: Any, where: str) -> Pose:
    if not isinstance(v, dict) or set(v) - {"xyz", "rpy", "quat"} or "xyz" not in v:
        raise CodecError(f"expected a pose {{xyz, rpy | quat}}, got {_short(v)}", where)
    try:
        return Pose(v["xyz"], v.get("rpy"), v.get("quat"))
    except GraphError as exc:
        raise CodecError(exc.message, f"{where}.{exc.where}") from None


def _delta(d: Any, where: str) -> tuple:
    if not isinstance(d, list) or len(d) != 4 or d[0] not in ("n", "e"):
        raise CodecError("expected [\"n\" | \"e\", key, removed, entries]", where)
    removed = _stamp(d[2], f"{where}[2]", optional=True)
    entries = _list(d[3], f"{where}[3]")
    if d[0] == "n":
        nid = _name(d[1], f"{where}[1]")
        adds = []
        for i, a in enumerate(entries):
            at = f"{where}[3][{i}]"
            if not isinstance(a, list) or len(a) != 2:
                raise CodecError("expected [stamp, type]", at)
            adds.append((_stamp(a[0], at), _name(a[1], at)))
        return ("n", nid, removed, tuple(adds))
    k = d[1]
    if not isinstance(k, list) or len(k) != 4 or k[2] not in EDGE_KINDS:
        raise CodecError("expected an edge key [source, target, kind, content]", f"{where}[1]")
    key = (_name(k[0], f"{where}[1][0]"), _name(k[1], f"{where}[1][1]"), k[2],
           _name(k[3], f"{where}[1][3]") if k[2] == TEXT else None)
    if k[2] != TEXT and k[3] is not None:
        raise CodecError("a transform key has no content", f"{where}[1][3]")
    regs = []
    for i, g in enumerate(entries):
        at = f"{where}[3][{i}]"
        if not isinstance(g, list) or len(g) != 5:
            raise CodecError("expected [c, inc_source, inc_target, stamp, pose]", at)
        if key[2] == TEXT:
            if g[4] is not None:
                raise CodecError("a text edge has no pose", f"{at}[4]")
            pose = None
        else:
            pose = _pose(g[4], f"{at}[4]")
        regs.append((_stamp(g[0], at), _stamp(g[1], at), _stamp(g[2], at), _stamp(g[3], at), pose))
    return ("e", key, removed, tuple(regs))


def decode(payload: bytes) -> tuple[str, list[tuple]]:
    """``(replica_id, deltas)`` of a mutation or state message; :class:`CodecError` if malformed."""
    msg = _message(payload)
    try:
        deltas = _list(msg.get("d"), "d")
        return msg["r"], [_delta(d, f"d[{i}]") for i, d in enumerate(deltas)]
    except CodecError as exc:
        exc.replica = msg["r"]
        raise
