"""``ReplicatedGraph``: a :class:`kg.Graph` that is one replica of a shared graph.

Owns the replica's CRDT state (:mod:`kg.replicated.crdt`) and keeps the inherited
in-process graph, the *view* every query, frame lookup and subscription reads, equal
to what that state stands for. It does not own the merge rules, the wire format or the
network (:mod:`kg.replicated.sync`, :mod:`kg.replicated.transport`).

One apply path. Every change, local or remote, runs inside ``Graph._apply`` under the
graph lock and records its events through the same raw operations, so subscribers get
the same :class:`kg.Event` objects for a peer's change as for their own:

* a **local** mutation first runs the ordinary handler, with all of ``Graph``'s checks
  and errors (a replica refuses what a single graph refuses, judged on its own view);
  if it changed the view, the matching delta gets a fresh stamp, is merged into the
  CRDT state and waits in the outbox;
* a **remote** delta is merged into the CRDT state, and the elements it touched are
  *reconciled*: the view is brought to what the state now says, removing edges before
  their nodes and adding nodes before their edges. A peer's message is merged delta by
  delta, in the order its changes were made, so without conflicts subscribers here get
  the events the peer's own subscribers got. A conflict shows as what it decided: an
  edge that appears and is dropped again, a node whose type changes (removed with its
  edges, added again with the winning type). State fetched by anti-entropy (a join, a
  lost message, a healed partition) brings the net change at once: subscribers see
  where the graph ended up, not every step taken while this replica was away.

Transactions keep their meaning: the deltas of a committed transaction go out as one
message (a peer applies them in one step too), and a rollback undoes the CRDT changes
with the view (the state's journal) and drops the unsent deltas.

The frame forest. Transform edges must stay a forest; the CRDT keeps the older link
of a loop (minimum spanning forest by creation stamp, see :mod:`kg.replicated.crdt`).
The view maintains it incrementally: a new link that closes a loop displaces the
newest link on the loop if it is older than that, else it is *shadowed*; when a link
goes away the shadowed links are tried again, oldest first. ``check_replica()``
compares the result with the state's from-scratch answer.
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

from ..errors import InvalidValue, SchemaError
from ..graph import Graph
from ..model import TEXT, TRANSFORM, Edge, Node
from . import codec
from .config import check_name
from .crdt import HLC, State, edge_delta, node_delta

__all__ = ["ReplicatedGraph"]

Key = tuple
_MERGE = "\0merge"  # the internal op remote deltas travel through Graph._apply with


def _check_replica_id(value: object) -> str:
    # It names a key expression chunk and breaks ties between stamps.
    if not isinstance(value, str) or not value or not all(c.isalnum() or c in "-_" for c in value):
        raise InvalidValue(f"a replica id is letters, digits, '-' and '_', got {value!r}", where="replica_id")
    return value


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
        self._tw: dict[Key, tuple] = {}        # view transform -> its weight (creation stamp)
        self._hidden: dict[Key, None] = {}     # live transforms shadowed by older links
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
                f"nodes={len(self._nodes)} edges={len(self._edges)}>")

    # -- the network face ---------------------------------------------------------

    @property
    def endpoint(self) -> str | None:
        """Where peers can connect to this replica: the first of :attr:`endpoints`, the
        endpoints it really listens on (own port first), or None if it listens nowhere."""
        return self.endpoints[0] if self.endpoints else None

    def peers(self) -> list[str]:
        """Replica ids of the peers whose liveliness this replica currently sees."""
        return self._replicator.peer_ids() if self._replicator else []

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
            self._rebuild_forest_index()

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
        pose = self._edges[key].content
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
            self._merge((d,), unit)

    def _merge(self, deltas: list[tuple], unit: int) -> None:
        journal: list = []
        touched_nodes, touched_edges = self._crdt.merge(deltas, journal)
        if journal:
            self._journal.append((unit, journal))
        self._reconcile(touched_nodes, touched_edges)

    # -- bringing the view to the state ------------------------------------------------

    def _reconcile(self, nodes: dict[str, None], edges: dict[Key, None]) -> None:
        crdt = self._crdt
        repair = False
        for n in nodes:
            have = self._nodes.get(n)
            if have is not None and have.type != crdt.node_type(n):
                repair |= self._drop_node(n)
        for n in nodes:
            want = crdt.node_type(n)
            if want is not None and n not in self._nodes:
                self._raw_add_node(Node(n, want))
        inserts = []
        for k in edges:
            view = crdt.edge_view(k)
            have = self._edges.get(k)
            if k[2] == TEXT:
                if view is None:
                    if have is not None:
                        self._raw_remove_edge(k)
                elif have is None:
                    inserts.append((k, view))
                continue
            if k in self._hidden:
                del self._hidden[k]
                if view is not None:
                    inserts.append((k, view))
            elif view is None:
                if have is not None:
                    self._raw_remove_edge(k)
                if k in self._tw:  # (a local removal has already taken it from the view)
                    del self._tw[k]
                    repair = True
            elif have is None:
                inserts.append((k, view))
            elif k not in self._tw:
                # A local creation, already in the view: the handler found no loop, and
                # the newest link between two trees belongs to the forest.
                self._tw[k] = view[0]
            elif view[0] > self._tw[k] and self._hidden:
                # Younger now (its oldest creation went away): it may no longer
                # belong in the forest, so place it again.
                self._raw_remove_edge(k)
                del self._tw[k]
                repair = True
                inserts.append((k, view))
            else:
                self._tw[k] = view[0]
                if have.content != view[1]:
                    self._raw_put_edge(Edge(k[0], k[1], TRANSFORM, view[1]))
        if repair and self._hidden:
            self._repair()
        for k, view in inserts:
            if k[2] == TEXT:
                self._raw_put_edge(Edge(k[0], k[1], TEXT, k[3]))
            else:
                self._insert_transform(k, view[0], view[1])

    def _drop_node(self, n: str) -> bool:
        """Remove a node and its view edges, as a local removal would; True if a
        transform went (shadowed links may fit now)."""
        incident = {**self._out.get(n, {}), **self._in.get(n, {})}
        transforms = False
        for key in sorted(incident, key=incident.__getitem__):
            if key[2] == TRANSFORM:
                del self._tw[key]
                transforms = True
            self._raw_remove_edge(key)
        self._raw_remove_node(n)
        return transforms

    def _link(self, a: str, b: str) -> Key:
        key = (a, b, TRANSFORM, None)
        return key if key in self._edges else (b, a, TRANSFORM, None)

    def _insert_transform(self, k: Key, weight: tuple, pose: Any) -> None:
        s, t = k[0], k[1]
        frames = self._frames
        if frames.root(s) == frames.root(t):
            path = frames.path(s, t)
            links = [self._link(a, b) for a, b in zip(path, path[1:])]
            newest = max(links, key=self._tw.__getitem__)
            if self._tw[newest] < weight:
                self._hidden[k] = None  # every link on the loop is older
                return
            self._raw_remove_edge(newest)
            del self._tw[newest]
            self._hidden[newest] = None
        self._raw_put_edge(Edge(s, t, TRANSFORM, pose))
        self._tw[k] = weight

    def _repair(self) -> None:
        crdt, frames = self._crdt, self._frames
        views = {k: crdt.edge_view(k) for k in self._hidden}
        for k in sorted(views, key=lambda k: views[k][0]):
            if frames.root(k[0]) != frames.root(k[1]):
                del self._hidden[k]
                self._raw_put_edge(Edge(k[0], k[1], TRANSFORM, views[k][1]))
                self._tw[k] = views[k][0]

    def _rebuild_forest_index(self) -> None:
        crdt = self._crdt
        self._tw = {k: crdt.edge_view(k)[0] for k in self._by_kind[TRANSFORM]}
        self._hidden = {}
        for k in crdt.edges:
            if k[2] == TRANSFORM and k not in self._tw and crdt.edge_view(k) is not None:
                self._hidden[k] = None

    # -- consistency (tests, debugging) --------------------------------------------------

    def check_replica(self) -> None:
        """Assert that the view is exactly what the CRDT state stands for."""
        with self._lock:
            self._check_invariants()
            self._crdt.check()
            want = self._crdt.materialize()
            assert {n.id: n.type for n in self._nodes.values()} == want["nodes"]
            assert sorted(k for k in self._edges if k[2] == TEXT) == want["text"]
            assert {k: e.content for k, e in self._edges.items() if k[2] == TRANSFORM} == want["transforms"]
            assert self._tw == {k: self._crdt.edge_view(k)[0] for k in want["transforms"]}
            live = {k for k in self._crdt.edges if k[2] == TRANSFORM and self._crdt.edge_view(k)}
            assert set(self._hidden) == live - set(want["transforms"])
