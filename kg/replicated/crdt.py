"""The replicated graph's merge rules: a state-based CRDT over stamped writes.

Pure: no network, no threads, no locks (the caller serialises access). A delta is the
state of one element, or a part of it; merging is a join (maximum of removal stamps,
union of adds and registers, anything a removal covers dropped), so the state depends
only on the set of deltas received, not on their order or repetition. The layout of the
state and why it is built so: docs/design.md, "Knowledge graph".

What the state means (the cases it decides):

* **Type conflict** (two replicas add ``id`` with different types): the add with the
  smallest stamp names the node's type; only incarnations of that type are live, so
  edges made on a loser's incarnation are not shown (they come back only if the winner
  is removed while the loser's add survives, i.e. the loser was added after the removal).
* **Add vs remove of the same edge / node**: last writer wins by stamp. A removal
  covers every creation with a smaller stamp (everything its replica had seen, and any
  concurrent creation that happens to be older); a creation after it survives. A
  replica that saw the removal always makes a later stamp, so a deliberate re-add wins.
* **Re-adding a removed node** makes a new incarnation. Edges of the old one never
  return (their incarnation is covered by the removal), whatever order messages arrive
  in: no edge comes back to life after a partition heals.
* **Removing a node while another replica adds an edge to it** (or moves a transform
  on it): the removal wins, the edge is dropped everywhere; the graph never holds an
  edge to a missing node.
* **A transform set twice** (concurrently, or created twice): the pose of the write
  with the largest stamp wins; a transform removed on one replica while another moves
  it stays removed (the move wrote into a register the removal covers).
* **Transforms that together close a loop** (each replica kept its own frame tree a
  tree, but ``A -> C`` and ``B -> C`` were created concurrently with ``A`` and ``B``
  connected): the frame forest is the minimum spanning forest by creation stamp, i.e.
  the older link stays and the newer one is shadowed, as a single graph would have
  refused it. A shadowed transform is kept and appears if the older link goes away.
* **A partition heals**: each side gets the other's deltas and both apply the rules
  above to the union; nothing either side added is lost to the order of reconnection,
  and nothing either side removed comes back (``tests/kg/replicated/test_processes.py``).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from typing import Any

from ..model import TEXT, TRANSFORM, Pose
from .digest import BUCKETS, Digest, bucket_of, element_hash
from .hlc import Stamp

__all__ = ["State", "NodeState", "EdgeState", "Reg", "EdgeKey", "node_delta", "edge_delta"]

EdgeKey = tuple  # (source, target, kind, content or None), as kg.Edge.key

# A delta is the state of one element, or a part of it:
#   ("n", id, removed | None, ((c, type), ...))
#   ("e", key, removed | None, ((c, inc_source, inc_target, stamp, pose | None), ...))


def node_delta(node_id: str, removed: Stamp | None = None, adds: Iterable = ()) -> tuple:
    return ("n", node_id, removed, tuple(adds))


def edge_delta(key: EdgeKey, removed: Stamp | None = None, regs: Iterable = ()) -> tuple:
    return ("e", key, removed, tuple(regs))


class NodeState:
    __slots__ = ("removed", "adds", "type", "live", "first")

    def __init__(self, removed: Stamp | None = None, adds: dict | None = None):
        self.removed = removed
        self.adds: dict[Stamp, str] = adds if adds is not None else {}
        self.type: str | None = None
        self.live: frozenset[Stamp] = frozenset()
        self.first: Stamp | None = None
        self._derive()

    def _derive(self) -> None:
        adds = self.adds
        if not adds:
            self.type, self.live, self.first = None, frozenset(), None
            return
        first = min(adds)
        kind = adds[first]
        self.first, self.type = first, kind
        self.live = frozenset(c for c, t in adds.items() if t == kind) if len(adds) > 1 else frozenset((first,))

    def copy(self) -> NodeState:
        return NodeState(self.removed, dict(self.adds))


class Reg(tuple):
    """An edge register: ``(inc_source, inc_target, stamp, pose)``; its key is the creation stamp."""

    __slots__ = ()

    def __new__(cls, inc_s: Stamp, inc_t: Stamp, stamp: Stamp, pose: Pose | None) -> Reg:
        return tuple.__new__(cls, (inc_s, inc_t, stamp, pose))

    inc_s = property(lambda self: self[0])
    inc_t = property(lambda self: self[1])
    stamp = property(lambda self: self[2])
    pose = property(lambda self: self[3])


class EdgeState:
    __slots__ = ("removed", "regs")

    def __init__(self, removed: Stamp | None = None, regs: dict | None = None):
        self.removed = removed
        self.regs: dict[Stamp, Reg] = regs if regs is not None else {}

    def copy(self) -> EdgeState:
        return EdgeState(self.removed, dict(self.regs))


def _covered(stamp: Stamp, removed: Stamp | None) -> bool:
    return removed is not None and stamp <= removed


class State:
    """One replica's CRDT state. ``merge`` deltas in; read the graph they stand for.

    ``merge(..., journal=list)`` records the previous state of every element it changes
    so that :meth:`restore` can undo it (the graph's transactions roll back with it).
    """

    def __init__(self) -> None:
        self.nodes: dict[str, NodeState] = {}
        self.edges: dict[EdgeKey, EdgeState] = {}
        self.by_node: dict[str, dict[EdgeKey, None]] = {}
        self._digest = Digest()

    @property
    def digest(self) -> list[int]:
        """The per-bucket digest of the state (see :mod:`kg.replicated.digest`)."""
        return self._digest.buckets

    # -- merging ------------------------------------------------------------------

    def merge(self, deltas: Iterable[tuple], journal: list | None = None
              ) -> tuple[dict[str, None], dict[EdgeKey, None]]:
        """Merge deltas; return the node ids and edge keys whose state changed
        (a changed node also lists every edge incident to it)."""
        touched_n: dict[str, None] = {}
        touched_e: dict[EdgeKey, None] = {}
        for d in deltas:
            if d[0] == "n":
                self._merge_node(d[1], d[2], d[3], touched_n, touched_e, journal)
            else:
                self._merge_edge(d[1], d[2], d[3], touched_e, journal)
        return touched_n, touched_e

    def _merge_node(self, nid: str, removed: Stamp | None, adds: Iterable, touched_n: dict,
                    touched_e: dict, journal: list | None) -> None:
        st = self.nodes.get(nid)
        old_removed = None if st is None else st.removed
        grow = removed is not None and (old_removed is None or removed > old_removed)
        r = removed if grow else old_removed
        fresh = [(c, t) for c, t in adds
                 if not _covered(c, r) and (st is None or c not in st.adds)]
        if st is not None and not grow and not fresh:
            return
        if journal is not None:
            journal.append(("n", nid, None if st is None else st.copy()))
        if st is None:
            st = self.nodes[nid] = NodeState()
        if grow:
            assert removed is not None
            st.removed = removed
            st.adds = {c: t for c, t in st.adds.items() if c > removed}
        st.adds.update(fresh)
        st._derive()
        self._rehash(("n", nid))
        touched_n[nid] = None
        # Its edges' visibility follows the node's incarnations; a removal also drops
        # the registers made on the incarnations it covers.
        incident = list(self.by_node.get(nid, ()))
        if grow:
            for key in incident:
                if key in self.edges:
                    self._prune_dead(key, journal)
        touched_e.update(dict.fromkeys(incident))

    def _prune_dead(self, key: EdgeKey, journal: list | None) -> None:
        st = self.edges[key]
        rs, rt = self._removed_of(key[0]), self._removed_of(key[1])
        keep = {c: g for c, g in st.regs.items() if not _covered(g[0], rs) and not _covered(g[1], rt)}
        if len(keep) == len(st.regs):
            return
        if journal is not None:
            journal.append(("e", key, st.copy()))
        st.regs = keep
        if not keep and st.removed is None:
            self._drop_edge(key)
        else:
            self._rehash(("e", key))

    def _removed_of(self, nid: str) -> Stamp | None:
        st = self.nodes.get(nid)
        return None if st is None else st.removed

    def _merge_edge(self, key: EdgeKey, removed: Stamp | None, regs: Iterable, touched_e: dict,
                    journal: list | None) -> None:
        st = self.edges.get(key)
        old_removed = None if st is None else st.removed
        grow = removed is not None and (old_removed is None or removed > old_removed)
        r = removed if grow else old_removed
        rs, rt = self._removed_of(key[0]), self._removed_of(key[1])
        updates = []
        for c, inc_s, inc_t, stamp, pose in regs:
            if _covered(c, r) or _covered(inc_s, rs) or _covered(inc_t, rt):
                continue
            cur = None if st is None else st.regs.get(c)
            if cur is None:
                updates.append((c, Reg(inc_s, inc_t, stamp, pose)))
            elif stamp > cur[2]:
                # A register's incarnations are fixed when it is created.
                updates.append((c, Reg(cur[0], cur[1], stamp, pose)))
        if not grow and not updates:
            return
        if journal is not None:
            journal.append(("e", key, None if st is None else st.copy()))
        if st is None:
            st = self.edges[key] = EdgeState()
            self.by_node.setdefault(key[0], {})[key] = None
            self.by_node.setdefault(key[1], {})[key] = None
        if grow:
            assert removed is not None
            st.removed = removed
            st.regs = {c: g for c, g in st.regs.items() if c > removed}
        st.regs.update(updates)
        self._rehash(("e", key))
        touched_e[key] = None

    def _drop_edge(self, key: EdgeKey) -> None:
        del self.edges[key]
        for nid in (key[0], key[1]):
            bucket = self.by_node.get(nid)
            if bucket is not None:
                bucket.pop(key, None)
                if not bucket:
                    del self.by_node[nid]
        self._rehash(("e", key))

    def restore(self, journal: list) -> None:
        """Undo the changes recorded in ``journal`` (newest first)."""
        for kind, key, old in reversed(journal):
            if kind == "n":
                if old is None:
                    self.nodes.pop(key, None)
                else:
                    self.nodes[key] = old
                self._rehash(("n", key))
            elif old is None:
                if key in self.edges:
                    self._drop_edge(key)
            else:
                if key not in self.edges:
                    self.by_node.setdefault(key[0], {})[key] = None
                    self.by_node.setdefault(key[1], {})[key] = None
                self.edges[key] = old
                self._rehash(("e", key))

    # -- digest -------------------------------------------------------------------

    def element_delta(self, element: tuple) -> tuple | None:
        """The full state of one element as a delta (``None`` if it has none)."""
        if element[0] == "n":
            node = self.nodes.get(element[1])
            return None if node is None else node_delta(element[1], node.removed, node.adds.items())
        edge = self.edges.get(element[1])
        if edge is None:
            return None
        return edge_delta(element[1], edge.removed, ((c, *g) for c, g in edge.regs.items()))

    bucket_of = staticmethod(bucket_of)

    def _rehash(self, element: tuple) -> None:
        self._digest.update(element, self.element_delta(element))

    def elements(self, buckets: Iterable[int] | None = None) -> Iterator[tuple]:
        """Element states as deltas: nodes first, then edges; optionally only some buckets."""
        members = self._digest.members(buckets)
        for element in members:
            if element[0] == "n":
                delta = self.element_delta(element)
                if delta is not None:
                    yield delta
        for element in members:
            if element[0] == "e":
                delta = self.element_delta(element)
                if delta is not None:
                    yield delta

    def diff_buckets(self, other: list[int]) -> list[int]:
        return self._digest.diff(other)

    # -- what the state means -------------------------------------------------------

    def node_type(self, nid: str) -> str | None:
        st = self.nodes.get(nid)
        return None if st is None else st.type

    def incarnation(self, nid: str) -> Stamp | None:
        """The incarnation a new edge on node ``nid`` is created on (its first live add)."""
        st = self.nodes.get(nid)
        return None if st is None else st.first

    def live_reg(self, key: EdgeKey) -> tuple[Stamp, Reg] | None:
        """The live register with the smallest creation stamp (what an update writes to)."""
        best = None
        for c, g in self._live_regs(key):
            if best is None or c < best[0]:
                best = (c, g)
        return best

    def _live_regs(self, key: EdgeKey) -> Iterator[tuple[Stamp, Reg]]:
        st = self.edges.get(key)
        if st is None or not st.regs:
            return
        if key[2] == TRANSFORM and key[0] == key[1]:
            return  # a frame cannot be its own parent
        ns, nt = self.nodes.get(key[0]), self.nodes.get(key[1])
        if ns is None or nt is None or not ns.live or not nt.live:
            return
        ls, lt = ns.live, nt.live
        for c, g in st.regs.items():
            if g[0] in ls and g[1] in lt:
                yield c, g

    def edge_view(self, key: EdgeKey) -> tuple[Stamp, Pose | None] | None:
        """``(weight, pose)`` if the edge exists (before the frame-forest rule):
        ``weight`` is its oldest live creation stamp, ``pose`` that of its latest write."""
        weight: Stamp | None = None
        latest: Reg | None = None
        for c, g in self._live_regs(key):
            if weight is None or c < weight:
                weight = c
            if latest is None or g[2] > latest[2]:
                latest = g
        if weight is None or latest is None:
            return None
        return weight, latest[3]

    def materialize(self) -> dict[str, Any]:
        """The graph this state stands for, computed from scratch (the oracle for the
        incremental view): ``{"nodes": {id: type}, "text": [keys], "transforms": {key: pose}}``."""
        nodes = {nid: st.type for nid, st in self.nodes.items() if st.type is not None}
        text, candidates = [], []
        for key in self.edges:
            view = self.edge_view(key)
            if view is None:
                continue
            if key[2] == TEXT:
                text.append(key)
            else:
                candidates.append((view[0], key, view[1]))
        candidates.sort(key=lambda c: c[0])
        parent: dict[str, str] = {}

        def find(x: str) -> str:
            while parent.get(x, x) != x:
                parent[x] = parent.get(parent[x], parent[x])
                x = parent[x]
            return x

        transforms = {}
        for _, key, pose in candidates:
            a, b = find(key[0]), find(key[1])
            if a != b:
                parent[a] = b
                transforms[key] = pose
        return {"nodes": nodes, "text": sorted(text), "transforms": transforms}

    # -- consistency (tests) --------------------------------------------------------

    def check(self) -> None:
        """Assert the invariants: canonical pruning, the index and the digest."""
        for nid, st in self.nodes.items():
            assert all(not _covered(c, st.removed) for c in st.adds), nid
            fresh = NodeState(st.removed, dict(st.adds))
            assert (fresh.type, fresh.live, fresh.first) == (st.type, st.live, st.first), nid
        for key, est in self.edges.items():
            assert est.regs or est.removed is not None, key
            rs, rt = self._removed_of(key[0]), self._removed_of(key[1])
            for c, g in est.regs.items():
                assert not _covered(c, est.removed), key
                assert not _covered(g[0], rs) and not _covered(g[1], rt), key
            assert key in self.by_node[key[0]] and key in self.by_node[key[1]], key
        assert sum(len(b) for n, b in self.by_node.items()) == sum(
            1 if k[0] == k[1] else 2 for k in self.edges)
        digest = [0] * BUCKETS
        for element in [("n", n) for n in self.nodes] + [("e", k) for k in self.edges]:
            delta = self.element_delta(element)
            assert delta is not None, element
            digest[bucket_of(element)] ^= element_hash(delta)
        assert digest == self.digest
