"""The attention server's hooks as records: what a recorder and a live view are fed.

:class:`AttentionFeed` is a :class:`attention.server.ServerListener` that turns each hook
into plain records (:mod:`recording.records`) and hands them to its sinks - callables that
only queue (a :class:`recording.recorder.Recorder`'s ``record``, a live view's ``put``).
It runs on the server's thread, so it does only what a sample needs at once: copy the
floats, test the fovea (vectorised) and update the unattended clock; building messages,
serializing, writing and drawing happen on the sinks' own threads.

:func:`scene_of` gives what a view draws of the scene: its tables, persons and objects as
boxes where the graph has them; :class:`SceneWatch` hands it over again when it changes.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from attention.server import ServerListener

from .records import Event, Goal, HeadGeometry, JointSample, PointsSample, Scene, SceneItem
from .unattended import UnattendedClock

__all__ = ["AttentionFeed", "SceneWatch", "ScenarioWatch", "head_geometry", "scene_of", "SCENE_SHAPES"]

Sink = Callable[[Any], Any]


def head_geometry(config: Any) -> HeadGeometry:
    """The recording's head geometry from a ``neck_driver.config.HeadConfig``."""
    import math

    g, c = config.geometry, config.camera
    return HeadGeometry(pan_axis=tuple(g.pan_axis), tilt_offset=tuple(g.tilt_offset),
                        camera_offset=tuple(g.camera_offset), hfov=math.radians(c.hfov_deg),
                        vfov=math.radians(c.vfov_deg), fovea=c.fovea)


def _jsonable(info: Any) -> dict[str, Any]:
    return json.loads(json.dumps(dict(info), default=str))


class AttentionFeed(ServerListener):
    """Records of the server's hooks for ``sinks``; ``in_fovea(pan, tilt, xyz)`` is the
    head model's fovea test."""

    def __init__(self, sinks: Sequence[Sink],
                 in_fovea: Callable[[float, float, np.ndarray], np.ndarray]):
        self.sinks = list(sinks)
        self.in_fovea = in_fovea
        self._clock = UnattendedClock()
        self._targets: tuple[str, ...] = ()
        self._tour: tuple[str, ...] = ()

    def put(self, record: Any) -> None:
        for sink in self.sinks:
            sink(record)

    def on_points_added(self, ids: Sequence[str], t: float) -> None:
        self.put(Event(t, "added", tuple(ids)))

    def on_points_removed(self, ids: Sequence[str], t: float) -> None:
        self.put(Event(t, "removed", tuple(ids)))

    def on_sample(self, t: float, state: Any, ids: Sequence[str], xyz: np.ndarray) -> None:
        pan, tilt = state.pan, state.tilt
        self.put(JointSample(t, ("pan", "tilt"), (pan.position, tilt.position),
                             (pan.velocity, tilt.velocity), (pan.load, tilt.load)))
        ids = tuple(ids)
        xyz = np.array(xyz, dtype=float).reshape(-1, 3)
        seen = (self.in_fovea(pan.position, tilt.position, xyz) if ids
                else np.zeros(0, dtype=bool))
        self.put(PointsSample(t, ids, xyz, self._clock.update(t, ids, seen),
                              np.asarray(seen, dtype=bool), self._targets))

    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None:
        self.put(Event(t, "attend", tuple(ids), how))

    def on_unreachable(self, pid: str, reason: str, t: float) -> None:
        self.put(Event(t, "unreachable", (pid,), reason))

    def on_reachable(self, pid: str, t: float) -> None:
        self.put(Event(t, "reachable", (pid,)))

    def on_dwell(self, targets: Sequence[str], t: float) -> None:
        self.put(Event(t, "dwell", tuple(targets)))

    def on_dwell_end(self, t: float, credited: bool) -> None:
        self.put(Event(t, "dwell_end", (), "credited" if credited else "not credited"))

    def on_fixation(self, decision: Any, t: float) -> None:
        self._targets = tuple(decision.targets)
        self._tour = tuple(" ".join(ids) for ids in getattr(decision, "tour", ()))
        goal = (() if decision.pan is None or decision.tilt is None
                else (float(decision.pan), float(decision.tilt)))
        self.put(Event(t, "fixation", self._targets, decision.note, goal))

    def on_move(self, targets: Sequence[str], goal: tuple[float, float], arrival: float,
                t: float) -> None:
        self.put(Goal(t, tuple(targets), float(goal[0]), float(goal[1]), float(arrival),
                      self._tour))

    def on_watchdog(self, goal: tuple[float, float], state: Any, t: float) -> None:
        self.put(Event(t, "watchdog", (), "", (float(goal[0]), float(goal[1]))))

    def on_fault(self, kind: str, info: dict, t: float) -> None:
        self.put(Event(t, "fault", (), kind, (), _jsonable(info)))

    def on_ignored(self, node: str, node_type: str, reason: str, t: float) -> None:
        self.put(Event(t, "ignored", (node,), reason, (), {"type": node_type}))

    def on_served(self, node: str, t: float) -> None:
        self.put(Event(t, "served", (node,)))


# The boxes a view draws for the stimulus types, in the node's frame: (centre, size), m.
# They follow the clients' points: a table's surface at 0.75 m with seats at +-0.6 m, a
# person's face at 1.6 m, an object at its frame's origin.
SCENE_SHAPES = {
    "table": ((0.0, 0.0, 0.725), (1.2, 0.6, 0.05)),
    "person": ((0.0, 0.0, 0.85), (0.4, 0.4, 1.7)),
    "object": ((0.0, 0.0, 0.0), (0.1, 0.1, 0.1)),
}


def scene_of(graph: Any, robot: str, t: float) -> Scene:
    """The scene's tables, persons and objects where the graph has them now (robot
    frame); a node whose frame does not resolve is left out."""
    from .frames import quat_from_matrix

    items = []
    for kind, (centre, size) in SCENE_SHAPES.items():
        for node in sorted(graph.nodes(kind), key=lambda n: n.id):
            try:
                m = np.asarray(graph.transform(node.id, robot), dtype=float)
            except Exception:   # no transform to the robot (yet): nothing to draw
                continue
            xyz = m[:3, :3] @ np.asarray(centre) + m[:3, 3]
            items.append(SceneItem(kind, node.id, (float(xyz[0]), float(xyz[1]),
                                                   float(xyz[2])), size, robot,
                                   quat_from_matrix(m[:3, :3])))
    return Scene(t, tuple(items))


class SceneWatch:
    """A tick hook: every ``period_s`` of the run's clock, the scene as the graph has it,
    handed to ``put`` when it changed (a person walked, a table came)."""

    def __init__(self, graph: Any, robot: str, put: Sink, period_s: float = 0.5):
        self.graph, self.robot, self.put = graph, robot, put
        self.period_s = float(period_s)
        self._next = -np.inf
        self._items: tuple[SceneItem, ...] | None = None

    def __call__(self, now: float) -> None:
        if now < self._next:
            return
        self._next = now + self.period_s
        scene = scene_of(self.graph, self.robot, now)
        if scene.items != self._items:
            self._items = scene.items
            self.put(scene)


class ScenarioWatch:
    """A :class:`SceneWatch` on a scenario's own graph, played from the first tick (for a
    simulation, whose graph is its own): the scene as the scenario has it at each time."""

    def __init__(self, scenario: Any, put: Sink, period_s: float = 0.5):
        self.scenario, self.put, self.period_s = scenario, put, period_s
        self._pump: Any = None
        self._watch: SceneWatch | None = None

    def __call__(self, now: float) -> None:
        if self._watch is None:
            graph = self.scenario.build_graph()
            self._pump = self.scenario.tick_hook(graph, now)
            self._watch = SceneWatch(graph, self.scenario.robot, self.put, self.period_s)
        self._pump(now)
        self._watch(now)
