"""The lower bound of a scene's maximum unattended time, through the real camera.

:func:`scene_lower_bound` is the number ``neck simulate --json`` reports as
``lower_bound_s``; :func:`lower_bound_reporter` adds it to a summary. The theorem and its
proof are :mod:`attention.planning.bound`'s; this module feeds it what a scenario means:
which points exist when (:func:`scene_phases`), where the real head must look for each,
and which poses' fovea holds them (:func:`phase_bound`). The bound is sound only if the
regions' boxes contain the true regions, hence the probe's margin. A scene that changes
is split into static phases and the maximum over the phases long enough to reach their
steady state is reported; a scene with moving frames has none. docs/design.md
("The lower bound of a scene") has the reasoning.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..clients import make_clients
from ..kinematics import HeadModel
from ..movetime import MoveTimeModel
from ..planning import ProfileMetric, lower_bound, probe_extents
from ..planning.bound import NOTE
from ..policies.coverage import camera_covers, head_limits
from ..scene import no_scene_reporter
from .scenario import apply_event

__all__ = ["NOTE", "Phase", "lower_bound_reporter", "phase_bound", "scene_lower_bound",
           "scene_phases"]


@dataclass(frozen=True)
class Phase:
    """One static stretch of a scenario: [start_s, end_s) with these points (robot frame)."""

    start_s: float
    end_s: float
    ids: tuple[str, ...]
    xyz: np.ndarray


class _Collect:
    """A point sink that just keeps the points (the clients' view of a server)."""

    def __init__(self) -> None:
        self.points: dict[str, Any] = {}

    def add_points(self, points: Sequence[Any]) -> None:
        for p in points:
            self.points[p.id] = p

    def remove_points(self, type: str, instance: str | None = None) -> list[str]:
        gone = [pid for pid, p in self.points.items()
                if p.type == type and (instance is None or p.instance == instance)]
        for pid in gone:
            del self.points[pid]
        return gone


def _resolve(graph: Any, robot: str, points: dict[str, Any]) -> tuple[tuple[str, ...], np.ndarray]:
    ids = tuple(sorted(points))
    xyz = np.full((len(ids), 3), np.nan)
    for i, pid in enumerate(ids):
        p = points[pid]
        try:
            m = graph.transform(p.frame, robot)
        except (KeyError, ValueError):
            continue
        xyz[i] = m[:3, :3] @ np.asarray(p.xyz) + m[:3, 3]
    return ids, xyz


def scene_phases(scenario: Any, duration: float | None = None) -> list[Phase]:
    """The static phases of ``scenario`` up to ``duration`` (default: the scenario's).

    Replays the scenario's events on a scratch graph with the real clients (so exactly the
    points a run would hold), one phase per distinct event time. Moving frames are not
    followed (a moving scenario has no bound anyway)."""
    end = float(scenario.duration if duration is None else duration)
    graph = scenario.build_graph()
    sink = _Collect()
    clients = make_clients(graph, sink, points=scenario.client_points)
    try:
        phases: list[Phase] = []
        events = list(scenario.events)
        t, i = 0.0, 0
        while True:
            while i < len(events) and events[i].at <= t + 1e-9:
                apply_event(graph, events[i])
                i += 1
            t_next = min(events[i].at if i < len(events) else math.inf, end)
            ids, xyz = _resolve(graph, scenario.robot, sink.points)
            if t_next > t:
                phases.append(Phase(t, t_next, ids, xyz))
            if t_next >= end:
                return phases
            t = t_next
    finally:
        for c in clients:
            c.close(remove_points=False)


_CACHE: OrderedDict[tuple, dict[str, Any]] = OrderedDict()


def phase_bound(config: Any, xyz: np.ndarray, dwell: float) -> dict[str, Any]:
    """The bound of one point set (robot-frame ``xyz``) under head ``config`` and ``dwell``.

    Returns ``{"bound_s", "argument", "witness" (row indices), "cover_lb", "reachable",
    "exact"}``; cached by the point set, the head and the dwell (one computation per static
    scene, not one per cycle)."""
    head = HeadModel.from_config(config)
    model = MoveTimeModel.from_config(config)
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    key = (head, model, float(dwell), np.round(np.nan_to_num(xyz, nan=1e9), 9).tobytes())
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return dict(hit)
    aim = head.aim(xyz) if len(xyz) else None
    rows = np.flatnonzero(aim.reachable) if aim is not None else np.zeros(0, dtype=int)
    out: dict[str, Any] = {"bound_s": 0.0, "argument": "cycle", "witness": [], "cover_lb": 0,
                           "reachable": int(len(rows)), "exact": True}
    if aim is not None and len(rows):
        targets = np.column_stack([aim.pan[rows], aim.tilt[rows]])
        covers = camera_covers(head, xyz[rows])
        extents = probe_extents(covers, targets)
        lb = lower_bound(targets, extents, ProfileMetric.from_model(model), dwell,
                         limits=head_limits(head))
        if lb is not None:
            out.update(bound_s=float(lb.seconds), argument=lb.argument,
                       witness=[int(rows[i]) for i in lb.witness], cover_lb=int(lb.cover_lb),
                       exact=bool(lb.exact))
    _CACHE[key] = dict(out)
    while len(_CACHE) > 64:
        _CACHE.popitem(last=False)
    return out


def scene_lower_bound(scenario: Any, *, dwell: float = 1.0, duration: float | None = None,
                      config: Any = None) -> dict[str, Any]:
    """``{"lower_bound_s": float | None, "lower_bound": {...}}`` for a scenario.

    ``lower_bound_s`` is the maximum of the phases' bounds (null when frames move, or when
    no phase is long enough); ``lower_bound`` has the choice made, the note on what the
    bound is about and each phase (start, end, points, reachable, bound, argument,
    witness ids)."""
    config = scenario.head_config() if config is None else config
    detail: dict[str, Any] = {"choice": "max over static phases", "note": NOTE,
                              "dwell_s": float(dwell), "phases": []}
    if scenario.moving:
        detail["choice"] = "null: frames move"
        return {"lower_bound_s": None, "lower_bound": detail}
    best: float | None = None
    for ph in scene_phases(scenario, duration):
        b = phase_bound(config, ph.xyz, dwell)
        short = (ph.end_s - ph.start_s) < b["bound_s"]
        detail["phases"].append({
            "start_s": ph.start_s, "end_s": ph.end_s, "points": len(ph.ids),
            "reachable": b["reachable"], "bound_s": b["bound_s"], "argument": b["argument"],
            "cover_lb": b["cover_lb"], "witness": [ph.ids[i] for i in b["witness"]],
            "short": short})
        if not short and len(ph.ids):
            best = b["bound_s"] if best is None else max(best, b["bound_s"])
    return {"lower_bound_s": best, "lower_bound": detail}


def lower_bound_reporter(sim: Any, report: Any) -> dict[str, Any]:
    """A summary reporter: ``lower_bound_s``, its detail, and ``bound_ratio`` =
    ``unattended_s.max`` / ``lower_bound_s`` (null without a bound).

    ``sim`` is anything with ``scenario``, ``config`` (the head actually used) and
    ``dwell``; without a scenario there is no scene to bound: ``lower_bound_s`` is null."""
    if getattr(sim, "scenario", None) is None:
        return no_scene_reporter(sim, report)
    out = scene_lower_bound(sim.scenario, dwell=sim.dwell, duration=report.duration_s,
                            config=sim.config)
    lb = out["lower_bound_s"]
    u = report.unattended_s["max"]
    out["bound_ratio"] = (u / lb) if lb else None
    return out
