"""Messages of a recording back into the records they were made from.

The inverse of :mod:`recording.messages` as far as a recording needs it: every topic of
:data:`recording.topics.TOPICS` decodes to its record type, in file order. Times: our own
messages carry the run's clock exactly (``t``); the standard ones only their stamp, so
their ``t`` is the stamp less the run's ``stamp_offset_s`` (from the start ``RunInfo``),
exact to a nanosecond. The scene comes back from the markers' ``scene.KIND`` namespaces,
one :class:`Scene` record each time it changes.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .reader import Message, Messages
from .records import (
    EVENT_KINDS,
    RUN_PHASES,
    Event,
    Goal,
    Health,
    JointHealth,
    JointSample,
    PointsSample,
    RunInfo,
    Scene,
    SceneItem,
    Transform,
    Transforms,
)
from .topics import TOPICS

__all__ = ["Recording", "decode_messages"]


@dataclass
class Recording:
    """The records of a file in order; ``start``/``end`` its run descriptions (``end`` is
    missing when the run did not finish or the file was cut short)."""

    info: Messages
    records: list[Any] = field(default_factory=list)
    start: RunInfo | None = None
    end: RunInfo | None = None

    def of(self, kind: type) -> list[Any]:
        return [r for r in self.records if isinstance(r, kind)]


def decode_messages(messages: Iterable[Message], info: Messages) -> Recording:
    """The records of ``messages`` in their order; those before the START (a file read as
    a stream has ``/tf_static`` first) are decoded once START gave the stamps' offset."""
    out = Recording(info)
    state = _State()
    early: list[Message] = []
    for m in messages:
        if out.start is None and m.topic != TOPICS["run_info"].name:
            early.append(m)
            continue
        _decode(m, out, state)
        if early and out.start is not None:
            for e in early:
                _decode(e, out, state)
            early = []
    for e in early:     # no START in the file: stamps taken as they are
        _decode(e, out, state)
    return out


@dataclass
class _State:
    offset: float = 0.0              # the START's stamp_offset_s
    scene: Scene | None = None       # the last scene (markers repeat it)


def _decode(m: Message, out: Recording, state: _State) -> None:
    t = m.stamp_ns / 1e9 - state.offset
    if m.topic == TOPICS["run_info"].name:
        rec: Any = RunInfo(m.msg.t, RUN_PHASES[m.msg.phase], json.loads(m.msg.data))
        if rec.phase == "start":
            out.start = rec
            state.offset = float(rec.data.get("stamp_offset_s", 0.0))
        else:
            out.end = rec
    elif m.topic == TOPICS["joint_states"].name:
        rec = JointSample(t, tuple(m.msg.name), tuple(m.msg.position.tolist()),
                          tuple(m.msg.velocity.tolist()), tuple(m.msg.effort.tolist()))
    elif m.topic == TOPICS["points"].name:
        rec = _points(m.msg)
    elif m.topic == TOPICS["events"].name:
        e = m.msg
        rec = Event(e.t, EVENT_KINDS[e.kind], tuple(e.ids), e.detail,
                    tuple(e.values.tolist()), json.loads(e.info) if e.info else {})
    elif m.topic == TOPICS["goals"].name:
        g = m.msg
        rec = Goal(g.t, tuple(g.targets), g.pan, g.tilt, g.arrival_t, tuple(g.tour))
    elif m.topic in (TOPICS["tf"].name, TOPICS["tf_static"].name):
        rec = Transforms(t, tuple(_transform(x) for x in m.msg.transforms),
                         static=m.topic == TOPICS["tf_static"].name)
    elif m.topic == TOPICS["diagnostics"].name:
        rec = Health(t, tuple(_health(s) for s in m.msg.status))
    elif m.topic == TOPICS["markers"].name:
        new = Scene(t, _scene_items(m.msg))
        if state.scene is not None and new.items == state.scene.items:
            return
        rec = state.scene = new
    else:
        return
    out.records.append(rec)


def _points(p: Any) -> PointsSample:
    xyz = np.asarray(p.positions, dtype=float).reshape(-1, 3)
    return PointsSample(p.t, tuple(p.ids), xyz, np.asarray(p.unattended, dtype=float),
                        np.asarray(p.in_fovea, dtype=bool), tuple(p.targets))


def _transform(x: Any) -> Transform:
    tr, q = x.transform.translation, x.transform.rotation
    return Transform(x.header.frame_id, x.child_frame_id, (tr.x, tr.y, tr.z),
                     (q.x, q.y, q.z, q.w))


def _health(s: Any) -> JointHealth:
    v = {kv.key: kv.value for kv in s.values}

    def num(key: str) -> float:
        return float(v.get(key, "nan"))

    return JointHealth(s.hardware_id, num("position_rad"), num("goal_rad"),
                       num("velocity_rad_s"), num("load"), num("temperature_c"),
                       num("voltage_v"), v.get("torque") == "true", v.get("moving") == "true",
                       (num("min_rad"), num("max_rad")), int(v.get("hardware_error", "0")),
                       tuple(a for a in v.get("alerts", "").split(",") if a))


def _scene_items(array: Any) -> tuple[SceneItem, ...]:
    items = []
    for mk in array.markers:
        if not mk.ns.startswith("scene."):
            continue
        p, s, q = mk.pose.position, mk.scale, mk.pose.orientation
        items.append(SceneItem(mk.ns[len("scene."):], mk.text, (p.x, p.y, p.z),
                               (s.x, s.y, s.z), mk.header.frame_id, (q.x, q.y, q.z, q.w)))
    return tuple(items)
