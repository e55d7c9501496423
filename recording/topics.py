"""The recording's topics, and the encoder that turns records into their messages.

The topic table is the contract with viewers and with the ROS 2 bridge (docs/recording.md):
names, types, and which topics are latched (transient local: ``/tf_static`` and the run's
description, which a late subscriber still needs). The :class:`Encoder` keeps what a
message needs from earlier records (the latest scene and goal for the markers, whether the
head's static transforms went out) and the rule from the run's clock to stamps.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from . import messages as m
from .frames import head_transforms, static_head_transforms
from .markers import MARKER_ARRAY, marker_array, static_markers
from .records import (
    Event,
    Goal,
    HeadGeometry,
    Health,
    JointSample,
    PointsSample,
    RunInfo,
    Scene,
    Transforms,
)
from .types import Types

__all__ = ["Topic", "TOPICS", "Encoder", "Stamper"]


@dataclass(frozen=True)
class Topic:
    name: str
    type: str
    latched: bool = False


TOPICS = {
    "joint_states": Topic("/joint_states", m.TYPES["joint_state"]),
    "tf": Topic("/tf", m.TYPES["tf_message"]),
    "tf_static": Topic("/tf_static", m.TYPES["tf_message"], latched=True),
    "diagnostics": Topic("/diagnostics", m.TYPES["diagnostics"]),
    "markers": Topic("/attention/markers", MARKER_ARRAY),
    "points": Topic("/attention/points", m.TYPES["attention_points"]),
    "events": Topic("/attention/events", m.TYPES["attention_event"]),
    "goals": Topic("/attention/goals", m.TYPES["head_goal"]),
    "run_info": Topic("/neck/run_info", m.TYPES["run_info"], latched=True),
}


class Stamper:
    """Run clock -> stamp: ``round((t + offset_s) * 1e9)`` ns. A simulated run keeps offset
    0 (stamped with simulated time); a real one maps its monotonic clock onto wall time."""

    def __init__(self, offset_s: float = 0.0):
        self.offset_s = float(offset_s)

    def __call__(self, t: float) -> int:
        return round((t + self.offset_s) * 1e9)


class Encoder:
    """Records -> ``(Topic, stamp_ns, message)``; see the module docstring. Markers go out
    at most every ``marker_period_s`` of the run's clock (and when the scene changes): a
    picture for the eye, where ``/attention/points`` has every sample."""

    def __init__(self, ty: Types, geometry: HeadGeometry | None = None, *,
                 stamper: Stamper | None = None, marker_scale_s: float = 10.0,
                 marker_period_s: float = 0.1):
        self.ty = ty
        self.geometry = geometry
        self.stamp = stamper or Stamper()
        self.marker_scale_s = float(marker_scale_s)
        self.marker_period_s = float(marker_period_s)
        self._goal: Goal | None = None
        self._points: PointsSample | None = None
        self._static_sent = False
        self._static_markers = (static_markers(ty, geometry, None) if geometry is not None
                                else [])
        self._next_markers = -float("inf")

    def encode(self, record: Any) -> list[tuple[Topic, int, Any]]:
        ty, g = self.ty, self.geometry
        ns = self.stamp(record.t)
        out: list[tuple[Topic, int, Any]] = []
        if g is not None and not self._static_sent:
            self._static_sent = True
            out.append((TOPICS["tf_static"], ns,
                        m.tf_message(ty, static_head_transforms(g), ns)))
        if isinstance(record, JointSample):
            out.append((TOPICS["joint_states"], ns, m.joint_state(ty, record, ns)))
            if g is not None and {"pan", "tilt"} <= set(record.names):
                pan = record.position[record.names.index("pan")]
                tilt = record.position[record.names.index("tilt")]
                out.append((TOPICS["tf"], ns,
                            m.tf_message(ty, head_transforms(g, pan, tilt), ns)))
        elif isinstance(record, PointsSample):
            self._points = record
            frame = g.robot_frame if g is not None else "robot"
            out.append((TOPICS["points"], ns, m.attention_points(ty, record, ns, frame)))
            if record.t >= self._next_markers:
                self._next_markers = record.t + self.marker_period_s
                out += self._markers(ns)
        elif isinstance(record, Event):
            out.append((TOPICS["events"], ns, m.attention_event(ty, record, ns)))
        elif isinstance(record, Goal):
            self._goal = record
            out.append((TOPICS["goals"], ns,
                        m.head_goal(ty, record, ns, self.stamp(record.arrival_t))))
        elif isinstance(record, Scene):
            if g is not None:
                self._static_markers = static_markers(ty, g, record)
            out += self._markers(ns)
        elif isinstance(record, Transforms):
            topic = TOPICS["tf_static" if record.static else "tf"]
            out.append((topic, ns, m.tf_message(ty, record.transforms, ns)))
        elif isinstance(record, Health):
            out.append((TOPICS["diagnostics"], ns, m.diagnostics(ty, record, ns)))
        elif isinstance(record, RunInfo):
            out.append((TOPICS["run_info"], ns, m.run_info(ty, record, ns)))
        else:
            raise TypeError(f"not a recording record: {type(record).__name__}")
        return out

    def _markers(self, ns: int) -> list[tuple[Topic, int, Any]]:
        if self.geometry is None:
            return []
        return [(TOPICS["markers"], ns, marker_array(
            self.ty, ns, self.geometry, points=self._points, goal=self._goal,
            static=self._static_markers, scale_s=self.marker_scale_s))]
