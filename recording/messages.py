"""ROS 2 messages built from the plain records: what a recording holds and the ROS 2 bridge
publishes, message for message.

Each builder takes the :class:`recording.types.Types` to build with, the record and the
stamp in nanoseconds (``stamp_ns``; the caller owns the clock-to-stamp rule) and returns a
message object ready for :meth:`~recording.types.Types.serialize`. Standard types where ROS
has one (``sensor_msgs/JointState``, ``tf2_msgs/TFMessage``, ``diagnostic_msgs/
DiagnosticArray``, ``visualization_msgs/MarkerArray``), ours (``neck_msgs``) for the attention
events, points, goals and the run's description (the markers: :mod:`recording.markers`).
No builder keeps state.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from .records import (
    EVENT_KINDS,
    RUN_PHASES,
    Event,
    Goal,
    Health,
    JointSample,
    PointsSample,
    RunInfo,
    Transform,
)
from .types import OWN_PACKAGE, Types

__all__ = ["time_msg", "header", "joint_state", "tf_message", "diagnostics",
           "attention_points", "attention_event", "head_goal", "run_info",
           "point", "TYPES"]

# Message type of each builder's output (the recording's topic table uses them).
TYPES = {
    "joint_state": "sensor_msgs/msg/JointState",
    "tf_message": "tf2_msgs/msg/TFMessage",
    "diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
    "attention_points": f"{OWN_PACKAGE}/msg/AttentionPoints",
    "attention_event": f"{OWN_PACKAGE}/msg/AttentionEvent",
    "head_goal": f"{OWN_PACKAGE}/msg/HeadGoal",
    "run_info": f"{OWN_PACKAGE}/msg/RunInfo",
    "marker_array": "visualization_msgs/msg/MarkerArray",
}


def time_msg(ty: Types, ns: int) -> Any:
    """``builtin_interfaces/Time`` of ``ns`` nanoseconds (floor division, so negative times
    keep 0 <= nanosec < 1e9)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return ty.cls("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


# The messages built at every sample use their classes directly (every field given; these
# types are the same in every distribution): the recorder's cost is mostly theirs.

def header(ty: Types, stamp_ns: int, frame_id: str = "") -> Any:
    return ty.cls("std_msgs/msg/Header")(stamp=time_msg(ty, stamp_ns), frame_id=frame_id)


def joint_state(ty: Types, s: JointSample, stamp_ns: int) -> Any:
    return ty.cls(TYPES["joint_state"])(
        header=header(ty, stamp_ns), name=list(s.names),
        position=np.asarray(s.position, dtype=float),
        velocity=np.asarray(s.velocity, dtype=float), effort=np.asarray(s.effort, dtype=float))


def _transform_stamped(ty: Types, tr: Transform, stamp_ns: int) -> Any:
    x, y, z = tr.translation
    qx, qy, qz, qw = tr.rotation
    return ty.cls("geometry_msgs/msg/TransformStamped")(
        header=header(ty, stamp_ns, tr.parent), child_frame_id=tr.child,
        transform=ty.cls("geometry_msgs/msg/Transform")(
            translation=ty.cls("geometry_msgs/msg/Vector3")(x=float(x), y=float(y),
                                                           z=float(z)),
            rotation=ty.cls("geometry_msgs/msg/Quaternion")(x=float(qx), y=float(qy),
                                                           z=float(qz), w=float(qw))))


def tf_message(ty: Types, transforms: Sequence[Transform], stamp_ns: int) -> Any:
    return ty.cls(TYPES["tf_message"])(
        transforms=[_transform_stamped(ty, tr, stamp_ns) for tr in transforms])


def diagnostics(ty: Types, health: Health, stamp_ns: int) -> Any:
    """One status per joint, named ``neck/<joint>``: OK, WARN when outside its limits,
    ERROR when it reports a hardware alert; the values in SI units as text."""
    status = []
    for j in health.joints:
        level, message = 0, "ok"
        if j.outside:
            level, message = 1, "outside its limits"
        if j.hardware_error:
            level, message = 2, "hardware alert: " + (", ".join(j.alerts) or
                                                      f"0x{j.hardware_error:02x}")
        values = {"position_rad": j.position, "goal_rad": j.goal, "velocity_rad_s": j.velocity,
                  "load": j.load, "temperature_c": j.temperature, "voltage_v": j.voltage,
                  "torque": j.torque, "moving": j.moving, "min_rad": j.limits[0],
                  "max_rad": j.limits[1], "hardware_error": j.hardware_error,
                  "alerts": ",".join(j.alerts)}
        status.append(ty.make(
            "diagnostic_msgs/msg/DiagnosticStatus", level=level, name=f"neck/{j.name}",
            message=message, hardware_id=j.name,
            values=[ty.make("diagnostic_msgs/msg/KeyValue", key=k, value=_text(v))
                    for k, v in values.items()]))
    return ty.make(TYPES["diagnostics"], header=header(ty, stamp_ns), status=status)


def _text(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return repr(float(v)) if isinstance(v, float) else str(v)


def point(ty: Types, xyz: Sequence[float] | np.ndarray) -> Any:
    return ty.cls("geometry_msgs/msg/Point")(x=float(xyz[0]), y=float(xyz[1]),
                                             z=float(xyz[2]))


def attention_points(ty: Types, s: PointsSample, stamp_ns: int, frame: str) -> Any:
    return ty.cls(TYPES["attention_points"])(
        header=header(ty, stamp_ns, frame), t=float(s.t), ids=list(s.ids),
        positions=np.ravel(np.asarray(s.xyz, dtype=float)),
        unattended=np.asarray(s.unattended, dtype=float),
        in_fovea=np.asarray(s.in_fovea, dtype=bool), targets=list(s.targets))


def attention_event(ty: Types, ev: Event, stamp_ns: int) -> Any:
    return ty.make(TYPES["attention_event"], header=header(ty, stamp_ns), t=float(ev.t),
                   kind=EVENT_KINDS.index(ev.kind), ids=list(ev.ids), detail=ev.detail,
                   values=ev.values,
                   info=json.dumps(dict(ev.info), default=str) if ev.info else "")


def head_goal(ty: Types, g: Goal, stamp_ns: int, arrival_ns: int) -> Any:
    return ty.make(TYPES["head_goal"], header=header(ty, stamp_ns), t=float(g.t),
                   targets=list(g.targets), pan=float(g.pan), tilt=float(g.tilt),
                   arrival=time_msg(ty, arrival_ns), arrival_t=float(g.arrival_t),
                   tour=list(g.tour))


def run_info(ty: Types, info: RunInfo, stamp_ns: int) -> Any:
    return ty.make(TYPES["run_info"], header=header(ty, stamp_ns), t=float(info.t),
                   phase=RUN_PHASES.index(info.phase),
                   data=json.dumps(dict(info.data), default=str))
