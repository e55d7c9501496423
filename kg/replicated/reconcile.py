"""Bringing a replica's in-process view to what its CRDT state stands for.

After a merge, the elements it touched are reconciled: the view's edges are removed
before their nodes and nodes added before their edges, each step a primitive change of
the graph (so it records the same events a local change does). Transform edges must
stay a forest: the state keeps the older link of a loop (minimum spanning forest by
creation stamp), and :class:`Reconciler` maintains that forest incrementally, checked
against the state's from-scratch answer by ``ReplicatedGraph.check_replica()``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from ..model import TEXT, TRANSFORM, Edge, Node
from ..store import Key, Store
from .crdt import State
from .hlc import Stamp

__all__ = ["Reconciler"]


class Reconciler:
    """The frame-forest bookkeeping of one replica's view, and the steps that change it.

    ``weights`` maps each transform in the view to its weight (oldest live creation
    stamp); ``hidden`` holds the live transforms shadowed by older links. A new link that
    closes a loop displaces the newest link on the loop if that one is younger, else it
    is shadowed; when a link goes away the shadowed ones are tried again, oldest first.
    The view itself is the graph's; this object changes it only through the four
    primitive operations it is given.
    """

    def __init__(self, state: State, store: Store, *, add_node: Callable[[Node], None],
                 remove_node: Callable[[str], None], put_edge: Callable[[Edge], None],
                 remove_edge: Callable[[Key], None]):
        self._crdt = state
        self._store = store
        self._add_node = add_node
        self._remove_node = remove_node
        self._put_edge = put_edge
        self._remove_edge = remove_edge
        self.weights: dict[Key, Stamp] = {}
        self.hidden: dict[Key, None] = {}

    def reconcile(self, nodes: Mapping[str, None], edges: Mapping[Key, None]) -> None:
        """Bring the view of these nodes and edges to the state."""
        crdt, store, weights, hidden = self._crdt, self._store, self.weights, self.hidden
        repair = False
        for n in nodes:
            have = store.nodes.get(n)
            if have is not None and have.type != crdt.node_type(n):
                repair |= self._drop_node(n)
        for n in nodes:
            want = crdt.node_type(n)
            if want is not None and n not in store.nodes:
                self._add_node(Node(n, want))
        inserts: list[tuple[Key, tuple[Stamp, Any]]] = []
        for k in edges:
            view = crdt.edge_view(k)
            have_edge = store.edges.get(k)
            if k[2] == TEXT:
                if view is None:
                    if have_edge is not None:
                        self._remove_edge(k)
                elif have_edge is None:
                    inserts.append((k, view))
                continue
            if k in hidden:
                del hidden[k]
                if view is not None:
                    inserts.append((k, view))
            elif view is None:
                if have_edge is not None:
                    self._remove_edge(k)
                if k in weights:  # (a local removal has already taken it from the view)
                    del weights[k]
                    repair = True
            elif have_edge is None:
                inserts.append((k, view))
            elif k not in weights:
                # A local creation, already in the view: the handler found no loop, and
                # the newest link between two trees belongs to the forest.
                weights[k] = view[0]
            elif view[0] > weights[k] and hidden:
                # Younger now (its oldest creation went away): it may no longer
                # belong in the forest, so place it again.
                self._remove_edge(k)
                del weights[k]
                repair = True
                inserts.append((k, view))
            else:
                weights[k] = view[0]
                if have_edge.content != view[1]:
                    self._put_edge(Edge(k[0], k[1], TRANSFORM, view[1]))
        if repair and hidden:
            self._repair()
        for k, view in inserts:
            if k[2] == TEXT:
                self._put_edge(Edge(k[0], k[1], TEXT, k[3]))
            else:
                self._insert_transform(k, view[0], view[1])

    def rebuild(self) -> None:
        """Recompute the bookkeeping from the view and the state (after a rollback)."""
        crdt = self._crdt
        self.weights = {k: _weight(crdt, k) for k in self._store.by_kind[TRANSFORM]}
        self.hidden = {k: None for k in crdt.edges
                       if k[2] == TRANSFORM and k not in self.weights
                       and crdt.edge_view(k) is not None}

    def check(self, transforms: Mapping[Key, Any]) -> None:
        """Assert the bookkeeping against the state's forest (``materialize()``'s transforms)."""
        crdt = self._crdt
        assert self.weights == {k: _weight(crdt, k) for k in transforms}
        live = {k for k in crdt.edges if k[2] == TRANSFORM and crdt.edge_view(k)}
        assert set(self.hidden) == live - set(transforms)

    def _drop_node(self, n: str) -> bool:
        """Remove a node and its view edges, as a local removal would; True if a
        transform went (shadowed links may fit now)."""
        transforms = False
        for key in self._store.incident(n):
            if key[2] == TRANSFORM:
                del self.weights[key]
                transforms = True
            self._remove_edge(key)
        self._remove_node(n)
        return transforms

    def _link(self, a: str, b: str) -> Key:
        key = (a, b, TRANSFORM, None)
        return key if key in self._store.edges else (b, a, TRANSFORM, None)

    def _insert_transform(self, k: Key, weight: Stamp, pose: Any) -> None:
        s, t = k[0], k[1]
        frames = self._store.frames
        if frames.root(s) == frames.root(t):
            path = frames.path(s, t)
            links = [self._link(a, b) for a, b in zip(path, path[1:])]
            newest = max(links, key=self.weights.__getitem__)
            if self.weights[newest] < weight:
                self.hidden[k] = None  # every link on the loop is older
                return
            self._remove_edge(newest)
            del self.weights[newest]
            self.hidden[newest] = None
        self._put_edge(Edge(s, t, TRANSFORM, pose))
        self.weights[k] = weight

    def _repair(self) -> None:
        crdt, frames = self._crdt, self._store.frames
        views = {k: _view(crdt, k) for k in self.hidden}
        for k in sorted(views, key=lambda k: views[k][0]):
            if frames.root(k[0]) != frames.root(k[1]):
                del self.hidden[k]
                self._put_edge(Edge(k[0], k[1], TRANSFORM, views[k][1]))
                self.weights[k] = views[k][0]


def _view(crdt: State, key: Key) -> tuple[Stamp, Any]:
    # Only called for edges the state holds live (in the view, or shadowed).
    view = crdt.edge_view(key)
    assert view is not None, key
    return view


def _weight(crdt: State, key: Key) -> Stamp:
    return _view(crdt, key)[0]
