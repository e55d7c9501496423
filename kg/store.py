"""The tables of an in-process graph: nodes, edges, the indexes queries scan, the frame tree.

Each method makes one primitive change and keeps every index in step with it; nothing
here validates a value or records an event (the graph checks first and records after).
Not thread-safe on its own: the graph's lock guards every call.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

from .frames import FrameTree
from .model import TEXT, TRANSFORM, Edge, Node

__all__ = ["Store", "Key"]

Key = tuple  # (source, target, kind, content or None): see Edge.key


class Store:
    """Nodes by id and type, edges by key, and the buckets that answer queries.

    Index buckets map an edge key to its insertion stamp, so a bucket iterates in
    insertion order and a cascade can remove a node's edges in the order they came.
    """

    __slots__ = ("nodes", "by_type", "edges", "out", "into", "by_content", "by_kind",
                 "frames", "_stamps")

    def __init__(self, *, frame_cache: bool = True):
        self.nodes: dict[str, Node] = {}
        self.by_type: dict[str, dict[str, None]] = {}
        self.edges: dict[Key, Edge] = {}
        self.out: dict[str, dict[Key, int]] = {}
        self.into: dict[str, dict[Key, int]] = {}
        self.by_content: dict[str, dict[Key, int]] = {}
        self.by_kind: dict[str, dict[Key, int]] = {TEXT: {}, TRANSFORM: {}}
        self.frames = FrameTree(cache=frame_cache)
        self._stamps = itertools.count()

    # -- primitive changes -------------------------------------------------------

    def add_node(self, node: Node) -> None:
        self.nodes[node.id] = node
        self.by_type.setdefault(node.type, {})[node.id] = None

    def remove_node(self, node_id: str) -> Node:
        node = self.nodes.pop(node_id)
        bucket = self.by_type[node.type]
        del bucket[node_id]
        if not bucket:
            del self.by_type[node.type]
        self.frames.discard(node_id)
        return node

    def put_edge(self, edge: Edge) -> Edge | None:
        """Insert ``edge`` or replace the one with its key; return the one replaced."""
        key = edge.key
        if edge.kind == TRANSFORM:
            # First, so that a FrameLoop leaves nothing half-done.
            pose = edge.content
            self.frames.set(edge.source, edge.target, pose._matrix, pose._inverse)
        old = self.edges.get(key)
        self.edges[key] = edge
        if old is not None:
            return old
        stamp = next(self._stamps)
        self.out.setdefault(edge.source, {})[key] = stamp
        self.into.setdefault(edge.target, {})[key] = stamp
        if edge.kind == TEXT:
            self.by_content.setdefault(edge.content, {})[key] = stamp
        self.by_kind[edge.kind][key] = stamp
        return None

    def remove_edge(self, key: Key) -> Edge:
        edge = self.edges.pop(key)
        _drop(self.out, edge.source, key)
        _drop(self.into, edge.target, key)
        if edge.kind == TEXT:
            _drop(self.by_content, edge.content, key)
        else:
            self.frames.remove(edge.source, edge.target)
        del self.by_kind[edge.kind][key]
        return edge

    # -- reading -----------------------------------------------------------------

    def type_of(self, node_id: str) -> str | None:
        node = self.nodes.get(node_id)
        return None if node is None else node.type

    def incident(self, node_id: str) -> list[Key]:
        """The keys of every edge into or out of ``node_id``, oldest first."""
        incident = {**self.out.get(node_id, {}), **self.into.get(node_id, {})}
        return sorted(incident, key=incident.__getitem__)

    def select(self, source: str | None, target: str | None, kind: str | None,
               exact: str | None, match: Callable[[str], bool] | None) -> list[Edge]:
        """Edges matching every filter given (``exact``: a text content to look up by
        index; ``match``: a predicate on the content of text edges), in insertion order."""
        # Scan the smallest index that applies; every bucket is in insertion order.
        buckets = []
        if source is not None:
            buckets.append(self.out.get(source, {}))
        if target is not None:
            buckets.append(self.into.get(target, {}))
        if exact is not None:
            buckets.append(self.by_content.get(exact, {}))
        if kind is not None:
            buckets.append(self.by_kind[kind])
        keys = min(buckets, key=len) if buckets else self.edges
        edges = self.edges
        return [
            edges[k] for k in keys
            if (source is None or k[0] == source)
            and (target is None or k[1] == target)
            and (kind is None or k[2] == kind)
            and (match is None or match(k[3]))
        ]

    # -- consistency (tests, debugging) ------------------------------------------

    def check(self) -> None:
        """Assert that every index agrees with the node and edge tables."""
        for node_id, node in self.nodes.items():
            assert node.id == node_id and node_id in self.by_type[node.type]
        assert sum(map(len, self.by_type.values())) == len(self.nodes)
        for key, edge in self.edges.items():
            assert edge.key == key
            assert edge.source in self.nodes and edge.target in self.nodes, edge
            assert key in self.out[edge.source] and key in self.into[edge.target]
            assert key in self.by_kind[edge.kind]
            if edge.kind == TEXT:
                assert key in self.by_content[edge.content]
        for index in (self.out, self.into, self.by_content):
            assert all(index.values()), "empty bucket left behind"
            assert sum(map(len, index.values())) == (
                len(self.by_kind[TEXT]) if index is self.by_content else len(self.edges)
            )
        assert sum(map(len, self.by_kind.values())) == len(self.edges)
        pairs = {frozenset((k[0], k[1])) for k in self.by_kind[TRANSFORM]}
        assert pairs == self.frames.links()
        assert len(pairs) == len(self.by_kind[TRANSFORM])
        self.frames.check_invariants()


def _drop(index: dict[str, dict[Key, int]], name: str, key: Key) -> None:
    bucket = index[name]
    del bucket[key]
    if not bucket:
        del index[name]
