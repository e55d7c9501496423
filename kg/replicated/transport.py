"""The Zenoh side of the replicated graph: the session, key expressions, raw payloads.

The only ``import zenoh`` in ``kg``. It moves opaque payloads (:mod:`kg.replicated.codec`
makes them) and reports what arrives to a *sink* (:class:`kg.replicated.sync.Replicator`),
without interpreting them or keeping any graph state. Key expressions, under the graph
name ``NAME`` (default ``neck``)::

    NAME/kg/ops/<replica>      put: a batch of deltas (one per local change or transaction)
    NAME/kg/state/<replica>    queryable: "?digest" -> bucket digests,
                               "?buckets=1,7,..." -> those buckets' elements, "" -> all
    NAME/kg/alive/<replica>    liveliness token: a peer appearing (join, partition healed)

:func:`build_config` turns a replica's arguments into a ``zenoh.Config`` (defaults and
access control: :mod:`kg.replicated.config`).
"""

from __future__ import annotations

import json
import logging
import os
import re
import socket
import threading
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Protocol

import zenoh

from ..errors import InvalidValue
from .config import DEFAULT_ENDPOINT, check_name, free_endpoint, is_loopback
from .throttle import LogThrottle

__all__ = ["ZenohTransport", "Sink", "build_config"]

logger = logging.getLogger("kg.replicated")

class Sink(Protocol):
    """What the transport reports to (called on Zenoh's threads: keep them short)."""

    def on_message(self, payload: bytes, origin: str) -> None: ...
    def on_peer(self, replica: str, alive: bool) -> None: ...
    def digest_reply(self) -> bytes: ...
    def state_reply(self, buckets: list[int] | None) -> bytes: ...


def _concrete(endpoint: str) -> str:
    # Port 0 is resolved here so that the configured endpoint names a port; where the
    # session really listens is then read back from Zenoh (see ZenohTransport.open).
    if endpoint.startswith("tcp/") and endpoint.split("#", 1)[0].endswith(":0"):
        host = endpoint[4:].split("#", 1)[0].rsplit(":", 1)[0]
        if host not in ("[::]", "0.0.0.0"):
            return free_endpoint(host.strip("[]")) + endpoint[len(endpoint.split("#", 1)[0]):]
    return endpoint


def _endpoints(value: Any, where: str) -> list[str]:
    if isinstance(value, str):
        value = [value]
    items = list(value)
    for e in items:
        if not isinstance(e, str) or "/" not in e:
            raise InvalidValue(f"a Zenoh endpoint looks like tcp/127.0.0.1:7447, got {e!r}", where=where)
    return items


def build_config(*, listen: Iterable[str] | str | None = None, connect: Iterable[str] | str | None = None,
                 scouting: bool = False, mode: str = "peer", zenoh_config: Any = None,
                 allow_remote: bool = False) -> tuple[zenoh.Config, list[str], bool]:
    """The session's ``zenoh.Config``, the endpoints it listens on (its own first) and
    whether it should expect to reach a peer at once (see :mod:`kg.replicated.config`)."""
    if mode not in ("peer", "client"):
        raise InvalidValue(f"mode must be 'peer' or 'client', got {mode!r}", where="mode")
    if isinstance(zenoh_config, zenoh.Config):
        conf = zenoh_config
    elif isinstance(zenoh_config, (str, os.PathLike)):
        path = Path(zenoh_config)
        if not path.is_file():
            raise InvalidValue(f"no Zenoh config file at {str(path)!r}", where="zenoh_config")
        try:
            conf = zenoh.Config.from_file(str(path))
        except zenoh.ZError as exc:
            raise InvalidValue(f"{path}: {zenoh_cause(exc)}", where="zenoh_config") from None
    else:
        conf = zenoh.Config()
        for key, value in (zenoh_config or {}).items():
            _insert(conf, key, value)
    user_listen = _for_mode(_given(conf, "listen/endpoints"), mode)
    zero_config = listen is None and connect is None and zenoh_config is None
    _insert(conf, "mode", mode)
    if listen is not None:
        listening = [_concrete(e) for e in _endpoints(listen, "listen")]
    elif isinstance(user_listen, list):
        listening = [_concrete(e) for e in user_listen]
    elif zero_config:
        listening = [DEFAULT_ENDPOINT, _concrete("tcp/127.0.0.1:0")]
    else:
        listening = [_concrete("tcp/127.0.0.1:0")] if mode == "peer" else []
    if not allow_remote:
        exposed = [e for e in listening if not is_loopback(e)]
        if exposed:
            raise InvalidValue(
                f"listening on {exposed} lets other machines write to the graph: pass "
                "allow_remote=True (and restrict writers with access control, see "
                "kg.replicated.config)", where="listen")
    _insert(conf, "listen/endpoints", listening)
    expect_peers = False
    if zero_config:
        _insert(conf, "listen/exit_on_failure", False)  # another process has the default port
        _insert(conf, "connect/endpoints", [DEFAULT_ENDPOINT])
        _insert(conf, "connect/exit_on_failure", False)
        expect_peers = _someone_listens(DEFAULT_ENDPOINT)
    elif connect is not None:
        _insert(conf, "connect/endpoints", _endpoints(connect, "connect"))
        expect_peers = bool(connect)
    else:
        expect_peers = bool(_for_mode(json.loads(conf.get_json("connect/endpoints")), mode))
    if json.loads(conf.get_json("scouting/delay")) is None:
        # Zenoh's open() would wait up to 500 ms for peers it connects to in the
        # background; the replicator waits for its peers itself (join_timeout).
        _insert(conf, "scouting/delay", 0)
    _insert(conf, "scouting/multicast/enabled", bool(scouting))
    if zenoh_config is None:
        # The messages are small; shared-memory segments would only leave files in
        # /dev/shm behind a replica that was killed.
        _insert(conf, "transport/shared_memory/enabled", False)
    # The admin space is where a session reports the locators it really listens on (a
    # listen that failed is not among them). It would answer peers too, and tell them
    # more than that (see kg.replicated.config), so their queries on @/** are denied.
    _insert(conf, "adminspace/enabled", True)
    _deny_remote_admin(conf)
    own = [e for e in listening if e != DEFAULT_ENDPOINT] + [e for e in listening if e == DEFAULT_ENDPOINT]
    return conf, own, expect_peers


def _given(conf: zenoh.Config, key: str) -> Any:
    """The value of ``key`` in ``conf``, or None where it is Zenoh's own default (for
    ``listen/endpoints`` a per-mode map that would listen on every interface)."""
    value = json.loads(conf.get_json(key))
    return None if value == json.loads(zenoh.Config().get_json(key)) else value


def _for_mode(endpoints: Any, mode: str) -> Any:
    """A config's ``listen`` or ``connect`` endpoints for ``mode``: Zenoh takes a list, or a
    map from mode (router, peer, client; its parser refuses any other key) to a list."""
    return endpoints.get(mode) if isinstance(endpoints, dict) else endpoints


ADMIN_RULE = "kg-no-remote-admin"


def _deny_remote_admin(conf: zenoh.Config) -> None:
    """Unless the config enables an ``access_control`` of its own, enable one that allows
    everything but queries on ``@/**`` arriving from peers (the session's own queries are
    not filtered: the replica still reads its locators). A config's own section is left
    as it is: with eclipse-zenoh 1.10.2 a subject matching every peer, added next to
    subjects by interface, disables the rules of both (so its author adds the rule, see
    :mod:`kg.replicated.config`)."""
    acl = json.loads(conf.get_json("access_control"))
    if acl.get("enabled"):
        return
    subject = ADMIN_RULE + "-everyone"  # a subject with no attributes matches every peer
    _insert(conf, "access_control", {
        "enabled": True, "default_permission": "allow",
        "rules": [{"id": ADMIN_RULE, "permission": "deny", "flows": ["ingress"],
                   "messages": ["query"], "key_exprs": ["@/**"]}],
        "subjects": [{"id": subject}],
        "policies": [{"rules": [ADMIN_RULE], "subjects": [subject]}]})


def _locator(endpoint: str) -> str:
    """``proto/address`` of an endpoint, without its ``?metadata`` and ``#config``."""
    return endpoint.split("#", 1)[0].split("?", 1)[0]


def _held(asked: list[str], locators: list[str] | None) -> list[str]:
    """The endpoints of ``asked`` (in that order) that the session holds, then any other
    locator it reports (a wildcard address is reported per interface). A listen that
    failed - the default port taken by another process, ``exit_on_failure`` off - is
    left out; with no report at all (``locators`` None) ``asked`` is all there is."""
    if locators is None:
        return list(asked)
    held = [e for e in asked if _locator(e) in locators]
    named = {_locator(e) for e in held}
    return held + [loc for loc in locators if loc not in named]


def _someone_listens(endpoint: str) -> bool:
    host, _, port = endpoint[len("tcp/"):].rpartition(":")
    try:
        with socket.create_connection((host, int(port)), timeout=0.2):
            return True
    except OSError:
        return False


_RUST_AT = re.compile(r"\s+at \S+\.rs:\d+\.?")


def zenoh_cause(exc: BaseException) -> str:
    """A Zenoh error as one line: without the Rust source locations (build paths) its
    messages carry, whitespace collapsed."""
    return " ".join(_RUST_AT.sub("", str(exc)).split()) or type(exc).__name__


def _insert(conf: zenoh.Config, key: str, value: Any) -> None:
    try:
        conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise InvalidValue(f"Zenoh config {key}: {zenoh_cause(exc)}",
                           where="zenoh_config") from None


def _origin(key_expr: Any) -> str:
    """The replica id a key expression ends with (what the sender says it is)."""
    return str(key_expr).rsplit("/", 1)[-1]


def _buckets(params: Any) -> list[int] | None:
    """The buckets a state query asks for (None: everything)."""
    text = params.get("buckets")
    if text is None:
        return None
    try:
        return [int(b) for b in text.split(",") if b]
    except ValueError:
        raise ValueError(f"buckets must be integers separated by commas, got {text[:80]!r}") from None


class ZenohTransport:
    """One replica's Zenoh session (see the module docstring for keys and config)."""

    def __init__(self, name: str, replica_id: str, **config: Any):
        self.name = check_name(name)
        self.replica_id = replica_id
        self.mode = config.get("mode", "peer")
        # The endpoints asked for (own first); open() keeps those the session holds.
        self.config, self.endpoints, self.expect_peers = build_config(**config)
        self.session: zenoh.Session | None = None
        self.counters = {"puts": 0, "put_bytes": 0, "samples": 0, "sample_bytes": 0,
                         "queries": 0, "replies": 0, "reply_bytes": 0, "served": 0}
        self._entities: list[Any] = []
        self._count_lock = threading.Lock()  # callbacks run on several Zenoh threads
        self._throttle = LogThrottle(logger)

    def _count(self, name: str, nbytes: str, size: int) -> None:
        with self._count_lock:
            self.counters[name] += 1
            self.counters[nbytes] += size

    def _where(self) -> str:
        """The endpoints the session was asked to listen on and connect to, in words."""
        parts = []
        for what, key in (("listening on", "listen/endpoints"),
                          ("connecting to", "connect/endpoints")):
            try:
                eps = json.loads(self.config.get_json(key))
            except (zenoh.ZError, ValueError):
                eps = None
            if isinstance(eps, list) and eps:
                parts.append(f"{what} {', '.join(map(str, eps))}")
        return "; ".join(parts) or "no endpoint"

    def _key(self, kind: str, replica: str | None = None) -> str:
        return f"{self.name}/kg/{kind}/{replica or '*'}"

    def open(self, sink: Sink) -> None:
        try:
            session = zenoh.open(self.config)
        except zenoh.ZError as exc:
            raise ConnectionError(f"cannot open the Zenoh session ({self._where()}): "
                                  f"{zenoh_cause(exc)}") from None
        self.session = session
        self.endpoints = _held(self.endpoints, self._locators(session))
        me = self.replica_id

        def on_sample(sample: Any) -> None:
            payload = sample.payload.to_bytes()
            self._count("samples", "sample_bytes", len(payload))
            sink.on_message(payload, _origin(sample.key_expr))

        def on_query(query: Any) -> None:
            self._count("served", "served", 0)
            params = query.parameters
            digest = "digest" in params
            try:
                buckets = None if digest else _buckets(params)
            except ValueError as exc:  # a peer's malformed query: no answer, one line a minute
                self._throttle.warn("a peer's query", f"kg replica {me}: ignored a malformed "
                                    "query", exc)
                return
            try:
                payload = sink.digest_reply() if digest else sink.state_reply(buckets)
                query.reply(self._key("state", me), payload)
            except Exception as exc:
                self._throttle.warn("a peer's query", f"kg replica {me}: could not answer a "
                                    "query", exc, exc_info=True)

        def on_alive(sample: Any) -> None:
            replica = _origin(sample.key_expr)
            if replica != me:
                sink.on_peer(replica, sample.kind == zenoh.SampleKind.PUT)

        self._publisher = session.declare_publisher(
            self._key("ops", me), congestion_control=zenoh.CongestionControl.BLOCK)
        self._entities = [
            session.declare_subscriber(self._key("ops"), on_sample, allowed_origin=zenoh.Locality.REMOTE),
            session.declare_queryable(self._key("state", me), on_query),
            session.liveliness().declare_token(self._key("alive", me)),
            session.liveliness().declare_subscriber(self._key("alive"), on_alive, history=True),
            self._publisher,
        ]

    def _locators(self, session: zenoh.Session) -> list[str] | None:
        """The locators the session listens on, from its admin space (None: no answer)."""
        try:
            for reply in session.get(f"@/{session.zid()}/{self.mode}", timeout=2.0):
                if reply.ok is not None:
                    info = json.loads(reply.ok.payload.to_bytes())
                    return [str(loc) for loc in info.get("locators", [])]
        except (zenoh.ZError, ValueError, AttributeError) as exc:
            logger.warning("kg replica %s: cannot read where Zenoh listens (%s); reporting "
                           "the configured endpoints", self.replica_id, exc)
        return None

    def publish(self, payload: bytes) -> None:
        if self.session is None:
            return
        self._publisher.put(payload)
        self._count("puts", "put_bytes", len(payload))

    def _get(self, replica: str | None, parameters: str, timeout: float) -> list[tuple[str, bytes]]:
        """The replies to a state query: ``(origin, payload)`` each."""
        if self.session is None:
            return []
        selector = self._key("state", replica) + (f"?{parameters}" if parameters else "")
        self._count("queries", "queries", 0)
        out = []
        for reply in self.session.get(selector, target=zenoh.QueryTarget.ALL,
                                      consolidation=zenoh.ConsolidationMode.NONE, timeout=timeout,
                                      allowed_destination=zenoh.Locality.REMOTE):
            if reply.ok is not None:
                payload = reply.ok.payload.to_bytes()
                self._count("replies", "reply_bytes", len(payload))
                out.append((_origin(reply.ok.key_expr), payload))
        return out

    def digests(self, replica: str | None = None, timeout: float = 2.0) -> list[tuple[str, bytes]]:
        return self._get(replica, "digest", timeout)

    def states(self, replica: str | None = None, buckets: list[int] | None = None,
               timeout: float = 2.0) -> list[tuple[str, bytes]]:
        params = "" if buckets is None else "buckets=" + ",".join(map(str, buckets))
        return self._get(replica, params, timeout)

    def peers(self) -> int:
        """How many Zenoh nodes this session has a link to."""
        if self.session is None:
            return 0
        return len(self.session.info.peers_zid()) + len(self.session.info.routers_zid())

    def close(self) -> None:
        session, self.session = self.session, None
        if session is None:
            return
        for entity in reversed(self._entities):
            try:
                entity.undeclare()
            except Exception:  # already gone with a broken session; closing is what matters
                pass
        self._entities = []
        session.close()
