"""rmw_zenoh's wire format as pure functions: key expressions, liveliness tokens, QoS
strings, GIDs and sample attachments, each testable byte by byte.

A ROS 2 machine running rmw_zenoh finds its peers through liveliness tokens and reads
topic data from key expressions whose last chunk is the type hash; a sample without an
attachment is dropped. Nothing here opens a session: :mod:`neck_ros2.session` puts these
strings and bytes on the wire. The sources each rule was read from, and the two attachment
layouts, are in docs/design.md, "ROS 2".

Rule: every name that goes into a key expression is validated first (ROS name rules, no
Zenoh wildcard or ``$`` characters), so a token can never be malformed or match more than
what it names.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field

__all__ = [
    "ADMIN_SPACE", "NODE", "PUBLISHER", "SUBSCRIPTION", "SERVICE", "CLIENT",
    "RELIABLE", "BEST_EFFORT", "TRANSIENT_LOCAL", "VOLATILE", "KEEP_LAST", "KEEP_ALL",
    "CDR_LE", "CURRENT", "NAMED", "LAYOUTS", "WireError", "QoS", "NodeId", "Endpoint",
    "Attachment", "mangle", "demangle", "check_domain", "check_node_name", "check_namespace",
    "expand_topic",
    "dds_type_name", "ros_type_name", "topic_key", "node_token", "endpoint_token",
    "parse_token", "gid", "encode_attachment", "decode_attachment", "check_payload",
]

ADMIN_SPACE = "@ros2_lv"
NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT = "NN", "MP", "MS", "SS", "SC"
_KINDS = (NODE, PUBLISHER, SUBSCRIPTION, SERVICE, CLIENT)

# rmw/types.h enum values, as rmw_zenoh writes them into a token.
RELIABLE, BEST_EFFORT = 1, 2
TRANSIENT_LOCAL, VOLATILE = 1, 2
KEEP_LAST, KEEP_ALL = 1, 2

# The XCDR1 encapsulation header of a little-endian plain CDR payload.
CDR_LE = b"\x00\x01\x00\x00"
_CDR_HEADERS = (CDR_LE, b"\x00\x00\x00\x00")  # little- and big-endian plain CDR

# Attachment layouts: CURRENT since rmw_zenoh Jazzy 0.2.4 / Humble 0.1.2 / Rolling 0.6.0,
# NAMED (each value after its name) in the releases before.
CURRENT, NAMED = "current", "named"
LAYOUTS = (CURRENT, NAMED)
GID_SIZE = 16
_NAMES = (b"sequence_number", b"source_timestamp", b"source_gid")

_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


class WireError(ValueError):
    """A name, token or attachment that does not follow rmw_zenoh's format; ``where``
    names the part that was wrong."""

    def __init__(self, message: str, *, where: str):
        super().__init__(f"{where}: {message}")
        self.where = where


# -- names ---------------------------------------------------------------------------------

def mangle(name: str) -> str:
    """A ROS name as one key-expression chunk: every ``/`` becomes ``%``."""
    return name.replace("/", "%")


def demangle(chunk: str) -> str:
    return chunk.replace("%", "/")


def _tokens(name: str, where: str) -> list[str]:
    parts = name.strip("/").split("/") if name.strip("/") else []
    for part in parts:
        if not _TOKEN.fullmatch(part):
            raise WireError(f"{name!r}: each '/'-separated part is letters, digits and '_', "
                            "not starting with a digit", where=where)
    return parts


def check_node_name(name: str) -> str:
    """A ROS node name: letters, digits and ``_``, not starting with a digit, no ``/``."""
    if not isinstance(name, str) or not _TOKEN.fullmatch(name) or len(name) > 255:
        raise WireError(f"a node name is letters, digits and '_' (at most 255), not starting "
                        f"with a digit; got {name!r}", where="node name")
    return name


def check_namespace(namespace: str) -> str:
    """A ROS namespace: ``/`` or ``/a/b``; a missing leading ``/`` is added."""
    if not isinstance(namespace, str):
        raise WireError(f"a namespace is a string such as '/' or '/robot', got {namespace!r}",
                        where="namespace")
    if namespace.endswith("/") and namespace != "/" or "//" in namespace:
        raise WireError(f"a namespace has no empty part or trailing '/'; got {namespace!r}",
                        where="namespace")
    parts = _tokens(namespace, "namespace")
    return "/" + "/".join(parts)


def expand_topic(topic: str, namespace: str = "/") -> str:
    """The fully qualified name of ``topic`` for a node in ``namespace``: an absolute
    name stays, a relative one (``graph_update``) goes under the namespace, as rcl does."""
    if not isinstance(topic, str) or not topic or topic.endswith("/") or "//" in topic:
        raise WireError(f"a topic name is '/'-separated parts, got {topic!r}", where="topic")
    parts = _tokens(topic, "topic")
    if topic.startswith("/"):
        return "/" + "/".join(parts)
    ns = check_namespace(namespace)
    return ns.rstrip("/") + "/" + "/".join(parts)


def dds_type_name(ros_type: str) -> str:
    """``sensor_msgs/msg/JointState`` -> ``sensor_msgs::msg::dds_::JointState_``."""
    parts = ros_type.split("/") if isinstance(ros_type, str) else []
    if len(parts) != 3 or not all(_TOKEN.fullmatch(p) for p in parts):
        raise WireError(f"a message type is 'package/msg/Name', got {ros_type!r}", where="type")
    return f"{parts[0]}::{parts[1]}::dds_::{parts[2]}_"


def ros_type_name(dds_name: str) -> str:
    """The inverse of :func:`dds_type_name`."""
    m = re.fullmatch(r"([A-Za-z0-9_]+)::([A-Za-z0-9_]+)::dds_::([A-Za-z0-9_]+)_", dds_name)
    if m is None:
        raise WireError(f"not a DDS type name of a ROS message: {dds_name!r}", where="type")
    return "/".join(m.groups())


def _check_hash(type_hash: str) -> str:
    if not isinstance(type_hash, str) or not re.fullmatch(r"RIHS01_[0-9a-f]{64}|"
                                                          r"TypeHashNotSupported", type_hash):
        raise WireError(f"a type hash is 'RIHS01_' and 64 hex digits, got {type_hash!r}",
                        where="type hash")
    return type_hash


def check_domain(domain: int) -> int:
    # rcl's limit for ROS_DOMAIN_ID; rmw_zenoh itself only needs a number.
    if isinstance(domain, bool) or not isinstance(domain, int) or not 0 <= domain <= 232:
        raise WireError(f"a ROS domain id is an integer 0..232, got {domain!r}", where="domain")
    return domain


def topic_key(domain: int, topic: str, ros_type: str, type_hash: str) -> str:
    """The key expression of a topic's samples: ``<domain>/<topic>/<dds type>/<hash>``,
    the topic without its leading ``/`` and with its inner slashes kept."""
    name = expand_topic(topic)
    return (f"{check_domain(domain)}/{name.strip('/')}/{dds_type_name(ros_type)}/"
            f"{_check_hash(type_hash)}")


# -- QoS -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class QoS:
    """The QoS an endpoint's token carries. Deadline, lifespan and lease stay at their
    defaults (infinite, written as empty fields) and liveliness is automatic: rmw_zenoh
    implements none of the others. Reliability and durability are always written, since
    the reader's default durability changed between releases."""

    reliability: int = RELIABLE
    durability: int = VOLATILE
    history: int = KEEP_LAST
    depth: int = 10

    def __post_init__(self) -> None:
        for name, allowed in (("reliability", (RELIABLE, BEST_EFFORT)),
                              ("durability", (TRANSIENT_LOCAL, VOLATILE)),
                              ("history", (KEEP_LAST, KEEP_ALL))):
            if getattr(self, name) not in allowed:
                raise WireError(f"{getattr(self, name)!r} is not one of {allowed}", where=name)
        if isinstance(self.depth, bool) or not isinstance(self.depth, int) or self.depth < 0:
            raise WireError(f"a history depth is an integer >= 0, got {self.depth!r}",
                            where="depth")

    def token(self) -> str:
        """``rel:dur:hist,depth:deadline:lifespan:liveliness`` (``1:2:1,10:,:,:,,``)."""
        return f"{self.reliability}:{self.durability}:{self.history},{self.depth}:,:,:,,"

    @classmethod
    def parse(cls, text: str) -> QoS:
        """A token's QoS part; an empty field takes rmw_zenoh's current default (reliable,
        volatile, keep last, depth 42)."""
        parts = text.split(":")
        if len(parts) != 6 or len(parts[2].split(",")) != 2:
            raise WireError(f"a QoS part has 6 ':'-separated fields, got {text!r}", where="qos")
        (hist, depth) = parts[2].split(",")
        try:
            return cls(reliability=int(parts[0] or RELIABLE), durability=int(parts[1] or VOLATILE),
                       history=int(hist or KEEP_LAST), depth=int(depth or 42))
        except ValueError:
            raise WireError(f"a QoS field is not a number: {text!r}", where="qos") from None


# -- tokens ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class NodeId:
    """A ROS node as the graph sees it: domain, the Zenoh session id (``str(zid)``), the
    node's number in that session, namespace, name and enclave (``/`` by default)."""

    domain: int
    zid: str
    nid: int
    name: str
    namespace: str = "/"
    enclave: str = "/"

    def __post_init__(self) -> None:
        check_domain(self.domain)
        if not isinstance(self.zid, str) or not re.fullmatch(r"[0-9a-f]{1,32}", self.zid):
            raise WireError(f"a Zenoh id is 1 to 32 hex digits, got {self.zid!r}", where="zid")
        _check_id(self.nid, "nid")
        check_node_name(self.name)
        object.__setattr__(self, "namespace", check_namespace(self.namespace))
        object.__setattr__(self, "enclave", check_namespace(self.enclave))


@dataclass(frozen=True)
class Endpoint:
    """A publisher (``MP``) or subscription (``MS``) of ``node``: entity number ``eid``
    (unique in the session), fully qualified ``topic``, ROS ``type``, its hash, QoS."""

    node: NodeId
    eid: int
    kind: str
    topic: str
    type: str
    type_hash: str
    qos: QoS = field(default_factory=QoS)

    def __post_init__(self) -> None:
        _check_id(self.eid, "eid")
        if self.kind not in (PUBLISHER, SUBSCRIPTION):
            raise WireError(f"an endpoint kind is 'MP' or 'MS', got {self.kind!r}", where="kind")
        object.__setattr__(self, "topic", expand_topic(self.topic, self.node.namespace))
        dds_type_name(self.type)
        _check_hash(self.type_hash)

    @property
    def key(self) -> str:
        """The key expression its samples travel on."""
        return topic_key(self.node.domain, self.topic, self.type, self.type_hash)


def _check_id(value: int, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise WireError(f"an entity number is an integer >= 0, got {value!r}", where=where)
    return value


def _node_chunks(node: NodeId, eid: int, kind: str) -> list[str]:
    return [ADMIN_SPACE, str(node.domain), node.zid, str(node.nid), str(eid), kind,
            mangle(node.enclave), mangle(node.namespace), mangle(node.name)]


def node_token(node: NodeId) -> str:
    """``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<name>``."""
    return "/".join(_node_chunks(node, node.nid, NODE))


def endpoint_token(ep: Endpoint) -> str:
    """The node's chunks with the endpoint's number and kind, then ``<topic>/<dds type>/
    <hash>/<qos>``, the topic mangled."""
    return "/".join(_node_chunks(ep.node, ep.eid, ep.kind)
                    + [mangle(ep.topic), dds_type_name(ep.type), ep.type_hash, ep.qos.token()])


def parse_token(token: str) -> NodeId | Endpoint:
    """The node or endpoint a liveliness token declares (what rmw_zenoh's graph cache
    reads); :class:`WireError` for anything it would reject."""
    parts = token.split("/") if isinstance(token, str) else []
    if len(parts) not in (9, 13) or parts[0] != ADMIN_SPACE or not all(parts):
        raise WireError(f"a token is '{ADMIN_SPACE}/' and 8 or 12 non-empty chunks, "
                        f"got {token!r}", where="token")
    kind = parts[5]
    if kind not in _KINDS or (kind == NODE) != (len(parts) == 9):
        raise WireError(f"kind {kind!r} with {len(parts)} chunks", where="token")
    try:
        node = NodeId(int(parts[1]), parts[2], int(parts[3]), demangle(parts[8]),
                      demangle(parts[7]), demangle(parts[6]))
        if kind == NODE:
            return node
        if kind not in (PUBLISHER, SUBSCRIPTION):
            raise WireError(f"only topics are read here, not {kind!r}", where="token")
        return Endpoint(node, int(parts[4]), kind, demangle(parts[9]), ros_type_name(parts[10]),
                        parts[11], QoS.parse(parts[12]))
    except ValueError as exc:
        if isinstance(exc, WireError):
            raise
        raise WireError(f"a number chunk is not a number in {token!r}", where="token") from None


def gid(token: str) -> bytes:
    """The entity's 16-byte GID: XXH3-128 of its token, low 64 bits then high, each
    little-endian (what rmw_zenoh puts in attachments and ``ros2 topic info -v`` shows)."""
    import xxhash

    return xxhash.xxh3_128_intdigest(token.encode()).to_bytes(16, "little")


# -- attachments ------------------------------------------------------------------------------

@dataclass(frozen=True)
class Attachment:
    """What every sample carries: the publisher's sequence number (from 1), its source
    timestamp (ns since the epoch) and its GID."""

    sequence: int
    timestamp_ns: int
    gid: bytes


def _leb128(n: int) -> bytes:
    out = bytearray()
    while True:
        byte, n = n & 0x7F, n >> 7
        out.append(byte | (0x80 if n else 0))
        if not n:
            return bytes(out)


def _zstr(name: bytes) -> bytes:  # zenoh-ext's string: a LEB128 length, then the bytes
    return _leb128(len(name)) + name


def encode_attachment(sequence: int, timestamp_ns: int, source_gid: bytes,
                      layout: str = CURRENT) -> bytes:
    """The attachment bytes, as zenoh-ext's serializer writes rmw_zenoh's values: int64s
    little-endian, the GID as a 16-element sequence (length byte ``0x10``). ``NAMED``
    precedes each value with its name as a serialized string."""
    if layout not in LAYOUTS:
        raise WireError(f"layout is one of {LAYOUTS}, got {layout!r}", where="layout")
    if len(source_gid) != GID_SIZE:
        raise WireError(f"a GID is 16 bytes, got {len(source_gid)}", where="gid")
    values = (struct.pack("<q", sequence), struct.pack("<q", timestamp_ns),
              _leb128(GID_SIZE) + bytes(source_gid))
    if layout == CURRENT:
        return b"".join(values)
    return b"".join(_zstr(n) + v for n, v in zip(_NAMES, values))


def decode_attachment(data: bytes) -> tuple[Attachment, str]:
    """An attachment in either layout and the layout it was in."""
    data = bytes(data)
    gid_part = _leb128(GID_SIZE)
    if len(data) == 33 and data[16:17] == gid_part:
        seq, ts = struct.unpack_from("<qq", data)
        return Attachment(seq, ts, data[17:]), CURRENT
    pos, values = 0, []
    for name, size in zip(_NAMES, (8, 8, 1 + GID_SIZE)):
        head = _zstr(name)
        if data[pos:pos + len(head)] != head or len(data) < pos + len(head) + size:
            raise WireError(f"not an rmw_zenoh attachment ({len(data)} bytes)", where="attachment")
        pos += len(head)
        values.append(data[pos:pos + size])
        pos += size
    if pos != len(data) or values[2][:1] != gid_part:
        raise WireError(f"not an rmw_zenoh attachment ({len(data)} bytes)", where="attachment")
    (seq,), (ts,) = struct.unpack("<q", values[0]), struct.unpack("<q", values[1])
    return Attachment(seq, ts, values[2][1:]), NAMED


def check_payload(payload: bytes) -> None:
    """A sample's payload must start with a plain CDR encapsulation header."""
    if bytes(payload[:4]) not in _CDR_HEADERS:
        raise WireError(f"not a CDR payload (header {bytes(payload[:4]).hex() or 'missing'})",
                        where="payload")
