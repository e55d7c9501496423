"""``GraphBase``: the interface every knowledge-graph backend offers its users.

The mutators are concrete here and only build a plain-data mutation (:mod:`kg.mutations`)
for ``_apply``, the single path by which a backend changes and where values are
validated; queries, frames, subscriptions and transactions are each backend's own.

Semantics all backends keep: nodes ``(id, type)`` with unique ids; text edges (several
per pair, an exact duplicate merged) and at most one transform per ordered pair; an edge
needs both nodes; removing a node removes its edges first; transform edges form a forest
(a transform that would close a loop is refused); one event per change, delivered after
the change is applied, in the order changes happened.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from typing import Any

import numpy as np

from . import mutations
from .errors import InvalidValue
from .events import Event, Subscription
from .model import TEXT, TRANSFORM, Edge, Node, Pose

__all__ = ["GraphBase"]


class GraphBase(abc.ABC):
    """Abstract knowledge graph; see the module docstring for the contract."""

    # -- the one mutation path ---------------------------------------------------

    @abc.abstractmethod
    def _apply(self, mutation: Mapping[str, Any]) -> list[Event]:
        """Validate and apply one mutation atomically; return the events it produced
        (empty for a no-op such as a duplicate edge)."""

    def apply(self, mutation: Mapping[str, Any]) -> list[Event]:
        """Apply a mutation dict (see :mod:`kg.mutations`); return its events."""
        if not isinstance(mutation, Mapping):
            raise InvalidValue(f"a mutation is a mapping, got {mutation!r}", where="mutation")
        return self._apply(mutation)

    @abc.abstractmethod
    def transaction(self) -> AbstractContextManager[GraphBase]:
        """``with graph.transaction():`` groups mutations: other threads see all or
        none of them, subscribers get their events after the block, and an exception
        leaving the block undoes them all."""

    # -- mutators ----------------------------------------------------------------

    def add_node(self, id: str, type: str) -> Node:
        """Add node ``id`` of ``type``. Same id and type again is a no-op; another
        type raises :class:`kg.NodeTypeConflict`."""
        self._apply(mutations.add_node(id, type))
        return Node(id, type)

    def remove_node(self, id: str, *, missing_ok: bool = False) -> bool:
        """Remove a node and every edge into or out of it (an event each, then the
        node's). Returns False if it did not exist and ``missing_ok``."""
        return bool(self._apply(mutations.remove_node(id, missing_ok)))

    def add_edge(self, source: str, target: str, content: str) -> Edge:
        """Add the text edge ``source -> target`` (``source == target`` for a
        one-argument predicate). An exact duplicate is merged without an event."""
        events = self._apply(mutations.add_edge(source, target, content))
        return events[0].edge if events else Edge(source, target, TEXT, content)  # type: ignore[return-value]

    def set_transform(self, source: str, target: str, xyz: Any = None, rpy: Any = None,
                      *, quat: Any = None, pose: Pose | None = None) -> Edge:
        """Set the pose of frame ``target`` in frame ``source``: ``xyz`` metres with
        ``rpy`` (roll, pitch, yaw; fixed axes X-Y-Z) or ``quat`` (x, y, z, w), or a
        :class:`kg.Pose`. ``xyz`` defaults to the origin and the rotation to the
        identity. Setting it again updates it ("updated" event); the same pose again
        is a no-op. Stored as given (rpy stays rpy, quat stays quat)."""
        if pose is not None:
            if not isinstance(pose, Pose):
                raise InvalidValue(f"pose must be a kg.Pose, got {pose!r}", where="pose")
            if xyz is not None or rpy is not None or quat is not None:
                raise InvalidValue("give pose or xyz/rpy/quat, not both", where="pose")
            m = {"op": "set_transform", "source": source, "target": target, **pose.to_dict()}
        else:
            m = mutations.set_transform(source, target, xyz, rpy, quat)
        events = self._apply(m)
        if events:
            return events[-1].edge  # type: ignore[return-value]
        return Edge(source, target, TRANSFORM, self.get_transform(source, target))

    def remove_edge(self, source: str, target: str, content: str, *, missing_ok: bool = False) -> bool:
        """Remove one text edge. Missing: :class:`kg.EdgeNotFound`, or False if ``missing_ok``."""
        return bool(self._apply(mutations.remove_edge(source, target, content, missing_ok)))

    def remove_transform(self, source: str, target: str, *, missing_ok: bool = False) -> bool:
        """Remove the transform edge ``source -> target`` (this exact direction)."""
        return bool(self._apply(mutations.remove_transform(source, target, missing_ok)))

    # -- queries -----------------------------------------------------------------

    @abc.abstractmethod
    def get_node(self, id: str) -> Node:
        """The node ``id``; :class:`kg.NodeNotFound` if absent."""

    @abc.abstractmethod
    def has_node(self, id: str) -> bool: ...

    @abc.abstractmethod
    def nodes(self, type: str | None = None) -> list[Node]:
        """All nodes, or those of ``type``, in insertion order."""

    @abc.abstractmethod
    def edges(self, source: str | None = None, target: str | None = None, kind: str | None = None,
              content: Any = None, *, content_regex: str | None = None) -> list[Edge]:
        """Edges matching every filter given. ``content`` is an exact string or a
        compiled ``re.Pattern`` (whole-content match); ``content_regex`` a pattern
        string. A content filter only matches text edges."""

    @abc.abstractmethod
    def has_edge(self, source: str, target: str, content: Any = None, *, kind: str | None = None,
                 content_regex: str | None = None) -> bool: ...

    @abc.abstractmethod
    def get_transform(self, source: str, target: str) -> Pose:
        """The stored pose of the edge ``source -> target`` (not a chained lookup);
        :class:`kg.EdgeNotFound` if there is none in that direction."""

    # -- frames ------------------------------------------------------------------

    @abc.abstractmethod
    def transform(self, from_frame: str, to_frame: str) -> np.ndarray:
        """4x4 matrix ``T_to_from`` mapping points expressed in ``from_frame`` into
        ``to_frame``, chained through the transform edges in either direction.
        :class:`kg.FrameError` (``.frames``) if no chain joins them."""

    @abc.abstractmethod
    def can_transform(self, from_frame: str, to_frame: str) -> bool: ...

    @abc.abstractmethod
    def frame_path(self, from_frame: str, to_frame: str) -> list[str]:
        """The frames on the chain ``transform()`` composes, both ends included."""

    def transform_point(self, point: Any, from_frame: str, to_frame: str) -> np.ndarray:
        """A point ``(x, y, z)``, or an ``(N, 3)`` array of points, from one frame into another."""
        p = np.asarray(point, dtype=float)
        if p.ndim == 0 or p.shape[-1] != 3:
            raise InvalidValue(f"expected a point (3,) or points (N, 3), got shape {p.shape}", where="point")
        t = self.transform(from_frame, to_frame)
        return p @ t[:3, :3].T + t[:3, 3]

    # -- subscriptions -----------------------------------------------------------

    @abc.abstractmethod
    def subscribe(self, callback: Callable[[Event], Any], kind: Any = None, content: Any = None, *,
                  content_regex: str | None = None, source: str | None = None,
                  target: str | None = None, type: str | None = None,
                  source_type: str | None = None, target_type: str | None = None,
                  action: Any = None, match: Callable[[Event], bool] | None = None,
                  replay: bool = False) -> Subscription:
        """Call ``callback(event)`` for every matching change; return the handle.

        ``kind``: ``"node"``, ``"text"``, ``"transform"``, ``"edge"`` (both edge kinds)
        or a collection of them. ``action``: ``"added"``/``"removed"``/``"updated"``
        or a collection. ``content``/``content_regex``/``source``/``target`` as in
        :meth:`edges`; ``type`` filters node events by node type; ``source_type`` /
        ``target_type`` filter edge events by their end nodes' types; ``match`` is any
        extra predicate on the event. ``replay=True`` first delivers a synthetic
        "added" event (``replay=True``) for each matching node and edge present now.
        """

    # -- plain data --------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """``{"schema": 1, "nodes": [...], "edges": [...]}`` (see :mod:`kg.files`)."""
        from .files import graph_to_dict

        return graph_to_dict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> GraphBase:
        """A new graph of this class built from :meth:`to_dict` data, validated."""
        from .files import graph_from_dict

        return graph_from_dict(data, cls())
