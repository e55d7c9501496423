"""A scenario as data: its graph, its timed events, and how they are applied to a graph.

:class:`Scenario` is what :mod:`attention.trials.scenario_file` reads from a TOML file; it
builds its initial graph, plays its events through a :class:`ScenarioPump` (a server tick
hook), and brings the summary's lower bound. It satisfies :class:`attention.scene.Scene`,
so an ``AttentionSystem`` plays it without importing the harness.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from ..scene import Reporter

__all__ = ["ACTIONS", "EdgeSpec", "EventSpec", "Scenario", "ScenarioPump", "apply_edge",
           "apply_event"]

ACTIONS = ("add_node", "remove_node", "add_edge", "remove_edge", "set_transform")


@dataclass(frozen=True)
class EdgeSpec:
    """A text edge (``content`` set) or a transform edge (``xyz`` and ``rpy`` or ``quat``:
    a quaternion ``(x, y, z, w)`` replaces ``rpy``, which is then None)."""

    source: str
    target: str
    content: str | None = None
    xyz: tuple[float, float, float] | None = None
    rpy: tuple[float, float, float] | None = (0.0, 0.0, 0.0)
    quat: tuple[float, float, float, float] | None = None

    @property
    def is_transform(self) -> bool:
        return self.content is None

    @property
    def rotation(self) -> dict[str, tuple[float, ...]]:
        """The rotation as ``set_transform`` keywords: ``{"quat": ...}`` or ``{"rpy": ...}``."""
        if self.quat is not None:
            return {"quat": self.quat}
        return {"rpy": self.rpy if self.rpy is not None else (0.0, 0.0, 0.0)}


@dataclass(frozen=True)
class EventSpec:
    at: float
    action: str
    index: int
    id: str | None = None
    type: str | None = None
    edge: EdgeSpec | None = None
    velocity: tuple[float, float, float] | None = None

    @property
    def key(self) -> str:
        return f"events[{self.index}]"

    @property
    def edge_spec(self) -> EdgeSpec:
        """The edge of an edge or transform event (every one has it)."""
        if self.edge is None:
            raise ValueError(f"{self.key}: a {self.action} event has no edge")
        return self.edge


@dataclass
class Scenario:
    duration: float
    robot: str
    nodes: list[tuple[str, str]]
    edges: list[EdgeSpec]
    events: list[EventSpec]
    head: Any = None                                 # a HeadConfig, or None for the default
    client_points: dict[str, list[tuple[float, float, float]]] = field(default_factory=dict)
    path: str | None = None
    name: str = "scenario"

    def build_graph(self, graph: Any = None) -> Any:
        """The initial graph (a new ``kg.Graph`` unless one is given)."""
        from kg import Graph

        g = Graph() if graph is None else graph
        for node_id, node_type in self.nodes:
            g.add_node(node_id, node_type)
        for e in self.edges:
            apply_edge(g, e)
        return g

    def head_config(self) -> Any:
        if self.head is not None:
            return self.head
        from neck_driver.config import default_config

        return default_config()

    @property
    def moving(self) -> bool:
        """True if some frame moves at a velocity during the scene. A transform set or
        added at an event (an object appearing, a jump) changes the scene between its
        phases; nothing moves within them."""
        return any(ev.action == "set_transform" and ev.velocity is not None
                   for ev in self.events)

    def tick_hook(self, graph: Any, t0: float) -> ScenarioPump:
        """The events applied to ``graph`` at their times from ``t0``."""
        return ScenarioPump(self, graph, t0)

    def summary_reporters(self) -> Sequence[Reporter]:
        """The scene's lower bound (``lower_bound_s``, ``lower_bound``, ``bound_ratio``)."""
        from .bounds import lower_bound_reporter

        return (lower_bound_reporter,)


def apply_edge(graph: Any, e: EdgeSpec) -> None:
    if e.is_transform:
        graph.set_transform(e.source, e.target, xyz=e.xyz, **e.rotation)
    else:
        graph.add_edge(e.source, e.target, e.content)


def apply_event(graph: Any, ev: EventSpec, xyz: tuple[float, float, float] | None = None) -> None:
    """Apply one event to ``graph`` (``xyz`` overrides a set_transform's start pose)."""
    if ev.action == "add_node":
        graph.add_node(ev.id, ev.type)
    elif ev.action == "remove_node":
        graph.remove_node(ev.id)
    elif ev.action == "add_edge" or ev.action == "set_transform":
        e = ev.edge_spec
        if xyz is not None:
            e = replace(e, xyz=xyz)
        apply_edge(graph, e)
    elif ev.action == "remove_edge":
        e = ev.edge_spec
        if e.is_transform:
            graph.remove_transform(e.source, e.target)
        else:
            graph.remove_edge(e.source, e.target, e.content)


class ScenarioPump:
    """A server tick hook: applies due events, then moves the frames that have a velocity.

    A ``set_transform`` with ``velocity`` makes its frame move from the event's pose at
    that speed (in the source frame) until the next event that sets, removes or replaces
    that transform (or removes one of its nodes).
    """

    def __init__(self, scenario: Scenario, graph: Any, t0: float = 0.0):
        self.graph = graph
        self.t0 = t0
        self.events = deque(scenario.events)
        # (source, target) -> (start time, start xyz, velocity, rotation keywords)
        self.moving: dict[tuple[str, str],
                          tuple[float, np.ndarray, np.ndarray, dict[str, tuple[float, ...]]]] = {}
        self.applied = 0

    def __call__(self, now: float) -> None:
        events = self.events
        while events and self.t0 + events[0].at <= now + 1e-9:
            ev = events.popleft()
            self._stop_motion(ev)
            apply_event(self.graph, ev)
            self.applied += 1
            if ev.action == "set_transform" and ev.velocity is not None:
                e = ev.edge_spec
                self.moving[(e.source, e.target)] = (self.t0 + ev.at, np.array(e.xyz),
                                                     np.array(ev.velocity), e.rotation)
        for (source, target), (ts, xyz0, v, rotation) in self.moving.items():
            xyz = xyz0 + v * (now - ts)
            self.graph.set_transform(source, target, xyz=tuple(xyz.tolist()), **rotation)

    def next_due(self) -> float:
        """When the next event falls due (the server wakes up exactly then)."""
        return self.t0 + self.events[0].at if self.events else float("inf")

    def _stop_motion(self, ev: Any) -> None:
        if ev.action == "remove_node":
            for key in [k for k in self.moving if ev.id in k]:
                del self.moving[key]
        elif isinstance(ev.edge, EdgeSpec) and ev.edge.is_transform:
            self.moving.pop((ev.edge.source, ev.edge.target), None)
