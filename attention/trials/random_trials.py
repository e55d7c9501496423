"""Trials on random scenes: every dwelling policy, the lower bound and the oracle; pursuit.

:func:`random_trial` runs one :func:`attention.trials.random_scenes.random_scene` with the
paper, round-robin and coverage policies (the whole stack, simulated) and, for a static
scene, its lower bound and - when ``oracle`` - the exhaustive search's best schedule
(:func:`attention.trials.oracle.oracle`). :func:`pursuit_trial` runs a walking person with
and without pursuit and reports the tracking error. ``tools/bench_attention.py`` prints
both; the property tests check the issue's aims on them.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import Any

from ..server import ServerListener
from .bounds import lower_bound_reporter
from .oracle import oracle as exhaustive
from .random_scenes import random_scene, walking_person_scene
from .simulate import Simulation, dynamics_options, simulate

__all__ = ["DWELLING", "AttendCounts", "random_trial", "pursuit_trial"]

#: The policies that dwell on what they credit (the bound is for them).
DWELLING = ("paper", "round-robin", "coverage")


class AttendCounts(ServerListener):
    """How often each point was attended (credited) in a run."""

    def __init__(self) -> None:
        self.counts: Counter[str] = Counter()

    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None:
        self.counts.update(ids)


def random_trial(seed: int, *, tables: int | tuple[int, int] = (1, 3), persons: int = 0,
                 duration: float = 60.0, oracle: bool = True,
                 oracle_simulate: int = 3) -> dict[str, Any]:
    """One random scene: per policy its max unattended time of the points in reach
    (``Report.in_reach_max_s``), attend counts per point and the tracking error; the
    points no pose holds (``unreachable``); the bound (static scenes: no one walks); the
    oracle's best (``oracle``, static scenes)."""
    scene = random_scene(seed, tables=tables, persons=persons, duration=duration)
    out: dict[str, Any] = {"seed": seed, "scene": scene.name, "policies": {}}
    bound = None
    for policy in DWELLING:
        counts = AttendCounts()
        with Simulation(scene, policy) as sim:
            sim.server.listeners.append(counts)
            report = sim.run(duration)
            if bound is None and not scene.moving:
                bound = lower_bound_reporter(sim, report)["lower_bound_s"]
        out["points"] = report.points
        out["unreachable"] = list(report.unreachable)
        out["policies"][policy] = {"max_s": report.in_reach_max_s,
                                   "tracking_error_rad": report.tracking_error_rad,
                                   "attended": dict(counts.counts)}
    out["lower_bound_s"] = bound
    out["moving"] = persons > 0
    out["oracle_s"] = None
    if oracle and persons == 0:
        out["oracle_s"] = exhaustive(scene, duration=duration,
                                     simulate=oracle_simulate).best_s
    return out


def pursuit_trial(policy: str, *, distance: float = 1.5, speed: float = 1.0,
                  duration: float = 60.0, dynamics: str = "ideal",
                  load: str | None = None) -> dict[str, Any]:
    """A person pacing across ``distance`` m ahead at ``speed`` m/s: the tracking error and
    max unattended time with pursuit and without, both joints on the emulator model
    ``dynamics`` carrying ``load``."""
    scene = walking_person_scene(distance=distance, speed=speed, duration=duration)
    out: dict[str, Any] = {"policy": policy, "distance_m": distance, "speed_m_s": speed,
                           "dynamics": dynamics}
    servos = dynamics_options(dynamics, load)
    for key, on in (("pursuit", True), ("no_pursuit", False)):
        r = simulate(scene, policy, pursuit=on, servo_options=servos)
        out[key] = {"tracking_error_rad": r.report.tracking_error_rad,
                    "max_s": r.report.unattended_s["max"], "wall_s": r.wall_s}
    return out
