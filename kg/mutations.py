"""Mutations as plain data: the one currency in which the graph changes.

Every public mutator of :class:`kg.GraphBase` builds one of these dicts and hands it to
``_apply``; an :class:`kg.Event` converts back with :func:`from_event`, so a log of them
replays a graph. The formats::

    {"op": "add_node",         "id": str, "type": str}
    {"op": "remove_node",      "id": str, "missing_ok": bool}
    {"op": "add_edge",         "source": str, "target": str, "content": str}
    {"op": "remove_edge",      "source": str, "target": str, "content": str, "missing_ok": bool}
    {"op": "set_transform",    "source": str, "target": str, "xyz": [3], "rpy": [3] | "quat": [4]}
    {"op": "remove_transform", "source": str, "target": str, "missing_ok": bool}

``missing_ok`` is optional (default false). Values are validated when applied, not here,
so a dict that came from a file or a wire gets the same checks as an API call.
"""

from __future__ import annotations

from typing import Any

from .model import TEXT

OPS = ("add_node", "remove_node", "add_edge", "remove_edge", "set_transform", "remove_transform")

__all__ = [
    "OPS",
    "add_node",
    "remove_node",
    "add_edge",
    "remove_edge",
    "set_transform",
    "remove_transform",
    "from_event",
]


def add_node(id: str, type: str) -> dict[str, Any]:
    return {"op": "add_node", "id": id, "type": type}


def remove_node(id: str, missing_ok: bool = False) -> dict[str, Any]:
    return {"op": "remove_node", "id": id, "missing_ok": missing_ok}


def add_edge(source: str, target: str, content: str) -> dict[str, Any]:
    return {"op": "add_edge", "source": source, "target": target, "content": content}


def remove_edge(source: str, target: str, content: str, missing_ok: bool = False) -> dict[str, Any]:
    return {"op": "remove_edge", "source": source, "target": target, "content": content,
            "missing_ok": missing_ok}


def set_transform(source: str, target: str, xyz: Any = None, rpy: Any = None, quat: Any = None) -> dict[str, Any]:
    m: dict[str, Any] = {"op": "set_transform", "source": source, "target": target}
    if xyz is not None:
        m["xyz"] = xyz
    if rpy is not None:
        m["rpy"] = rpy
    if quat is not None:
        m["quat"] = quat
    return m


def remove_transform(source: str, target: str, missing_ok: bool = False) -> dict[str, Any]:
    return {"op": "remove_transform", "source": source, "target": target, "missing_ok": missing_ok}


def from_event(event: Any) -> dict[str, Any]:
    """The mutation that reproduces ``event`` on a graph in the state just before it."""
    if event.node is not None:
        if event.action == "added":
            return add_node(event.node.id, event.node.type)
        return remove_node(event.node.id)
    edge = event.edge
    if event.action == "removed":
        if edge.kind == TEXT:
            return remove_edge(edge.source, edge.target, edge.content)
        return remove_transform(edge.source, edge.target)
    if edge.kind == TEXT:
        return add_edge(edge.source, edge.target, edge.content)
    return {"op": "set_transform", "source": edge.source, "target": edge.target, **edge.content.to_dict()}
