"""A Zenoh session on a ROS 2 graph: nodes, publishers and subscriptions as rmw_zenoh
declares them. The only ``import zenoh`` in :mod:`neck_ros2`.

The session is a Zenoh client of the ROS machine's router (``tcp/127.0.0.1:7447`` by
default, rmw_zenoh's): everything goes through the router, as between two hosts, and it
listens nowhere (multicast scouting off). A router that is not there yet is tried again in
the background every second, so constructing a session never waits for the ROS side; what
is declared before it opens is declared when it does, and samples put before then are
dropped and counted. The session's Zenoh id is chosen up front, so tokens and GIDs are
known at once. Every entity gets the liveliness token :mod:`neck_ros2.wire` spells and
keeps it until closed; a publisher attaches sequence number, source timestamp and GID to
every sample.
Transient-local publishers (``/tf_static``) are Zenoh advanced publishers with a cache of
``depth`` samples, publisher detection and a heartbeat every 500 ms, as in rmw_zenoh's
``rmw_publisher_data.cpp``.

Rule: an endpoint that is not loopback (to connect or to listen) is refused unless
``allow_remote``: whoever reaches the session can write the graph and so move the head.
"""

from __future__ import annotations

import logging
import os
import secrets
import threading
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import zenoh
import zenoh.ext

from kg.replicated.config import is_loopback

from . import wire

__all__ = ["Ros2Session", "TopicPublisher", "DEFAULT_ROUTER", "domain_from_env"]

logger = logging.getLogger("neck_ros2")

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
HEARTBEAT_S = 0.5


def domain_from_env(environ: Any = None) -> int:
    """``ROS_DOMAIN_ID`` (0 when unset or empty), checked as ROS checks it."""
    text = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        raise wire.WireError(f"ROS_DOMAIN_ID is an integer 0..232, got {text!r}",
                             where="ROS_DOMAIN_ID") from None
    try:
        return wire.check_domain(value)
    except wire.WireError:
        raise wire.WireError(f"ROS_DOMAIN_ID is an integer 0..232, got {text!r}",
                             where="ROS_DOMAIN_ID") from None


def _endpoints(value: Iterable[str] | None, where: str, allow_remote: bool) -> list[str]:
    items = [] if value is None else list(value)
    for e in items:
        if not isinstance(e, str) or "/" not in e:
            raise wire.WireError(f"an endpoint looks like {DEFAULT_ROUTER}, got {e!r}", where=where)
        if not allow_remote and not is_loopback(e):
            raise wire.WireError(
                f"{e} is not on this machine: whoever reaches this session can change the "
                "graph and so move the head; allow remote endpoints explicitly (and restrict "
                "writers with the Zenoh config's access control)", where=where)
    return items


def build_config(connect: Iterable[str] | None, listen: Iterable[str] | None,
                 allow_remote: bool, zenoh_config: Any, zid: str | None = None) -> zenoh.Config:
    """The session's config: ``zenoh_config`` (a JSON5 file, or ``{path: value}``) first,
    then the endpoints and the fixed choices of the module docstring."""
    if isinstance(zenoh_config, (str, os.PathLike)):
        if not Path(zenoh_config).is_file():
            raise wire.WireError(f"no Zenoh config file at {str(zenoh_config)!r}",
                                 where="zenoh_config")
        conf = zenoh.Config.from_file(str(zenoh_config))
    else:
        conf = zenoh.Config()
        for key, value in (zenoh_config or {}).items():
            _insert(conf, key, value)
    connect = _endpoints([DEFAULT_ROUTER] if connect is None else connect, "connect",
                         allow_remote)
    listen = _endpoints(listen, "listen", allow_remote)
    _insert(conf, "mode", "client")
    _insert(conf, "connect/endpoints", connect)
    _insert(conf, "listen/endpoints", listen)
    _insert(conf, "scouting/multicast/enabled", False)
    _insert(conf, "scouting/delay", 0)
    if zenoh_config is None:
        _insert(conf, "transport/shared_memory/enabled", False)
    if zid is not None:
        _insert(conf, "id", zid)
    return conf


def _insert(conf: zenoh.Config, key: str, value: Any) -> None:
    import json

    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise wire.WireError(f"{key} = {value!r}: {exc}", where="zenoh_config") from None


class TopicPublisher:
    """One ROS publisher: :meth:`put` sends a CDR payload with its attachment. Never
    waits: before the session opens the sample is dropped (counted in :attr:`dropped`),
    and a congested link drops it too (as rmw_zenoh's keep-last publishers do)."""

    def __init__(self, endpoint: wire.Endpoint, layout: str):
        self.endpoint = endpoint
        self.token_key = wire.endpoint_token(endpoint)
        self.gid = wire.gid(self.token_key)
        self.layout = layout
        self.sequence = 0
        self.dropped = 0
        self._publisher: Any = None
        self._lock = threading.Lock()

    def put(self, payload: bytes, timestamp_ns: int | None = None) -> int:
        """Send ``payload`` (CDR with its header); its sequence number, 0 if dropped."""
        publisher = self._publisher
        if publisher is None:
            self.dropped += 1
            return 0
        with self._lock:
            self.sequence += 1
            seq = self.sequence
        stamp = time.time_ns() if timestamp_ns is None else timestamp_ns
        publisher.put(payload, attachment=wire.encode_attachment(seq, stamp, self.gid,
                                                                 self.layout))
        return seq


class Ros2Session:
    """A Zenoh session speaking rmw_zenoh (see the module docstring). ``domain`` defaults
    to ``ROS_DOMAIN_ID``; ``layout`` is the attachment layout of every publisher
    (:data:`neck_ros2.wire.CURRENT` or the older ``NAMED``); ``type_hashes=False``
    writes ``TypeHashNotSupported`` where the hash goes, as Humble's rmw_zenoh does.
    Bad options raise :class:`neck_ros2.wire.WireError` here, before anything is opened."""

    def __init__(self, *, connect: Iterable[str] | None = None,
                 listen: Iterable[str] | None = None, domain: int | None = None,
                 allow_remote: bool = False, zenoh_config: Any = None,
                 layout: str = wire.CURRENT, type_hashes: bool = True, retry_s: float = 1.0):
        if layout not in wire.LAYOUTS:
            raise wire.WireError(f"layout is one of {wire.LAYOUTS}, got {layout!r}",
                                 where="layout")
        self.domain = domain_from_env() if domain is None else wire.check_domain(domain)
        self.layout = layout
        self.type_hashes = bool(type_hashes)
        # Zenoh ids are 1..16 bytes; a leading zero nibble would not survive str(zid).
        self.zid = "8" + secrets.token_hex(16)[1:]
        self.connect = [DEFAULT_ROUTER] if connect is None else list(connect)
        self._conf = build_config(connect, listen, allow_remote, zenoh_config, self.zid)
        self._retry_s = float(retry_s)
        self._next_id = 0
        self._lock = threading.Lock()
        self._declarations: list[Callable[[Any], list[Any]]] = []
        self._declared: list[Any] = []
        self.session: Any = None
        self.error: str | None = None     # why the last attempt to open failed
        self._closed = threading.Event()
        self._opener = threading.Thread(target=self._open, name="ros2-session", daemon=True)
        self._opener.start()

    @property
    def connected(self) -> bool:
        return self.session is not None

    def wait_open(self, timeout: float | None = None) -> bool:
        """Wait until the session has opened (the router answered); False on timeout."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while self.session is None and not self._closed.is_set():
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
        return self.session is not None

    def _open(self) -> None:
        while not self._closed.is_set():
            try:
                session = zenoh.open(self._conf)
            except zenoh.ZError as exc:
                self.error = str(exc)
                self._closed.wait(self._retry_s)
                continue
            with self._lock:
                if self._closed.is_set():
                    session.close()
                    return
                self.session = session
                for declare in self._declarations:
                    self._declared += declare(session)
            return

    def _declare(self, declare: Callable[[Any], list[Any]]) -> None:
        with self._lock:
            self._declarations.append(declare)
            if self.session is not None:
                self._declared += declare(self.session)

    def _hash(self, type_hash: str) -> str:
        return type_hash if self.type_hashes else "TypeHashNotSupported"

    def _entity_id(self) -> int:
        with self._lock:
            n, self._next_id = self._next_id, self._next_id + 1
            return n

    def node(self, name: str, namespace: str = "/", enclave: str = "/") -> wire.NodeId:
        """Declare a ROS node (its ``NN`` token); its endpoints take it as ``node``."""
        node = wire.NodeId(self.domain, self.zid, self._entity_id(), name, namespace, enclave)
        token = wire.node_token(node)
        self._declare(lambda s: [s.liveliness().declare_token(token)])
        return node

    def publisher(self, node: wire.NodeId, topic: str, ros_type: str, type_hash: str,
                  qos: wire.QoS | None = None) -> TopicPublisher:
        qos = qos or wire.QoS()
        ep = wire.Endpoint(node, self._entity_id(), wire.PUBLISHER, topic, ros_type,
                           self._hash(type_hash), qos)
        out = TopicPublisher(ep, self.layout)

        def declare(session: Any) -> list[Any]:
            reliability = (zenoh.Reliability.RELIABLE if qos.reliability == wire.RELIABLE
                           else zenoh.Reliability.BEST_EFFORT)
            options: dict[str, Any] = {"congestion_control": zenoh.CongestionControl.DROP,
                                       "reliability": reliability}
            if qos.durability == wire.TRANSIENT_LOCAL:
                pub = zenoh.ext.declare_advanced_publisher(
                    session, ep.key, cache=zenoh.ext.CacheConfig(max(qos.depth, 1)),
                    publisher_detection=True,
                    sample_miss_detection=zenoh.ext.MissDetectionConfig(
                        heartbeat=None, sporadic_heartbeat=HEARTBEAT_S), **options)
            else:
                pub = session.declare_publisher(ep.key, **options)
            token = session.liveliness().declare_token(out.token_key)
            out._publisher = pub
            return [pub, token]

        self._declare(declare)
        return out

    def subscription(self, node: wire.NodeId, topic: str, ros_type: str, type_hash: str,
                     on_sample: Callable[[bytes, bytes | None, str], None],
                     qos: wire.QoS | None = None, *, any_hash: bool = True) -> wire.Endpoint:
        """Declare a subscription; ``on_sample(payload, attachment, key)`` runs on Zenoh's
        thread for every sample from another session (keep it short: queue and return).
        ``any_hash`` also takes samples whose key carries another type hash (a ROS side
        built from other ``.msg`` files); the payload decides then."""
        ep = wire.Endpoint(node, self._entity_id(), wire.SUBSCRIPTION, topic, ros_type,
                           self._hash(type_hash), qos or wire.QoS())
        key = ep.key.rsplit("/", 1)[0] + "/*" if any_hash else ep.key
        token = wire.endpoint_token(ep)

        def handler(sample: Any) -> None:
            attachment = sample.attachment
            on_sample(sample.payload.to_bytes(),
                      None if attachment is None else attachment.to_bytes(), str(sample.key_expr))

        self._declare(lambda s: [
            s.declare_subscriber(key, handler, allowed_origin=zenoh.Locality.REMOTE),
            s.liveliness().declare_token(token)])
        return ep

    def close(self) -> None:
        """Undeclare every entity (their tokens vanish from the ROS graph) and close."""
        self._closed.set()
        self._opener.join()
        with self._lock:
            items, self._declared = self._declared, []
            session, self.session = self.session, None
        for item in reversed(items):
            try:
                item.undeclare()
            except Exception:   # already gone with a failed session
                pass
        if session is not None:
            session.close()

    def __enter__(self) -> Ros2Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
