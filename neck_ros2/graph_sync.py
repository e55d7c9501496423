"""ros2_knowledge_graph's ``graph_update`` protocol, with our graph as one participant.

:class:`GraphProtocol` is pure: it is handed the messages that arrived, the changes of our
graph and the time, and returns the ``GraphUpdate`` messages to publish; the bridge
(:mod:`neck_ros2.bridge`) moves them. What it does, as ros2_knowledge_graph's
``GraphNode`` does (fmrico/ros2_knowledge_graph, ``GraphNode.cpp``):

* at start it sends ``REQSYNC`` (author: our ``graph_id``) every 100 ms for a second, or
  until a ``SYNC`` addressed to us (``target_node``) arrives; it answers every other
  participant's ``REQSYNC`` with a ``SYNC`` holding our whole graph;
* each change of our graph goes out as an ``UPDATE`` or ``REMOVE`` of a node or edge;
  each one of theirs is applied to our graph as a kg mutation, checked as any writer's is.

Where ours differs, and why (docs/design.md, "ROS 2"): a ``SYNC`` to us is merged (their
elements added, then ours they lack announced), not a replacement of our graph, because
ours also holds what other replicas wrote. The rule that keeps the two sides from echoing
each other: a model of what the ROS side holds, per element; a change of ours is sent only
where our graph now differs from that model, so applying their update (which first
updates the model) sends nothing back, and an event that arrives late sends the state of
the element now, never a stale one.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from typing import Any

from kg import TEXT, Edge, EdgeNotFound, Event, GraphBase, GraphError, Node, Pose
from kg.replicated.throttle import LogThrottle

from . import kg_msgs as km
from .graph_map import (
    Unmapped,
    edge_key,
    edge_msg,
    edge_mutation,
    graph_msg,
    node_msg,
    node_mutation,
)

__all__ = ["GraphProtocol", "REQSYNC_PERIOD_S", "REQSYNC_FOR_S", "MAX_GRAPH_ELEMENTS"]

logger = logging.getLogger("neck_ros2")

REQSYNC_PERIOD_S = 0.1
REQSYNC_FOR_S = 1.0
# A SYNC or REQSYNC with more nodes and edges than this is dropped whole.
MAX_GRAPH_ELEMENTS = 20_000

_HELD = object()  # the ROS side holds something at this key that our graph cannot


class GraphProtocol:
    """One participant of ``graph_update`` speaking for ``graph`` (see the module
    docstring). ``ty`` builds the messages (:class:`recording.types.Types` with
    :func:`neck_ros2.kg_msgs.register` applied); ``wall_ns`` stamps them; ``now_s`` in
    :meth:`start` and :meth:`tick` is any monotonic clock. ``counts`` tallies what came
    in: applied, echoes (ours), dropped (unmapped or refused by the graph), rejected
    (malformed: the bridge counts those)."""

    def __init__(self, ty: Any, graph: GraphBase, graph_id: str, *,
                 wall_ns: Callable[[], int], throttle: LogThrottle | None = None):
        self.ty = ty
        self.graph = graph
        self.graph_id = graph_id
        self._wall_ns = wall_ns
        self._log = throttle or LogThrottle(logger)
        self._theirs: dict[tuple, Any] = {}   # key -> what the ROS side holds there
        self._started: float | None = None
        self._next_reqsync = 0.0
        self.synced = False
        self.counts = {"applied": 0, "echoes": 0, "dropped": 0, "rejected": 0, "sent": 0}

    # -- the start-up exchange ----------------------------------------------------------

    def start(self, now_s: float) -> list[Any]:
        self._started, self._next_reqsync = now_s, now_s
        return self.tick(now_s)

    def tick(self, now_s: float) -> list[Any]:
        """The REQSYNC due at ``now_s``, if any."""
        if (self._started is None or self.synced or now_s < self._next_reqsync
                or now_s - self._started > REQSYNC_FOR_S):
            return []
        self._next_reqsync = now_s + REQSYNC_PERIOD_S
        return self._out([self._update(km.REQSYNC, km.GRAPH, graph=self._graph())])

    @property
    def requesting(self) -> bool:
        """Still asking for the ROS side's graph."""
        return (self._started is not None and not self.synced
                and self._next_reqsync - self._started <= REQSYNC_FOR_S)

    # -- our graph's changes --------------------------------------------------------------

    def local_events(self, events: Iterable[Event]) -> list[Any]:
        """The updates that bring the ROS side to our graph's present state for every
        element these events touched (nothing where it already holds that state)."""
        out: list[Any] = []
        for event in events:
            key = ((event.node.id,) if event.node is not None
                   else event.edge.key)  # type: ignore[union-attr]
            out += self._bring_up_to_date(key)
        return self._out(out)

    def _bring_up_to_date(self, key: tuple) -> list[Any]:
        ours = self._state(key)
        theirs = self._theirs.get(key)
        if ours == theirs:
            return []
        if ours is None:
            del self._theirs[key]
            if len(key) == 1:
                return [self._update(km.REMOVE, km.NODE, removed_node=key[0])]
            return [self._update(km.REMOVE, km.EDGE, edge=self._edge_of_key(key))]
        self._theirs[key] = ours
        if len(key) == 1:
            return [self._update(km.UPDATE, km.NODE, node=node_msg(self.ty, ours))]
        return [self._update(km.UPDATE, km.EDGE,
                             edge=edge_msg(self.ty, self._kg_edge(key), self._wall_ns()))]

    def _state(self, key: tuple) -> Any:
        """What our graph holds at ``key`` now: a Node, True (a text edge), the
        ``(xyz, quat)`` of a transform, or None."""
        g = self.graph
        if len(key) == 1:
            return g.get_node(key[0]) if g.has_node(key[0]) else None
        source, target, kind, text = key
        if kind == TEXT:
            return True if g.has_edge(source, target, text) else None
        try:
            return _tf_state(g.get_transform(source, target))
        except EdgeNotFound:
            return None

    def _kg_edge(self, key: tuple) -> Any:
        source, target, kind, text = key
        if kind == TEXT:
            return Edge(source, target, TEXT, text)
        return Edge(source, target, kind, self.graph.get_transform(source, target))

    def _edge_of_key(self, key: tuple) -> Any:
        # A REMOVE names the edge by its ends and content type (and text, for STRING).
        source, target, kind, text = key
        content = (self.ty.make(f"{km.PACKAGE}/msg/Content", type=km.STRING, string_value=text)
                   if kind == TEXT else self.ty.make(f"{km.PACKAGE}/msg/Content", type=km.TF))
        return self.ty.make(f"{km.PACKAGE}/msg/Edge", source_node_id=source,
                            target_node_id=target, content=content)

    # -- their messages -------------------------------------------------------------------

    def incoming(self, msg: Any) -> list[Any]:
        """Apply one ``GraphUpdate``; return what to publish in answer."""
        author = msg.node_id
        if author == self.graph_id:
            self.counts["echoes"] += 1
            return []
        op, element = msg.operation_type, msg.element_type
        try:
            if element == km.GRAPH and op == km.REQSYNC:
                self._check_size(msg.graph)
                return self._answer_reqsync(author)
            if element == km.GRAPH and op == km.SYNC:
                if msg.target_node != self.graph_id:
                    return []
                self._check_size(msg.graph)
                return self._merge_sync(msg.graph, author)
            if element == km.NODE and op in (km.UPDATE, km.REMOVE):
                self._node(msg, op)
                return []
            if element == km.EDGE and op in (km.UPDATE, km.REMOVE):
                self._edge(msg.edge, op == km.REMOVE)
                return []
            raise Unmapped("update", f"operation {op} on element {element} is not in the protocol")
        except Unmapped as exc:
            self._drop(author, exc)
            return []

    def _check_size(self, graph: Any) -> None:
        n = len(graph.nodes) + len(graph.edges)
        if n > MAX_GRAPH_ELEMENTS:
            raise Unmapped("graph", f"{n} nodes and edges, more than {MAX_GRAPH_ELEMENTS}")

    def _answer_reqsync(self, author: str) -> list[Any]:
        graph = self._graph()
        # The requester takes our graph whole: from now on it holds what we hold.
        for node in self.graph.nodes():
            self._theirs[(node.id,)] = node
        for edge in self.graph.edges():
            self._theirs[edge.key] = True if edge.kind == TEXT else _tf_state(edge.pose)
        return self._out([self._update(km.SYNC, km.GRAPH, target_node=author, graph=graph)])

    def _merge_sync(self, graph: Any, author: str) -> list[Any]:
        self.synced = True
        for node in graph.nodes:
            try:
                self._node_update(node)
            except Unmapped as exc:
                self._drop(author, exc)
        for edge in graph.edges:
            try:
                self._edge(edge, False)
            except Unmapped as exc:
                self._drop(author, exc)
        # Then what we hold and they lack.
        out: list[Any] = []
        for node in self.graph.nodes():
            out += self._bring_up_to_date((node.id,))
        for e in self.graph.edges():
            out += self._bring_up_to_date(e.key)
        return self._out(out)

    def _node(self, msg: Any, op: int) -> None:
        if op == km.UPDATE:
            self._node_update(msg.node)
            return
        node_id = msg.removed_node
        if not isinstance(node_id, str) or not node_id:
            raise Unmapped("removed_node", "is empty")
        self._theirs.pop((node_id,), None)
        # Theirs drops the node's outgoing edges with it; the incoming ones it keeps,
        # and our graph's removal events then send their REMOVEs.
        for key in [k for k in self._theirs if len(k) == 4 and k[0] == node_id]:
            del self._theirs[key]
        self._apply({"op": "remove_node", "id": node_id, "missing_ok": True})

    def _node_update(self, node: Any) -> None:
        m = node_mutation(node)
        self._theirs[(m["id"],)] = Node(m["id"], m["type"])
        self._apply(m)

    def _edge(self, edge: Any, remove: bool) -> None:
        key = edge_key(edge)
        m = edge_mutation(edge, remove=remove)
        if remove:
            self._theirs.pop(key, None)
        elif key[2] == TEXT:
            self._theirs[key] = True
        else:
            try:
                theirs = self._theirs[key] = _tf_state(Pose(m["xyz"], quat=m["quat"]))
            except GraphError:
                self._theirs[key] = _HELD
            else:
                ours = self._state(key)
                if ours is not None and _same_tf(ours, theirs):
                    return    # the same pose written another way: no change, no event
        self._apply(m)

    def _apply(self, mutation: dict) -> None:
        try:
            self.graph.apply(mutation)
        except GraphError as exc:
            raise Unmapped(f"{mutation['op']} {_brief(mutation)}", f"refused by the graph: {exc}") \
                from None
        self.counts["applied"] += 1

    def _drop(self, author: str, exc: Unmapped) -> None:
        self.counts["dropped"] += 1
        self._log.warn(author or "?", "graph_update dropped", exc)

    # -- building -------------------------------------------------------------------------

    def _graph(self) -> Any:
        return graph_msg(self.ty, self.graph, self._wall_ns())

    def _update(self, op: int, element: int, **fields: Any) -> Any:
        sec, nanosec = divmod(self._wall_ns(), 1_000_000_000)
        return self.ty.make(km.GRAPH_UPDATE, node_id=self.graph_id, operation_type=op,
                            element_type=element, **fields,
                            stamp=self.ty.make("builtin_interfaces/msg/Time", sec=sec,
                                               nanosec=nanosec))

    def _out(self, msgs: list[Any]) -> list[Any]:
        self.counts["sent"] += len(msgs)
        return msgs


def _tf_state(pose: Pose) -> tuple:
    return (pose.xyz, pose.as_quat())


def _same_tf(a: tuple, b: tuple, tol: float = 1e-9) -> bool:
    """Two ``(xyz, quat)`` states of one pose (``q`` and ``-q`` are the same rotation)."""
    (xa, qa), (xb, qb) = a, b
    if any(abs(u - v) > tol for u, v in zip(xa, xb)):
        return False
    return (all(abs(u - v) <= tol for u, v in zip(qa, qb))
            or all(abs(u + v) <= tol for u, v in zip(qa, qb)))


def _brief(m: dict) -> str:
    if "id" in m:
        return repr(m["id"])
    return f"{m.get('source')!r} -> {m.get('target')!r}" + (
        f" {m['content']!r}" if "content" in m else "")
