"""The attention server's hooks as records: what a recorder and a live view are fed.

:class:`AttentionFeed` is a :class:`attention.server.ServerListener` that turns each hook
into plain records (:mod:`recording.records`) and hands them to its sinks - callables that
only queue (a :class:`recording.recorder.Recorder`'s ``record``, a live view's ``put``).
It runs on the server's thread, so it does only what a sample needs at once: copy the
floats, test the fovea (vectorised) and update the unattended clock; building messages,
serializing, writing and drawing happen on the sinks' own threads.

:func:`scene_records` gives the static part a view draws: the scene's items from the
scenario's graph (tables, persons, objects) as boxes, and the fixed frames.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from attention.server import ServerListener

from .records import Event, Goal, HeadGeometry, JointSample, PointsSample
from .unattended import UnattendedClock

__all__ = ["AttentionFeed", "head_geometry"]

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
