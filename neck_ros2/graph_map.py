"""Our knowledge graph and ros2_knowledge_graph's messages, each into the other.

Nodes map one to one (``node_name`` = id, ``node_class`` = type). A text edge is an edge
whose ``Content`` is a ``STRING``; a transform edge is a ``TF`` content whose
``tf_value`` holds the pose of the target in the source (``header.frame_id`` = source,
``child_frame_id`` = target), as ros2_knowledge_graph keeps it. Everything else has no
counterpart and raises :class:`Unmapped` naming what and why (docs/design.md, "ROS 2",
lists the cases): node properties are not carried, and edges holding numbers, poses,
vectors or errors are not taken. Incoming values become kg mutation dicts, so the graph
checks them exactly as it checks any other writer's.
"""

from __future__ import annotations

from typing import Any

from kg import TEXT, TRANSFORM, Edge, GraphBase, Node, mutations

from . import kg_msgs as km

__all__ = ["Unmapped", "MAX_NAME", "node_msg", "edge_msg", "graph_msg", "node_mutation",
           "edge_mutation", "edge_key"]

# Longest id, type or text content taken from the ROS side (ours are far shorter).
MAX_NAME = 1024


class Unmapped(ValueError):
    """An incoming element with no counterpart in our graph; ``what`` names the element."""

    def __init__(self, what: str, why: str):
        super().__init__(f"{what}: {why}")
        self.what = what
        self.why = why


def node_msg(ty: Any, node: Node) -> Any:
    return ty.make(f"{km.PACKAGE}/msg/Node", node_name=node.id, node_class=node.type)


def edge_msg(ty: Any, edge: Edge, stamp_ns: int) -> Any:
    """The message of a text or transform edge (a transform stamped ``stamp_ns``)."""
    content_type = f"{km.PACKAGE}/msg/Content"
    if edge.kind == TEXT:
        content = ty.make(content_type, type=km.STRING, string_value=edge.content)
    else:
        (x, y, z), (qx, qy, qz, qw) = edge.pose.xyz, edge.pose.as_quat()
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        tf = ty.make(
            "geometry_msgs/msg/TransformStamped",
            header=ty.make("std_msgs/msg/Header", frame_id=edge.source,
                           stamp=ty.make("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)),
            child_frame_id=edge.target,
            transform=ty.make("geometry_msgs/msg/Transform",
                              translation=ty.make("geometry_msgs/msg/Vector3", x=x, y=y, z=z),
                              rotation=ty.make("geometry_msgs/msg/Quaternion",
                                               x=qx, y=qy, z=qz, w=qw)))
        content = ty.make(content_type, type=km.TF, tf_value=tf)
    return ty.make(f"{km.PACKAGE}/msg/Edge", source_node_id=edge.source,
                   target_node_id=edge.target, content=content)


def graph_msg(ty: Any, graph: GraphBase, stamp_ns: int) -> Any:
    """The whole graph, nodes first (a receiver adds an edge only between nodes it has)."""
    return ty.make(f"{km.PACKAGE}/msg/Graph",
                   nodes=[node_msg(ty, n) for n in graph.nodes()],
                   edges=[edge_msg(ty, e, stamp_ns) for e in graph.edges()])


def _name(value: Any, what: str) -> str:
    if not isinstance(value, str) or not value:
        raise Unmapped(what, "is empty; our graph names every node and text edge")
    if len(value) > MAX_NAME:
        raise Unmapped(what, f"is {len(value)} characters long, more than {MAX_NAME}")
    return value


def node_mutation(msg: Any) -> dict[str, Any]:
    """The ``add_node`` of a ``Node`` message (its properties are not carried)."""
    node_id = _name(msg.node_name, "node_name")
    return mutations.add_node(node_id, _name(msg.node_class, f"node {node_id!r}: node_class"))


def edge_key(msg: Any) -> tuple[str, str, str, str | None]:
    """The kg edge key an ``Edge`` message stands for; :class:`Unmapped` if none."""
    source = _name(msg.source_node_id, "source_node_id")
    target = _name(msg.target_node_id, "target_node_id")
    kind = msg.content.type
    if kind == km.STRING:
        return source, target, TEXT, _name(msg.content.string_value,
                                           f"edge {source!r} -> {target!r}: string_value")
    if kind in (km.TF, km.STATICTF):
        return source, target, TRANSFORM, None
    name = km.CONTENT_NAMES[kind] if kind < len(km.CONTENT_NAMES) else str(kind)
    raise Unmapped(f"edge {source!r} -> {target!r}",
                   f"content type {name} has no counterpart (only STRING, TF, STATICTF)")


def edge_mutation(msg: Any, *, remove: bool = False) -> dict[str, Any]:
    """The kg mutation of an ``UPDATE`` (or, ``remove``, a ``REMOVE``) of an edge.
    A removal of something absent is not an error (``missing_ok``), as in theirs."""
    source, target, kind, text = edge_key(msg)
    if text is not None:
        return (mutations.remove_edge(source, target, text, missing_ok=True) if remove
                else mutations.add_edge(source, target, text))
    if remove:
        return mutations.remove_transform(source, target, missing_ok=True)
    tr = msg.content.tf_value.transform
    t, q = tr.translation, tr.rotation
    # Numbers as they came: the graph refuses a NaN or a zero quaternion.
    return mutations.set_transform(source, target, xyz=(t.x, t.y, t.z),
                                   quat=(q.x, q.y, q.z, q.w))
