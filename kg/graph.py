"""``Graph``: the in-process knowledge graph.

Owns the storage (nodes, edges and the indexes the queries use), the graph rules
(see :mod:`kg.base`), the lock, transactions, and the wiring of changes into the
frame tree (:mod:`kg.frames`) and the event queue (:mod:`kg.events`).

Threading. One ``RLock`` guards all state; every query and every mutation takes it,
so readers never see a half-applied change and the frame cache is only touched
under it. Callbacks run outside it (see :mod:`kg.events` for why and how).

How a change happens. ``_apply(mutation)`` takes the lock and runs the op's handler.
A handler validates everything first and then calls the *raw* operations
(``_raw_add_node``, ``_raw_remove_node``, ``_raw_put_edge``, ``_raw_remove_edge``);
each raw operation makes one primitive change and records one :class:`Event`, with
the subscriptions it matches evaluated right then (so ``source_type`` sees the node
that a cascade is about to remove). The record of the open transaction doubles as
the undo log: to roll back, the events are inverted in reverse order. On commit the
events go to the dispatcher's queue while the lock is still held (fixing the order),
and are delivered after it is released.

Rollback restores the content of the graph, not necessarily the iteration order of
the items it restores (they are re-inserted at the end).

Not owned here: pose math and caching (:mod:`kg.frames`), event filters and delivery
(:mod:`kg.events`), files (:mod:`kg.files`).
"""

from __future__ import annotations

import itertools
import threading
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from typing import Any

import numpy as np

from .base import GraphBase
from .errors import (
    EdgeNotFound,
    FrameLoop,
    InvalidValue,
    NodeNotFound,
    NodeTypeConflict,
    SchemaError,
    TransactionError,
    UnknownFrame,
)
from .events import Dispatcher, Event, EventFilter, Subscription, content_matcher
from .frames import FrameTree
from .model import EDGE_KINDS, TEXT, TRANSFORM, Edge, Node, Pose, check_name

__all__ = ["Graph"]

Key = tuple  # (source, target, kind, content or None): see Edge.key


class Graph(GraphBase):
    """The in-process knowledge graph (thread-safe).

    ``frame_cache=False`` makes every ``transform()`` compose its chain afresh; it
    exists as a baseline for the benchmark and an oracle for the tests.
    """

    def __init__(self, *, frame_cache: bool = True):
        self._lock = threading.RLock()
        self._nodes: dict[str, Node] = {}
        self._by_type: dict[str, dict[str, None]] = {}
        self._edges: dict[Key, Edge] = {}
        # Index buckets map key -> insertion stamp; the stamp orders cascades.
        self._out: dict[str, dict[Key, int]] = {}
        self._in: dict[str, dict[Key, int]] = {}
        self._by_content: dict[str, dict[Key, int]] = {}
        self._by_kind: dict[str, dict[Key, int]] = {TEXT: {}, TRANSFORM: {}}
        self._stamps = itertools.count()
        self._frames = FrameTree(cache=frame_cache)
        self._subs: list[Subscription] = []
        self._dispatcher = Dispatcher()
        self._tx: list[tuple[Event, list[Subscription]]] | None = None
        self._seq = 0
        self._handlers: dict[str, Callable[[Mapping[str, Any]], None]] = {
            "add_node": self._do_add_node,
            "remove_node": self._do_remove_node,
            "add_edge": self._do_add_edge,
            "remove_edge": self._do_remove_edge,
            "set_transform": self._do_set_transform,
            "remove_transform": self._do_remove_transform,
        }

    def __repr__(self) -> str:
        return f"<{type(self).__name__} nodes={len(self._nodes)} edges={len(self._edges)}>"

    # -- the mutation path -------------------------------------------------------

    def _apply(self, mutation: Mapping[str, Any]) -> list[Event]:
        handler = self._handlers.get(mutation.get("op"))  # type: ignore[arg-type]
        if handler is None:
            raise SchemaError(f"unknown op {mutation.get('op')!r}", where="op")
        with self._lock:
            seq = self._seq
            if self._tx is not None:  # inside an open transaction: join it
                mark = len(self._tx)
                try:
                    handler(mutation)
                except BaseException:
                    self._rollback(mark, seq)
                    raise
                return [event for event, _ in self._tx[mark:]]
            self._tx = []
            try:
                handler(mutation)
            except BaseException:
                self._rollback(0, seq)
                self._tx = None
                raise
            pending, self._tx = self._tx, None
            self._publish(pending)
        self._dispatcher.drain()
        return [event for event, _ in pending]

    @contextmanager
    def transaction(self) -> Iterator[Graph]:
        self._lock.acquire()
        outer = self._tx is None
        if outer:
            self._tx = []
        mark, seq = len(self._tx), self._seq  # type: ignore[arg-type]
        try:
            yield self
        except BaseException:
            try:
                self._rollback(mark, seq)
            finally:
                if outer:
                    self._tx = None
                self._lock.release()
            raise
        if not outer:
            self._lock.release()
            return
        pending, self._tx = self._tx, None
        try:
            self._publish(pending)  # type: ignore[arg-type]
        finally:
            self._lock.release()
        self._dispatcher.drain()

    def _publish(self, pending: list[tuple[Event, list[Subscription]]]) -> None:
        items = [(sub, event) for event, subs in pending for sub in subs]
        if items:
            self._dispatcher.put(items)

    def _rollback(self, mark: int, seq: int) -> None:
        tx = self._tx
        assert tx is not None
        for event, _ in reversed(tx[mark:]):
            if event.node is not None:
                if event.action == "added":
                    self._raw_remove_node(event.node.id)
                else:
                    self._raw_add_node(event.node)
            elif event.action == "added":
                self._raw_remove_edge(event.edge.key)  # type: ignore[union-attr]
            else:  # removed or updated: put back what was there
                self._raw_put_edge(event.old if event.action == "updated" else event.edge)  # type: ignore[arg-type]
        del tx[mark:]  # the inverse operations recorded events too; drop them all
        self._seq = seq

    def _record(self, action: str, node: Node | None = None, edge: Edge | None = None,
                old: Node | Edge | None = None) -> None:
        self._seq += 1
        event = Event(action, node, edge, old, self._seq)
        subs = [s for s in self._subs if s.filter.matches(event, self._type_of)] if self._subs else []
        self._tx.append((event, subs))  # type: ignore[union-attr]

    def _type_of(self, node_id: str) -> str | None:
        node = self._nodes.get(node_id)
        return None if node is None else node.type

    # -- raw operations: one primitive change, one event, no checks ---------------

    def _raw_add_node(self, node: Node) -> None:
        self._nodes[node.id] = node
        self._by_type.setdefault(node.type, {})[node.id] = None
        self._record("added", node=node)

    def _raw_remove_node(self, node_id: str) -> None:
        node = self._nodes.pop(node_id)
        bucket = self._by_type[node.type]
        del bucket[node_id]
        if not bucket:
            del self._by_type[node.type]
        self._frames.discard(node_id)
        self._record("removed", node=node)

    def _raw_put_edge(self, edge: Edge) -> None:
        key = edge.key
        if edge.kind == TRANSFORM:
            # First, so that a FrameLoop leaves nothing half-done.
            pose = edge.content
            self._frames.set(edge.source, edge.target, pose._matrix, pose._inverse)
        old = self._edges.get(key)
        self._edges[key] = edge
        if old is not None:
            self._record("updated", edge=edge, old=old)
            return
        stamp = next(self._stamps)
        self._out.setdefault(edge.source, {})[key] = stamp
        self._in.setdefault(edge.target, {})[key] = stamp
        if edge.kind == TEXT:
            self._by_content.setdefault(edge.content, {})[key] = stamp
        self._by_kind[edge.kind][key] = stamp
        self._record("added", edge=edge)

    def _raw_remove_edge(self, key: Key) -> None:
        edge = self._edges.pop(key)
        _drop(self._out, edge.source, key)
        _drop(self._in, edge.target, key)
        if edge.kind == TEXT:
            _drop(self._by_content, edge.content, key)
        else:
            self._frames.remove(edge.source, edge.target)
        del self._by_kind[edge.kind][key]
        self._record("removed", edge=edge)

    # -- handlers: validate, then raw operations -----------------------------------

    def _endpoints(self, m: Mapping[str, Any]) -> tuple[str, str]:
        source = check_name(m.get("source"), "source")
        target = check_name(m.get("target"), "target")
        for node_id, where in ((source, "source"), (target, "target")):
            if node_id not in self._nodes:
                raise NodeNotFound(node_id, where=where)
        return source, target

    def _do_add_node(self, m: Mapping[str, Any]) -> None:
        node = Node(m.get("id"), m.get("type"))  # type: ignore[arg-type]
        existing = self._nodes.get(node.id)
        if existing is None:
            self._raw_add_node(node)
        elif existing.type != node.type:
            raise NodeTypeConflict(node.id, existing.type, node.type)

    def _do_remove_node(self, m: Mapping[str, Any]) -> None:
        node_id = check_name(m.get("id"), "id")
        if node_id not in self._nodes:
            if m.get("missing_ok"):
                return
            raise NodeNotFound(node_id, where="id")
        incident = {**self._out.get(node_id, {}), **self._in.get(node_id, {})}
        for key in sorted(incident, key=incident.__getitem__):
            self._raw_remove_edge(key)
        self._raw_remove_node(node_id)

    def _do_add_edge(self, m: Mapping[str, Any]) -> None:
        source, target = self._endpoints(m)
        content = check_name(m.get("content"), "content")
        if (source, target, TEXT, content) not in self._edges:
            self._raw_put_edge(Edge(source, target, TEXT, content))

    def _do_remove_edge(self, m: Mapping[str, Any]) -> None:
        source = check_name(m.get("source"), "source")
        target = check_name(m.get("target"), "target")
        content = check_name(m.get("content"), "content")
        key = (source, target, TEXT, content)
        if key in self._edges:
            self._raw_remove_edge(key)
        elif not m.get("missing_ok"):
            raise EdgeNotFound(source, target, TEXT, content)

    def _do_set_transform(self, m: Mapping[str, Any]) -> None:
        source, target = self._endpoints(m)
        pose = Pose(m.get("xyz", (0.0, 0.0, 0.0)), m.get("rpy"), m.get("quat"))
        if (target, source, TRANSFORM, None) in self._edges:
            # The frame tree holds one link per pair; the reverse edge would be a
            # second, possibly contradictory, pose of the same link.
            raise FrameLoop(
                f"transform {target!r} -> {source!r} exists; update that edge instead",
                (source, target), where="target",
            )
        old = self._edges.get((source, target, TRANSFORM, None))
        if old is None or old.content != pose:
            self._raw_put_edge(Edge(source, target, TRANSFORM, pose))

    def _do_remove_transform(self, m: Mapping[str, Any]) -> None:
        source = check_name(m.get("source"), "source")
        target = check_name(m.get("target"), "target")
        key = (source, target, TRANSFORM, None)
        if key in self._edges:
            self._raw_remove_edge(key)
        elif not m.get("missing_ok"):
            raise EdgeNotFound(source, target, TRANSFORM)

    # -- queries -----------------------------------------------------------------

    def get_node(self, id: str) -> Node:
        with self._lock:
            node = self._nodes.get(id)
        if node is None:
            raise NodeNotFound(id)
        return node

    def has_node(self, id: str) -> bool:
        with self._lock:
            return id in self._nodes

    def nodes(self, type: str | None = None) -> list[Node]:
        with self._lock:
            if type is None:
                return list(self._nodes.values())
            return [self._nodes[i] for i in self._by_type.get(type, ())]

    def edges(self, source: str | None = None, target: str | None = None, kind: str | None = None,
              content: Any = None, *, content_regex: str | None = None) -> list[Edge]:
        if kind is not None and kind not in EDGE_KINDS:
            raise InvalidValue(f"kind must be one of {EDGE_KINDS}, got {kind!r}", where="kind")
        match = content_matcher(content, content_regex)
        exact = content if isinstance(content, str) else None
        if match is not None:
            if kind == TRANSFORM:
                return []
            kind = TEXT
        with self._lock:
            # Scan the smallest index that applies; every bucket is in insertion order.
            buckets = []
            if source is not None:
                buckets.append(self._out.get(source, {}))
            if target is not None:
                buckets.append(self._in.get(target, {}))
            if exact is not None:
                buckets.append(self._by_content.get(exact, {}))
            if kind is not None:
                buckets.append(self._by_kind[kind])
            keys = min(buckets, key=len) if buckets else self._edges
            edges = self._edges
            return [
                edges[k] for k in keys
                if (source is None or k[0] == source)
                and (target is None or k[1] == target)
                and (kind is None or k[2] == kind)
                and (match is None or match(k[3]))
            ]

    def has_edge(self, source: str, target: str, content: Any = None, *, kind: str | None = None,
                 content_regex: str | None = None) -> bool:
        if isinstance(content, str) and kind in (None, TEXT):
            with self._lock:
                return (source, target, TEXT, content) in self._edges
        if kind == TRANSFORM and content is None and content_regex is None:
            with self._lock:
                return (source, target, TRANSFORM, None) in self._edges
        return bool(self.edges(source, target, kind, content, content_regex=content_regex))

    def get_transform(self, source: str, target: str) -> Pose:
        with self._lock:
            edge = self._edges.get((source, target, TRANSFORM, None))
        if edge is None:
            raise EdgeNotFound(source, target, TRANSFORM)
        return edge.content

    # -- frames ------------------------------------------------------------------

    def _check_frames(self, a: str, b: str) -> None:
        for frame in (a, b):
            if frame not in self._nodes:
                raise UnknownFrame(frame, (a, b))

    def transform(self, from_frame: str, to_frame: str) -> np.ndarray:
        with self._lock:
            nodes = self._nodes
            if from_frame not in nodes or to_frame not in nodes:
                self._check_frames(from_frame, to_frame)
            return self._frames.lookup(from_frame, to_frame)

    def can_transform(self, from_frame: str, to_frame: str) -> bool:
        with self._lock:
            nodes = self._nodes
            return (from_frame in nodes and to_frame in nodes
                    and self._frames.root(from_frame) == self._frames.root(to_frame))

    def frame_path(self, from_frame: str, to_frame: str) -> list[str]:
        with self._lock:
            self._check_frames(from_frame, to_frame)
            return self._frames.path(from_frame, to_frame)

    # -- subscriptions -----------------------------------------------------------

    def subscribe(self, callback: Callable[[Event], Any], kind: Any = None, content: Any = None, *,
                  content_regex: str | None = None, source: str | None = None,
                  target: str | None = None, type: str | None = None,
                  source_type: str | None = None, target_type: str | None = None,
                  action: Any = None, match: Callable[[Event], bool] | None = None,
                  replay: bool = False) -> Subscription:
        if not callable(callback):
            raise InvalidValue(f"callback must be callable, got {callback!r}", where="callback")
        event_filter = EventFilter(kind, content, content_regex=content_regex, source=source,
                                   target=target, type=type, source_type=source_type,
                                   target_type=target_type, action=action, match=match)
        sub = Subscription(callback, event_filter, self._unsubscribe)
        with self._lock:
            if self._tx is not None:
                # Its replay would include uncommitted changes and then get them again.
                raise TransactionError("subscribe() cannot be called inside a transaction")
            self._subs.append(sub)
            if replay:
                # Queued under the lock: ahead of every later change, after every earlier one.
                snapshot = [Event("added", node=n, seq=self._seq, replay=True) for n in self._nodes.values()]
                snapshot += [Event("added", edge=e, seq=self._seq, replay=True) for e in self._edges.values()]
                self._dispatcher.put(
                    (sub, event) for event in snapshot if event_filter.matches(event, self._type_of)
                )
        self._dispatcher.drain()
        return sub

    def _unsubscribe(self, sub: Subscription) -> None:
        with self._lock:
            # A new list, not in-place removal: _record may be iterating the old one
            # (same thread, re-entrant match predicate).
            self._subs = [s for s in self._subs if s is not sub]

    # -- plain data --------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        with self._lock:
            return super().to_dict()

    # -- consistency check (tests and debugging) ---------------------------------

    def _check_invariants(self) -> None:
        """Assert that every index agrees with the node and edge tables."""
        with self._lock:
            assert self._tx is None
            for node_id, node in self._nodes.items():
                assert node.id == node_id and node_id in self._by_type[node.type]
            assert sum(map(len, self._by_type.values())) == len(self._nodes)
            for key, edge in self._edges.items():
                assert edge.key == key
                assert edge.source in self._nodes and edge.target in self._nodes, edge
                assert key in self._out[edge.source] and key in self._in[edge.target]
                assert key in self._by_kind[edge.kind]
                if edge.kind == TEXT:
                    assert key in self._by_content[edge.content]
            for index in (self._out, self._in, self._by_content):
                assert all(index.values()), "empty bucket left behind"
                assert sum(map(len, index.values())) == (
                    len(self._by_kind[TEXT]) if index is self._by_content else len(self._edges)
                )
            assert sum(map(len, self._by_kind.values())) == len(self._edges)
            pairs = {frozenset((k[0], k[1])) for k in self._by_kind[TRANSFORM]}
            assert pairs == self._frames.links()
            assert len(pairs) == len(self._by_kind[TRANSFORM])
            self._frames.check_invariants()


def _drop(index: dict[str, dict[Key, int]], name: str, key: Key) -> None:
    bucket = index[name]
    del bucket[key]
    if not bucket:
        del index[name]
