"""The lower bound of a scene's maximum unattended time, through the real camera.

Owns :func:`scene_phases` (the static point sets a scenario goes through), :func:`phase_bound`
(the bound of one point set under the scenario's head), :func:`scene_lower_bound` (the
number ``neck simulate --json`` reports as ``lower_bound_s``) and
:func:`lower_bound_reporter`, the hook for ``attention.simulate.simulate(reporters=...)``.
The theorem and its proof are :mod:`attention.planning.bound`'s; this module only feeds it
what a scenario means: which points exist when, where the real head must look for each,
and which poses' fovea holds them. It does not run trials or judge policies.

How a point set becomes a bound. The points are resolved to the robot frame, aimed with
:class:`attention.kinematics.HeadModel` (points it cannot aim at within the joint limits
are left out: no schedule credits them, and a bound for a subset is a bound for all); the
exact fovea test of the camera (offsets, image-plane tangents) is
:func:`attention.policies.coverage.camera_covers` with no margin; the regions' extents are
probed from that test (:func:`attention.planning.probe_extents`, with its 1.15 margin, so
that the boxes contain the true regions - the bound is sound only then); the metric is the
head file's profile (:class:`attention.planning.ProfileMetric`), the dwell the server's.

Scenes that change. A scenario whose point set changes over time (experiment 1: a table's
``want_see`` edge goes and comes back every 30 s) is split into *static phases* between
events. Each phase's bound is the steady-state bound of its point set: any schedule that
keeps attending those points has, once every one of them was credited in the phase, a gap
at least that long. We report the **maximum over the phases** that start before the end of
the trial, and the phases themselves: for exp1 each phase lasts 30 s, over three times its
bound, so the schedule has time to reach the regime the bound speaks of. (A phase much
shorter than its own bound would make the maximum optimistic; such phases are listed with
``"short": true`` and left out of the maximum.) A scenario in which frames move
(``Scenario.moving``) has no bound: ``lower_bound_s`` is null.

What the bound is about. It is a bound for *dwell-credited* attention (a point counts as
attended by a rest of at least one dwell with it in the fovea). The server's *seen* metric
also counts points that pass through the fovea while the head moves and around the dwell,
so a policy's ``unattended_s.max`` can come out somewhat lower than the bound; the ratio
max / bound is still how close to the limit a policy is.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["Phase", "scene_phases", "phase_bound", "scene_lower_bound", "lower_bound_reporter",
           "NOTE"]

NOTE = ("lower bound on the largest gap of dwell-credited attention (any schedule, this "
        "head, fovea and dwell); the seen metric also counts points passing through the "
        "fovea during moves and can come out lower. Changing scenes: maximum over static "
        "phases")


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
    from .clients import make_clients
    from .scenario import apply_event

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
    from .kinematics import HeadModel
    from .movetime import MoveTimeModel
    from .planning import ProfileMetric, lower_bound, probe_extents
    from .policies.coverage import camera_covers, head_limits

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
    if len(rows):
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
    """For ``simulate(reporters=[lower_bound_reporter])`` (and ``AttentionSystem``, which
    reports it by default): ``lower_bound_s``, its detail, and ``bound_ratio`` =
    ``unattended_s.max`` / ``lower_bound_s`` (null without a bound).

    ``sim`` is anything with ``scenario``, ``config`` (the head actually used) and
    ``dwell``; without a scenario (an embedded system whose points only its user's graph
    writes) there is no scene to bound: ``lower_bound_s`` is null."""
    if getattr(sim, "scenario", None) is None:
        detail = {"choice": "null: no scenario", "note": NOTE, "dwell_s": float(sim.dwell),
                  "phases": []}
        return {"lower_bound_s": None, "lower_bound": detail, "bound_ratio": None}
    out = scene_lower_bound(sim.scenario, dwell=sim.dwell, duration=report.duration_s,
                            config=sim.config)
    lb = out["lower_bound_s"]
    u = report.unattended_s["max"]
    out["bound_ratio"] = (u / lb) if lb else None
    return out
