"""``Graph``: the in-process knowledge graph, thread-safe.

It applies the graph rules of :mod:`kg.base` to the tables of :mod:`kg.store` under one
``RLock``, keeps transactions (the record of the open one doubles as its undo log), and
hands each committed change's events to the dispatcher of :mod:`kg.events`. The rule:
every change goes through ``_apply``, which validates everything before the first
primitive change and records one event per primitive change; callbacks run after the
lock is released. How and why: docs/design.md, "Knowledge graph".
"""

from __future__ import annotations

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
from .model import EDGE_KINDS, TEXT, TRANSFORM, Edge, Node, Pose, check_name
from .store import Key, Store

__all__ = ["Graph"]


class Graph(GraphBase):
    """The in-process knowledge graph (thread-safe).

    ``frame_cache=False`` makes every ``transform()`` compose its chain afresh; it
    exists as a baseline for the benchmark and an oracle for the tests.
    """

    def __init__(self, *, frame_cache: bool = True):
        self._lock = threading.RLock()
        self._store = Store(frame_cache=frame_cache)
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
        return f"<{type(self).__name__} nodes={len(self._store.nodes)} edges={len(self._store.edges)}>"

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
        subs = [s for s in self._subs if s.filter.matches(event, self._store.type_of)] if self._subs else []
        self._tx.append((event, subs))  # type: ignore[union-attr]

    # -- raw operations: one primitive change, one event, no checks ---------------

    def _raw_add_node(self, node: Node) -> None:
        self._store.add_node(node)
        self._record("added", node=node)

    def _raw_remove_node(self, node_id: str) -> None:
        self._record("removed", node=self._store.remove_node(node_id))

    def _raw_put_edge(self, edge: Edge) -> None:
        old = self._store.put_edge(edge)
        if old is None:
            self._record("added", edge=edge)
        else:
            self._record("updated", edge=edge, old=old)

    def _raw_remove_edge(self, key: Key) -> None:
        self._record("removed", edge=self._store.remove_edge(key))

    # -- handlers: validate, then raw operations -----------------------------------

    def _endpoints(self, m: Mapping[str, Any]) -> tuple[str, str]:
        source = check_name(m.get("source"), "source")
        target = check_name(m.get("target"), "target")
        nodes = self._store.nodes
        for node_id, where in ((source, "source"), (target, "target")):
            if node_id not in nodes:
                raise NodeNotFound(node_id, where=where)
        return source, target

    def _do_add_node(self, m: Mapping[str, Any]) -> None:
        node = Node(m.get("id"), m.get("type"))  # type: ignore[arg-type]
        existing = self._store.nodes.get(node.id)
        if existing is None:
            self._raw_add_node(node)
        elif existing.type != node.type:
            raise NodeTypeConflict(node.id, existing.type, node.type)

    def _do_remove_node(self, m: Mapping[str, Any]) -> None:
        node_id = check_name(m.get("id"), "id")
        if node_id not in self._store.nodes:
            if m.get("missing_ok"):
                return
            raise NodeNotFound(node_id, where="id")
        for key in self._store.incident(node_id):
            self._raw_remove_edge(key)
        self._raw_remove_node(node_id)

    def _do_add_edge(self, m: Mapping[str, Any]) -> None:
        source, target = self._endpoints(m)
        content = check_name(m.get("content"), "content")
        if (source, target, TEXT, content) not in self._store.edges:
            self._raw_put_edge(Edge(source, target, TEXT, content))

    def _do_remove_edge(self, m: Mapping[str, Any]) -> None:
        source = check_name(m.get("source"), "source")
        target = check_name(m.get("target"), "target")
        content = check_name(m.get("content"), "content")
        key = (source, target, TEXT, content)
        if key in self._store.edges:
            self._raw_remove_edge(key)
        elif not m.get("missing_ok"):
            raise EdgeNotFound(source, target, TEXT, content)

    def _do_set_transform(self, m: Mapping[str, Any]) -> None:
        source, target = self._endpoints(m)
        pose = Pose(m.get("xyz", (0.0, 0.0, 0.0)), m.get("rpy"), m.get("quat"))
        edges = self._store.edges
        if (target, source, TRANSFORM, None) in edges:
            # The frame tree holds one link per pair; the reverse edge would be a
            # second, possibly contradictory, pose of the same link.
            raise FrameLoop(
                f"transform {target!r} -> {source!r} exists; update that edge instead",
                (source, target), where="target",
            )
        old = edges.get((source, target, TRANSFORM, None))
        if old is None or old.content != pose:
            self._raw_put_edge(Edge(source, target, TRANSFORM, pose))

    def _do_remove_transform(self, m: Mapping[str, Any]) -> None:
        source = check_name(m.get("source"), "source")
        target = check_name(m.get("target"), "target")
        key = (source, target, TRANSFORM, None)
        if key in self._store.edges:
            self._raw_remove_edge(key)
        elif not m.get("missing_ok"):
            raise EdgeNotFound(source, target, TRANSFORM)

    # -- queries -----------------------------------------------------------------

    def get_node(self, id: str) -> Node:
        with self._lock:
            node = self._store.nodes.get(id)
        if node is None:
            raise NodeNotFound(id)
        return node

    def has_node(self, id: str) -> bool:
        with self._lock:
            return id in self._store.nodes

    def nodes(self, type: str | None = None) -> list[Node]:
        with self._lock:
            nodes = self._store.nodes
            if type is None:
                return list(nodes.values())
            return [nodes[i] for i in self._store.by_type.get(type, ())]

    def edges(self, source: str | None = None, target: str | None = None, kind: str | None = None,
              content: Any = None, *, content_regex: str | None = None) -> list[Edge]:
        if kind is not None and kind not in EDGE_KINDS:
            raise InvalidValue(f"kind must be one of {EDGE_KINDS}, got {kind!r}", where="kind")
        match = content_matcher(content, content_regex)
        if match is not None:
            if kind == TRANSFORM:
                return []
            kind = TEXT
        with self._lock:
            return self._store.select(source, target, kind,
                                      content if isinstance(content, str) else None, match)

    def has_edge(self, source: str, target: str, content: Any = None, *, kind: str | None = None,
                 content_regex: str | None = None) -> bool:
        if isinstance(content, str) and kind in (None, TEXT):
            with self._lock:
                return (source, target, TEXT, content) in self._store.edges
        if kind == TRANSFORM and content is None and content_regex is None:
            with self._lock:
                return (source, target, TRANSFORM, None) in self._store.edges
        return bool(self.edges(source, target, kind, content, content_regex=content_regex))

    def get_transform(self, source: str, target: str) -> Pose:
        with self._lock:
            edge = self._store.edges.get((source, target, TRANSFORM, None))
        if edge is None:
            raise EdgeNotFound(source, target, TRANSFORM)
        return edge.content

    # -- frames ------------------------------------------------------------------

    def _check_frames(self, a: str, b: str) -> None:
        for frame in (a, b):
            if frame not in self._store.nodes:
                raise UnknownFrame(frame, (a, b))

    def transform(self, from_frame: str, to_frame: str) -> np.ndarray:
        with self._lock:
            store = self._store
            nodes = store.nodes
            if from_frame not in nodes or to_frame not in nodes:
                self._check_frames(from_frame, to_frame)
            return store.frames.lookup(from_frame, to_frame)

    def can_transform(self, from_frame: str, to_frame: str) -> bool:
        with self._lock:
            nodes, frames = self._store.nodes, self._store.frames
            return (from_frame in nodes and to_frame in nodes
                    and frames.root(from_frame) == frames.root(to_frame))

    def frame_path(self, from_frame: str, to_frame: str) -> list[str]:
        with self._lock:
            self._check_frames(from_frame, to_frame)
            return self._store.frames.path(from_frame, to_frame)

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
                store, seq = self._store, self._seq
                snapshot = [Event("added", node=n, seq=seq, replay=True) for n in store.nodes.values()]
                snapshot += [Event("added", edge=e, seq=seq, replay=True) for e in store.edges.values()]
                self._dispatcher.put(
                    (sub, event) for event in snapshot if event_filter.matches(event, store.type_of)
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
            self._store.check()
