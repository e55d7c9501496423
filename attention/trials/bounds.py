"""The lower bound of a scene's maximum unattended time, through the real camera.

:func:`scene_lower_bound` is the number ``neck simulate --json`` reports as
``lower_bound_s``; :func:`lower_bound_reporter` adds it to a summary. The theorem and its
proof are :mod:`attention.planning.bound`'s; this module feeds it what a scenario means:
which points exist when and which of them stand still (:func:`scene_phases`), where the
real head can see each (:func:`attention.sight.sight`: points no pose within the limits
holds are left out) and which poses' fovea holds them (:func:`phase_bound`, the head's own
fovea test with no margin). The bound is sound only if the regions' boxes contain the true
regions, hence the probe's margin. A scene that changes is split into phases between its
events, each bounded over the points that stay still in it (a bound for a subset of the
points is a bound for all); the maximum over the phases long enough to reach their steady
state is reported. docs/design.md ("The lower bound of a scene") has the reasoning.
"""

from __future__ import annotations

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
from ..policies.coverage import head_limits
from ..scene import no_scene_reporter
from ..sight import sight
from .cells import PoseCells
from .scenario import ScenarioPump

__all__ = ["NOTE", "Phase", "lower_bound_reporter", "phase_bound", "scene_lower_bound",
           "scene_phases"]


@dataclass(frozen=True)
class Phase:
    """One stretch of a scenario between events: [start_s, end_s) with these points (robot
    frame, at the start) and which of them stand still throughout (``still``)."""

    start_s: float
    end_s: float
    ids: tuple[str, ...]
    xyz: np.ndarray
    still: np.ndarray

    @property
    def static(self) -> bool:
        return bool(self.still.all())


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
    """The phases of ``scenario`` up to ``duration`` (default: the scenario's), one per
    distinct event time.

    Replays the scenario on a scratch graph with the real clients and the scenario's own
    pump (so exactly the points a run would hold, moving as they would); a point stands
    still in a phase when its position at the phase's end is the one at its start."""
    end = float(scenario.duration if duration is None else duration)
    graph = scenario.build_graph()
    sink = _Collect()
    clients = make_clients(graph, sink, points=scenario.client_points)
    pump = ScenarioPump(scenario, graph, 0.0)
    try:
        phases: list[Phase] = []
        times = sorted({ev.at for ev in scenario.events if ev.at < end} | {0.0})
        for t, t_next in zip(times, times[1:] + [end]):
            pump(t)
            ids, xyz = _resolve(graph, scenario.robot, sink.points)
            if t_next <= t:
                continue
            # Just before the next event: where the moving frames have taken the points.
            pump(t_next - 1e-6 * max(1.0, t_next - t))
            later_ids, later = _resolve(graph, scenario.robot, sink.points)
            if later_ids == ids:
                still = np.all(np.abs(later - xyz) <= 1e-9, axis=1)
            else:
                still = np.zeros(len(ids), dtype=bool)
            phases.append(Phase(t, t_next, ids, xyz, still))
        return phases
    finally:
        for c in clients:
            c.close(remove_points=False)


_CACHE: OrderedDict[tuple, dict[str, Any]] = OrderedDict()
#: Most points whose bound uses the cell model of the regions (boxes alone beyond).
CELL_POINTS = 120


def phase_bound(config: Any, xyz: np.ndarray, dwell: float) -> dict[str, Any]:
    """The bound of one point set (robot-frame ``xyz``) under head ``config`` and ``dwell``.

    Returns ``{"bound_s", "argument", "witness" (row indices), "cover_lb", "reachable",
    "exact", "points"}`` (``points``: how many the bound was computed over - fewer than
    ``reachable`` when the scene is too big and a spread subset was bounded instead);
    cached by the point set, the head and the dwell (one computation per static scene, not
    one per cycle)."""
    head = HeadModel.from_config(config)
    model = MoveTimeModel.from_config(config)
    xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
    key = (head, model, float(dwell), np.round(np.nan_to_num(xyz, nan=1e9), 9).tobytes())
    hit = _CACHE.get(key)
    if hit is not None:
        _CACHE.move_to_end(key)
        return dict(hit)
    seen = sight(head, xyz) if len(xyz) else None
    rows = np.flatnonzero(seen.reachable) if seen is not None else np.zeros(0, dtype=int)
    out: dict[str, Any] = {"bound_s": 0.0, "argument": "cycle", "witness": [], "cover_lb": 0,
                           "reachable": int(len(rows)), "exact": True, "points": int(len(rows))}
    if seen is not None and len(rows):
        # The regions of the true fovea (no margin) around the centring poses, within the
        # true limits: the largest regions any schedule can use.
        targets = np.column_stack([seen.centre_pan[rows], seen.centre_tilt[rows]])
        extents = probe_extents(head.covers(xyz[rows]), targets)
        held_sets = group_box = None
        if len(rows) <= CELL_POINTS:
            cells = PoseCells(head, xyz[rows], targets - extents, targets + extents)
            if np.isfinite(cells.margin).all():
                held_sets, group_box = cells.held_sets, cells.group_box
        lb = lower_bound(targets, extents, ProfileMetric.from_model(model), dwell,
                         limits=head_limits(head), held_sets=held_sets, group_box=group_box)
        if lb is not None:
            out.update(bound_s=float(lb.seconds), argument=lb.argument,
                       witness=[int(rows[i]) for i in lb.witness], cover_lb=int(lb.cover_lb),
                       exact=bool(lb.exact), points=int(lb.points))
    _CACHE[key] = dict(out)
    while len(_CACHE) > 64:
        _CACHE.popitem(last=False)
    return out


def scene_lower_bound(scenario: Any, *, dwell: float = 1.0, duration: float | None = None,
                      config: Any = None) -> dict[str, Any]:
    """``{"lower_bound_s": float | None, "lower_bound": {...}}`` for a scenario.

    ``lower_bound_s`` is the maximum of the phases' bounds, each over the points that stay
    still in it (null when no phase long enough has any); ``lower_bound`` has the choice
    made, the note on what the bound is about and each phase (start, end, points, still,
    reachable, bound, argument, witness ids, ``subset`` when a big phase was bounded by a
    spread subset of its points, ``short`` when shorter than its own bound)."""
    config = scenario.head_config() if config is None else config
    detail: dict[str, Any] = {"choice": "max over static phases", "note": NOTE,
                              "dwell_s": float(dwell), "phases": []}
    best: float | None = None
    for ph in scene_phases(scenario, duration):
        still = np.flatnonzero(ph.still)
        b = phase_bound(config, ph.xyz[still], dwell)
        short = (ph.end_s - ph.start_s) < b["bound_s"]
        entry = {
            "start_s": ph.start_s, "end_s": ph.end_s, "points": len(ph.ids),
            "still": int(len(still)), "reachable": b["reachable"], "bound_s": b["bound_s"],
            "argument": b["argument"], "cover_lb": b["cover_lb"],
            "witness": [ph.ids[still[i]] for i in b["witness"]], "short": short}
        if b["points"] < b["reachable"]:
            entry["subset"] = b["points"]
        detail["phases"].append(entry)
        if not short and len(still):
            best = b["bound_s"] if best is None else max(best, b["bound_s"])
    if best is None and any(not p.static for p in scene_phases(scenario, duration)):
        detail["choice"] = "null: every point moves"
    elif any(p["still"] < p["points"] for p in detail["phases"]):
        detail["choice"] = "max over phases, each over its points that stand still"
    return {"lower_bound_s": best, "lower_bound": detail}


def lower_bound_reporter(sim: Any, report: Any) -> dict[str, Any]:
    """A summary reporter: ``lower_bound_s``, its detail, and ``bound_ratio`` =
    ``unattended_in_reach_max_s`` / ``lower_bound_s`` (null without a bound).

    ``sim`` is anything with ``scenario``, ``config`` (the head actually used) and
    ``dwell``; without a scenario there is no scene to bound: ``lower_bound_s`` is null."""
    if getattr(sim, "scenario", None) is None:
        return no_scene_reporter(sim, report)
    out = scene_lower_bound(sim.scenario, dwell=sim.dwell, duration=report.duration_s,
                            config=sim.config)
    lb = out["lower_bound_s"]
    # Judged over the points in reach: one no pose holds is unattended all along.
    u = report.in_reach_max_s
    out["bound_ratio"] = (u / lb) if lb else None
    return out
