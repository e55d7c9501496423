"""``ReplicatedGraph``: a :class:`kg.Graph` that is one replica of a shared graph.

The replica holds a CRDT state (:mod:`kg.replicated.crdt`) and keeps the inherited
in-process graph - the view every query, frame lookup and subscription reads - equal
to what that state stands for. The rule: every change, local or a peer's, runs through
``Graph._apply`` under the graph lock and records its events through the same primitive
operations, so a subscriber cannot tell a peer's change from a local one. A local
mutation is checked as a single graph checks it, then stamped, merged and queued to go
out; a peer's deltas are merged one by one and the view reconciled
(:mod:`kg.replicated.reconcile`). Why it is built so: docs/design.md, "Knowledge graph".
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from ..errors import InvalidValue, SchemaError
from ..graph import Graph
from ..model import TEXT, TRANSFORM
from . import codec
from .config import check_name
from .crdt import State, edge_delta, node_delta
from .hlc import HLC
from .reconcile import Reconciler

__all__ = ["ReplicatedGraph", "ReplicaFailed"]

_MERGE = "\0merge"  # the internal op remote deltas travel through Graph._apply with


def _check_replica_id(value: object) -> str:
    # It names a key expression chunk and breaks ties between stamps.
    if not isinstance(value, str) or not value or not all(c.isalnum() or c in "-_" for c in value):
        raise InvalidValue(f"a replica id is letters, digits, '-' and '_', got {value!r}", where="replica_id")
    return value


class ReplicaFailed(RuntimeError):
    """The replica's merging thread died (``cause``): it no longer follows its peers. Not
    an ``OSError``: no network or port failed, and nothing is gained by retrying."""

    kind = "kg_replica"

    def __init__(self, replica_id: str, cause: BaseException):
        super().__init__(f"replica {replica_id} stopped merging its peers' changes "
                         f"({type(cause).__name__}: {cause})")
        self.replica_id = replica_id
        self.cause = cause


class ReplicatedGraph(Graph):
    """One replica of the graph ``name``, shared over Zenoh (see :mod:`kg.replicated`).

    ``listen`` / ``connect``: Zenoh endpoints (``"tcp/127.0.0.1:7447"``); ``scouting``:
    multicast discovery; ``mode``: ``"peer"`` or ``"client"`` (of a Zenoh router);
    ``zenoh_config``: a JSON5 file, a ``zenoh.Config`` or ``{path: value}`` applied
    first (authentication, access control); ``allow_remote``: permit listening on
    non-loopback interfaces. ``join_timeout``: how long the constructor waits for the
    peers' state; ``sync_interval``: seconds between anti-entropy rounds.
    ``detached=True`` makes a replica without a network: :meth:`take_outgoing` hands
    out the messages it would send and :meth:`receive` takes a peer's (tests, tools).
    ``wall_clock`` (nanoseconds) feeds the hybrid logical clock.
    """

    def __init__(self, name: str = "neck", *, listen: Any = None, connect: Any = None,
                 scouting: bool = False, mode: str = "peer", zenoh_config: Any = None,
                 allow_remote: bool = False, replica_id: str | None = None,
                 join_timeout: float = 3.0, sync_interval: float = 2.0, detached: bool = False,
                 wall_clock: Callable[[], int] | None = None, frame_cache: bool = True):
        super().__init__(frame_cache=frame_cache)
        self.name = check_name(name)
        self.replica_id = _check_replica_id(replica_id) if replica_id is not None else uuid.uuid4().hex[:16]
        self._crdt = State()
        self._hlc = HLC(self.replica_id, wall_clock)
        self._view = Reconciler(self._crdt, self._store, add_node=self._raw_add_node,
                                remove_node=self._raw_remove_node, put_edge=self._raw_put_edge,
                                remove_edge=self._raw_remove_edge)
        self._journal: list[tuple[int, list]] = []   # (unit mark, CRDT undo) of the open tx
        self._pending: list[tuple[int, list]] = []   # (unit mark, deltas) of the open tx
        self._outbox: list[tuple] = []                # committed deltas not yet sent
        self._sent: list[bytes] = []                  # detached: what would have gone out
        self._sent_count = 0
        for op, handler in list(self._handlers.items()):
            self._handlers[op] = self._local(op, handler)
        self._handlers[_MERGE] = self._do_merge
        self._replicator = None
        self.endpoints: list[str] = []
        if detached:
            return
        try:
            from .transport import ZenohTransport
        except ImportError as exc:  # pragma: no cover - exercised without zenoh installed
            raise ImportError("kg.replicated needs Zenoh: pip install -e '.[zenoh]' "
                              f"(eclipse-zenoh), from the checkout ({exc})") from exc
        from .sync import Replicator

        transport = ZenohTransport(name, self.replica_id, listen=listen, connect=connect,
                                   scouting=scouting, mode=mode, zenoh_config=zenoh_config,
                                   allow_remote=allow_remote)
        self._replicator = Replicator(self, transport, join_timeout=join_timeout,
                                      sync_interval=sync_interval)
        self._replicator.start()
        self.endpoints = list(transport.endpoints)  # what the open session really holds

    def __repr__(self) -> str:
        return (f"<ReplicatedGraph {self.name!r} replica={self.replica_id} "
                f"nodes={len(self._store.nodes)} edges={len(self._store.edges)}>")

    # -- the network face ---------------------------------------------------------

    @property
    def endpoint(self) -> str | None:
        """Where peers can connect to this replica: the first of :attr:`endpoints`, the
        endpoints it really listens on (own port first), or None if it listens nowhere."""
        return self.endpoints[0] if self.endpoints else None

    def peers(self) -> list[str]:
        """Replica ids of the peers whose liveliness this replica currently sees."""
        return self._replicator.peer_ids() if self._replicator else []

    @property
    def failed(self) -> BaseException | None:
        """What stopped this replica following its peers (its merging thread died), or None.
        Its graph still answers, from a state that no longer changes with the peers'."""
        return self._replicator.failed if self._replicator else None

    def check_health(self) -> None:
        """Raise :class:`ReplicaFailed` if this replica no longer follows its peers."""
        failed = self.failed
        if failed is not None:
            raise ReplicaFailed(self.replica_id, failed) from failed

    def sync(self, timeout: float | None = 5.0) -> bool:
        """Run an anti-entropy round now and wait for it (False on timeout)."""
        return self._replicator.sync(timeout) if self._replicator else True

    @property
    def stats(self) -> dict[str, int]:
        """Transport counters (puts, samples, queries, replies, bytes) and sync rounds."""
        r = self._replicator
        if r is None:
            return {"puts": self._sent_count}
        return {**r.transport.counters, "rounds": r.rounds, "repairs": r.repairs, "rejected": r.rejected}

    def digest(self) -> str:
        """A fingerprint of the replica's state: equal on replicas that converged."""
        return "".join(f"{h:032x}" for h in self._digest())

    def close(self) -> None:
        """Leave the network (the graph stays usable, locally only). Idempotent."""
        if self._replicator is not None:
            self._replicator.close()

    def __enter__(self) -> ReplicatedGraph:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], **options: Any) -> ReplicatedGraph:
        from ..files import graph_from_dict

        return graph_from_dict(data, cls(**options))  # type: ignore[return-value]

    # -- detached replicas ----------------------------------------------------------

    def take_outgoing(self) -> list[bytes]:
        """Detached: the messages made since the last call (oldest first)."""
        with self._lock:
            out, self._sent = self._sent, []
        return out

    def receive(self, payload: bytes) -> None:
        """Merge a peer's message (any of :meth:`take_outgoing`'s, or a state reply)."""
        self._receive(codec.decode(payload)[1])

    def state_message(self) -> bytes:
        """This replica's whole state as one message (what a joining peer fetches)."""
        return codec.encode(self.replica_id, self._state_deltas(None))

    # -- used by the replicator -------------------------------------------------------

    def _receive(self, deltas: list[tuple]) -> None:
        Graph._apply(self, {"op": _MERGE, "deltas": deltas})

    def _digest(self) -> list[int]:
        with self._lock:
            return list(self._crdt.digest)

    def _diff_buckets(self, other: list[int]) -> list[int]:
        with self._lock:
            return self._crdt.diff_buckets(other)

    def _state_deltas(self, buckets: list[int] | None) -> list[tuple]:
        with self._lock:
            return list(self._crdt.elements(buckets))

    # -- the mutation path ----------------------------------------------------------

    def _apply(self, mutation: Mapping[str, Any]) -> list:
        if mutation.get("op") == _MERGE:
            raise SchemaError(f"unknown op {mutation.get('op')!r}", where="op")
        events = super()._apply(mutation)
        self._flush()
        return events

    @contextmanager
    def transaction(self) -> Iterator[ReplicatedGraph]:
        with super().transaction():
            yield self
        self._flush()

    def _publish(self, pending: list) -> None:
        # Called by Graph under the lock at the moment a change commits.
        for _, deltas in self._pending:
            self._outbox.extend(deltas)
        self._pending = []
        self._journal = []
        super()._publish(pending)

    def _rollback(self, mark: int, seq: int) -> None:
        super()._rollback(mark, seq)
        undone = [j for m, j in self._journal if m >= mark]
        self._journal = [(m, j) for m, j in self._journal if m < mark]
        self._pending = [(m, d) for m, d in self._pending if m < mark]
        if undone:
            for journal in reversed(undone):
                self._crdt.restore(journal)
            self._view.rebuild()

    def _flush(self) -> None:
        if not self._outbox:
            return  # unlocked peek: whoever commits next flushes its own deltas
        with self._lock:
            deltas, self._outbox = self._outbox, []
            if not deltas:
                return
            if self._replicator is None:
                self._sent.append(codec.encode(self.replica_id, deltas))
                self._sent_count += 1
                return
        self._replicator.publish(deltas)

    def _local(self, op: str, handler: Callable[[Mapping[str, Any]], None]) -> Callable:
        def run(mutation: Mapping[str, Any]) -> None:
            unit = len(self._tx)  # type: ignore[arg-type]
            handler(mutation)
            if len(self._tx) == unit:  # type: ignore[arg-type]
                return  # a no-op (duplicate edge, same pose): nothing to tell anyone
            deltas = self._delta_for(op, mutation)
            self._merge(deltas, unit)
            self._pending.append((unit, deltas))
        return run

    def _delta_for(self, op: str, m: Mapping[str, Any]) -> list[tuple]:
        now, crdt = self._hlc.now, self._crdt
        if op == "add_node":
            return [node_delta(m["id"], None, ((now(), m["type"]),))]
        if op == "remove_node":
            return [node_delta(m["id"], now())]
        s, t = m["source"], m["target"]
        if op == "add_edge":
            c = now()
            return [edge_delta((s, t, TEXT, m["content"]), None,
                               ((c, crdt.incarnation(s), crdt.incarnation(t), c, None),))]
        if op == "remove_edge":
            return [edge_delta((s, t, TEXT, m["content"]), now())]
        key = (s, t, TRANSFORM, None)
        if op == "remove_transform":
            return [edge_delta(key, now())]
        pose = self._store.edges[key].content
        live = crdt.live_reg(key)
        if live is not None:  # moving a frame: a write into the register the view shows
            c, reg = live
            return [edge_delta(key, None, ((c, reg[0], reg[1], now(), pose),))]
        c = now()
        return [edge_delta(key, None, ((c, crdt.incarnation(s), crdt.incarnation(t), c, pose),))]

    def _do_merge(self, m: Mapping[str, Any]) -> None:
        # One delta at a time: a message is one change (or one transaction) at its
        # origin, its deltas in the order they were made, so merging them in turn gives
        # subscribers here the events the origin's subscribers got.
        observe = self._hlc.observe
        unit = len(self._tx)  # type: ignore[arg-type]
        for d in m["deltas"]:
            if d[2] is not None:
                observe(d[2])
            for entry in d[3]:
                observe(entry[0])
                if d[0] == "e":
                    observe(entry[3])
            self._merge([d], unit)

    def _merge(self, deltas: list[tuple], unit: int) -> None:
        journal: list = []
        touched_nodes, touched_edges = self._crdt.merge(deltas, journal)
        if journal:
            self._journal.append((unit, journal))
        self._view.reconcile(touched_nodes, touched_edges)

    # -- consistency (tests, debugging) --------------------------------------------------

    def check_replica(self) -> None:
        """Assert that the view is exactly what the CRDT state stands for."""
        with self._lock:
            self._check_invariants()
            self._crdt.check()
            want = self._crdt.materialize()
            store = self._store
            assert {n.id: n.type for n in store.nodes.values()} == want["nodes"]
            assert sorted(k for k in store.edges if k[2] == TEXT) == want["text"]
            assert {k: e.content for k, e in store.edges.items()
                    if k[2] == TRANSFORM} == want["transforms"]
            self._view.check(want["transforms"])
