"""A run's summary from its recording alone: the metrics computed again from what it saw.

:func:`replay` feeds the recorded samples and events, in file order, to a fresh
:class:`attention.metrics.Metrics` built from the recorded head configuration - the same
calls, with the same floats, that the run's own metrics got - so the numbers are the run's,
recomputed, not copied; the ``ignored`` want_see targets likewise from the IGNORED and
SERVED events (each node's first reason, less those that ever gave points). What no
sample holds (cycles, wall time, the scene's lower bound, ``neck run``'s fault counters)
comes from the END run description. A recording cut short
(a killed run) replays up to its last whole chunk, with ``complete`` false and the end at
its last sample.

A recording without attention points (``neck monitor``) has no attention summary; its
replay is the joints' (:func:`joint_summary`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from .decode import Recording
from .records import Event, Health, JointSample, PointsSample

__all__ = ["Replay", "replay", "joint_summary", "ReplayError"]


class ReplayError(ValueError):
    """The recording lacks what a summary needs (no START description, say)."""


@dataclass
class Replay:
    summary: dict[str, Any]
    complete: bool                       # the run ended and the file is whole
    report: Any = None                   # attention.metrics.Report (figures draw it)
    notes: list[str] = field(default_factory=list)
    t0: float | None = None              # the metrics' start on the run's clock


def replay(rec: Recording, *, record_timeline: bool = False) -> Replay:
    if rec.start is None:
        raise ReplayError(f"{rec.info.path} has no {'/neck/run_info'} START message: it was "
                          "not written by a neck command, or it was cut before the first chunk")
    start = rec.start.data
    notes = []
    if rec.info.truncated:
        notes.append(f"the file ends early (after byte {rec.info.truncated_at}): replayed "
                     "up to its last whole chunk")
    end = rec.end.data if rec.end is not None else None
    if end is not None and end.get("recording", {}).get("dropped"):
        notes.append(f"the recorder dropped records: {end['recording']['dropped']}")
    if start.get("command") == "monitor" or "scenario" not in start:
        return Replay(joint_summary(rec), end is not None and not rec.info.truncated,
                      notes=notes)
    return _attention(rec, start, end, notes, record_timeline)


def _attention(rec: Recording, start: Mapping[str, Any], end: Mapping[str, Any] | None,
               notes: list[str],
               record_timeline: bool) -> Replay:
    from attention.kinematics import HeadModel
    from attention.metrics import Metrics
    from attention.summary import RunResult
    from neck_driver.config import HeadConfig

    head = HeadModel.from_config(HeadConfig.from_dict(start["head"]))
    metrics = Metrics(head, settle_velocity=start["settle_velocity"],
                      record_timeline=record_timeline)
    # The metrics' interval starts at END's t0; a run cut short starts at its first record.
    first = next((r.t for r in rec.records if isinstance(r, (JointSample, PointsSample))),
                 0.0)
    t0 = float(end["t0"]) if end is not None and end.get("t0") is not None else first
    metrics.start(t0)
    joints: JointSample | None = None
    last_t = t0
    ignored: dict[str, dict[str, str]] = {}     # node -> first entry
    served: set[str] = set()
    for r in rec.records:
        if isinstance(r, JointSample):
            joints = r
        elif isinstance(r, PointsSample):
            if joints is None:
                raise ReplayError("a points sample with no joint state before it")
            pan, tilt = (joints.position[joints.names.index(n)] for n in ("pan", "tilt"))
            vpan, vtilt = (joints.velocity[joints.names.index(n)] for n in ("pan", "tilt"))
            metrics.sample(r.t, pan, tilt, vpan, vtilt, r.ids, r.xyz)
            last_t = r.t
        elif isinstance(r, Event) and r.kind == "ignored":
            ignored.setdefault(r.ids[0], {"node": r.ids[0],
                                          "type": str(r.info.get("type", "")),
                                          "reason": r.detail})
        elif isinstance(r, Event) and r.kind == "served":
            served.add(r.ids[0])
        elif isinstance(r, Event):
            _event(metrics, r)
    complete = end is not None and not rec.info.truncated
    if end is not None:
        t_end, ever = float(end["t"]), end.get("points_ever_unreachable", [])
    else:
        t_end, ever = last_t, []
        notes.append("the run did not end in this file: its summary is up to the last "
                     "sample, and what only the end records (cycles, wall time) is missing")
    report = metrics.report(t_end, points_ever_unreachable=ever)
    end = end or {}
    result = RunResult(
        start["scenario"], start["policy"], end.get("duration_s", t_end - t0), report,
        end.get("wall_s", math.nan), end.get("cycles", 0), start["seed"], start["tick_s"],
        start["dwell_s"], start["moving"], dict(end.get("extra", {})),
        [e for node, e in sorted(ignored.items()) if node not in served])
    return Replay(result.summary(), complete, report, notes, t0)


def _event(metrics: Any, e: Event) -> None:
    if e.kind == "added":
        metrics.add_points(e.ids, e.t)
    elif e.kind == "removed":
        metrics.remove_points(e.ids, e.t)
    elif e.kind == "attend":
        metrics.attend(e.ids, e.t)
    elif e.kind == "unreachable":
        metrics.unreachable(e.ids[0], e.detail, e.t)
    elif e.kind == "reachable":
        metrics.reachable(e.ids[0], e.t)
    elif e.kind == "watchdog":
        metrics.watchdog(e.t)
    elif e.kind == "dwell":
        metrics.dwell(e.ids, e.t)
    elif e.kind == "dwell_end":
        metrics.dwell_end(e.t)


def joint_summary(rec: Recording) -> dict[str, Any]:
    """Per joint: samples, the range of positions seen, the peak speed, and the reads
    that found it outside its limits (from ``/diagnostics``)."""
    samples = rec.of(JointSample)
    health = rec.of(Health)
    out: dict[str, Any] = {"command": (rec.start.data.get("command") if rec.start else None),
                           "samples": len(samples),
                           "duration_s": (samples[-1].t - samples[0].t) if samples else 0.0,
                           "joints": {}}
    names = samples[0].names if samples else ()
    for i, name in enumerate(names):
        pos = [s.position[i] for s in samples]
        vel = [abs(s.velocity[i]) for s in samples]
        outside = sum(1 for h in health for j in h.joints if j.name == name and j.outside)
        alerts = sorted({a for h in health for j in h.joints if j.name == name
                         for a in j.alerts})
        out["joints"][name] = {"min_rad": min(pos), "max_rad": max(pos),
                               "max_speed_rad_s": max(vel), "outside_limits": outside,
                               "alerts": alerts}
    return out
