"""Random scenes for property tests and benchmarks: tables anywhere, people walking.

:func:`random_scene` builds a :class:`attention.trials.scenario.Scenario` from a seed: 1-6
tables (ten points each) at random distances, bearings and headings around the robot -
some straddling the pan limits, where only part of a table is in view - and optionally
people walking to and fro across the room at a given speed. The head is the bundled
scenes' (the paper's geometry, 58 x 45 deg camera, pan +-1.9 rad). Same seed, same scene.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .scenario import EdgeSpec, EventSpec, Scenario

__all__ = ["random_scene", "walking_person_scene", "walking_scene", "bundled_head"]


def bundled_head() -> Any:
    """The head file of the bundled scenes."""
    from .scenario_file import bundled_scenarios, load_scenario

    return load_scenario(bundled_scenarios()["exp2_one_table"]).head_config()


def _want(target: str) -> EdgeSpec:
    return EdgeSpec("robot", target, "want_see")


def _walk(events: list[EventSpec], name: str, start: np.ndarray, end: np.ndarray, speed: float,
          duration: float) -> None:
    """A person pacing from ``start`` to ``end`` and back at ``speed`` m/s."""
    leg = float(np.linalg.norm(end - start)) / speed
    v = (end - start) / leg
    t, here, sign = 0.0, start, 1.0
    while t < duration:
        events.append(EventSpec(t, "set_transform", len(events),
                                edge=EdgeSpec("robot", name, None, tuple(here.tolist())),
                                velocity=tuple((sign * v).tolist())))
        t += leg
        here = end if sign > 0 else start
        sign = -sign


def random_scene(seed: int, *, tables: int | tuple[int, int] = (1, 6), persons: int = 0,
                 speed: float = 1.0, duration: float = 60.0, straddle: float = 0.35,
                 head: Any = None) -> Scenario:
    """A scene of ``tables`` tables (a count, or an inclusive range to draw from) and
    ``persons`` people walking at ``speed`` m/s; each table straddles a pan limit with
    probability ``straddle``. Tables stand 1.2-3.2 m from the robot, people pace 1.5-3 m
    away."""
    rng = np.random.default_rng(seed)
    n = tables if isinstance(tables, int) else int(rng.integers(tables[0], tables[1] + 1))
    nodes: list[tuple[str, str]] = [("robot", "robot")]
    edges: list[EdgeSpec] = []
    events: list[EventSpec] = []
    for k in range(n):
        name = f"t{k + 1}"
        if rng.random() < straddle:
            az = rng.choice([-1.0, 1.0]) * rng.uniform(1.75, 2.15)
        else:
            az = rng.uniform(-1.5, 1.5)
        r = rng.uniform(1.2, 3.2)
        yaw = rng.uniform(-math.pi, math.pi)
        nodes.append((name, "table"))
        edges.append(EdgeSpec("robot", name, None, (r * math.cos(az), r * math.sin(az), 0.0),
                              (0.0, 0.0, yaw)))
        edges.append(_want(name))
    for k in range(persons):
        name = f"p{k + 1}"
        d = rng.uniform(1.5, 3.0)
        a, b = rng.uniform(-1.2, 1.2, 2)
        start = np.array([d * math.cos(a), d * math.sin(a), 0.0])
        end = np.array([d * math.cos(b), d * math.sin(b), 0.0])
        if np.linalg.norm(end - start) < 0.5:
            end = start + np.array([0.0, 1.0, 0.0])
        nodes.append((name, "person"))
        edges.append(EdgeSpec("robot", name, None, tuple(start.tolist())))
        edges.append(_want(name))
        _walk(events, name, start, end, speed, duration)
    events.sort(key=lambda e: e.at)
    events = [EventSpec(e.at, e.action, i, e.id, e.type, e.edge, e.velocity)
              for i, e in enumerate(events)]
    return Scenario(duration, "robot", nodes, edges, events,
                    bundled_head() if head is None else head, name=f"random-{seed}")


def walking_person_scene(*, distance: float = 1.5, speed: float = 1.0, half_width: float = 1.2,
                         duration: float = 30.0, head: Any = None) -> Scenario:
    """One person pacing across in front of the robot at ``speed`` m/s, ``distance`` m
    ahead (from y = -``half_width`` to +``half_width`` and back): the pursuit scene."""
    return walking_scene((distance, -half_width), (distance, half_width), speed=speed,
                         duration=duration, head=head, name="walking-person")


def walking_scene(start: tuple[float, float], end: tuple[float, float], *, speed: float = 1.0,
                  duration: float = 30.0, head: Any = None, name: str = "walking") -> Scenario:
    """One person (``ann``) pacing from ``start`` to ``end`` (x, y on the floor, robot
    frame) and back at ``speed`` m/s."""
    nodes = [("robot", "robot"), ("ann", "person")]
    a = np.array([start[0], start[1], 0.0])
    b = np.array([end[0], end[1], 0.0])
    edges = [EdgeSpec("robot", "ann", None, tuple(a.tolist())), _want("ann")]
    events: list[EventSpec] = []
    _walk(events, "ann", a, b, speed, duration)
    return Scenario(duration, "robot", nodes, edges, events,
                    bundled_head() if head is None else head, name=name)
