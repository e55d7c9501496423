"""ROS 2 messages built from the plain records: what a recording holds and the ROS 2 bridge
publishes, message for message.

Each builder takes the :class:`recording.types.Types` to build with, the record and the
stamp in nanoseconds (``stamp_ns``; the caller owns the clock-to-stamp rule) and returns a
message object ready for :meth:`~recording.types.Types.serialize`. Standard types where ROS
has one (``sensor_msgs/JointState``, ``tf2_msgs/TFMessage``, ``diagnostic_msgs/
DiagnosticArray``, ``visualization_msgs/MarkerArray``), ours (``neck_msgs``) for the attention
events, points, goals and the run's description. No builder keeps state.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from .colors import KIND_COLORS, unattended_colors
from .frames import frustum_lines
from .records import (
    EVENT_KINDS,
    RUN_PHASES,
    Event,
    Goal,
    HeadGeometry,
    Health,
    JointSample,
    PointsSample,
    RunInfo,
    Scene,
    Transform,
)
from .types import OWN_PACKAGE, Types

__all__ = ["time_msg", "header", "joint_state", "tf_message", "diagnostics",
           "attention_points", "attention_event", "head_goal", "run_info", "marker_array",
           "TYPES", "POINT_DIAMETER_M", "FRUSTUM_DEPTH_M"]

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
POINT_DIAMETER_M = 0.04
FRUSTUM_DEPTH_M = 1.0


def time_msg(ty: Types, ns: int) -> Any:
    """``builtin_interfaces/Time`` of ``ns`` nanoseconds (floor division, so negative times
    keep 0 <= nanosec < 1e9)."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return ty.make("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def header(ty: Types, stamp_ns: int, frame_id: str = "") -> Any:
    return ty.make("std_msgs/msg/Header", stamp=time_msg(ty, stamp_ns), frame_id=frame_id)


def joint_state(ty: Types, s: JointSample, stamp_ns: int) -> Any:
    return ty.make(TYPES["joint_state"], header=header(ty, stamp_ns), name=list(s.names),
                   position=s.position, velocity=s.velocity, effort=s.effort)


def _transform_stamped(ty: Types, tr: Transform, stamp_ns: int) -> Any:
    x, y, z = tr.translation
    qx, qy, qz, qw = tr.rotation
    return ty.make(
        "geometry_msgs/msg/TransformStamped", header=header(ty, stamp_ns, tr.parent),
        child_frame_id=tr.child,
        transform=ty.make("geometry_msgs/msg/Transform",
                          translation=ty.make("geometry_msgs/msg/Vector3", x=float(x),
                                              y=float(y), z=float(z)),
                          rotation=ty.make("geometry_msgs/msg/Quaternion", x=float(qx),
                                           y=float(qy), z=float(qz), w=float(qw))))


def tf_message(ty: Types, transforms: Sequence[Transform], stamp_ns: int) -> Any:
    return ty.make(TYPES["tf_message"],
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


def _point(ty: Types, xyz: Sequence[float] | np.ndarray) -> Any:
    return ty.make("geometry_msgs/msg/Point", x=float(xyz[0]), y=float(xyz[1]),
                   z=float(xyz[2]))


def attention_points(ty: Types, s: PointsSample, stamp_ns: int, frame: str) -> Any:
    return ty.make(TYPES["attention_points"], header=header(ty, stamp_ns, frame), t=float(s.t),
                   ids=list(s.ids), positions=[_point(ty, p) for p in s.xyz],
                   unattended=s.unattended, in_fovea=s.in_fovea, targets=list(s.targets))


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


# -- markers -----------------------------------------------------------------------------

def _color(ty: Types, rgba: Sequence[float]) -> Any:
    r, g, b, a = (float(c) for c in rgba)
    return ty.make("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a)


def _identity(ty: Types) -> Any:
    return ty.make("geometry_msgs/msg/Pose",
                   orientation=ty.make("geometry_msgs/msg/Quaternion", w=1.0))


def _marker(ty: Types, stamp_ns: int, frame: str, ns: str, mid: int, kind: str,
            **fields: Any) -> Any:
    scale = fields.pop("scale", (1.0, 1.0, 1.0))
    pose = fields.pop("pose", None)
    return ty.make(
        "visualization_msgs/msg/Marker", header=header(ty, stamp_ns, frame), ns=ns, id=mid,
        type=ty.constant("visualization_msgs/msg/Marker", kind),
        action=ty.constant("visualization_msgs/msg/Marker", "ADD"),
        pose=pose if pose is not None else _identity(ty),
        scale=ty.make("geometry_msgs/msg/Vector3", x=float(scale[0]), y=float(scale[1]),
                      z=float(scale[2])),
        **fields)


def tour_points(points: PointsSample, goal: Goal) -> np.ndarray:
    """(K, 3): the centre of the goal's targets, then of each planned fixation, for the
    points known to ``points``."""
    where = {pid: i for i, pid in enumerate(points.ids)}
    stops = []
    for group in (goal.targets, *(entry.split() for entry in goal.tour)):
        rows = [where[p] for p in group if p in where]
        if rows:
            stops.append(points.xyz[rows].mean(axis=0))
    return np.asarray(stops, dtype=float).reshape(-1, 3)


def marker_array(ty: Types, stamp_ns: int, geometry: HeadGeometry, *,
                 points: PointsSample | None = None, scene: Scene | None = None,
                 goal: Goal | None = None, scale_s: float = 10.0) -> Any:
    """Everything a viewer draws at one moment, self-contained (it starts with DELETEALL,
    so seeking anywhere shows the state of that moment): the points coloured by unattended
    time (``scale_s`` is red), the current targets, the tour from the targets through the
    planned fixations, the camera's field of view and fovea, and the scene's items."""
    frame = geometry.robot_frame
    markers = [ty.make("visualization_msgs/msg/Marker", header=header(ty, stamp_ns, frame),
                       action=ty.constant("visualization_msgs/msg/Marker", "DELETEALL"),
                       pose=_identity(ty))]
    d = POINT_DIAMETER_M
    if points is not None and len(points.ids):
        markers.append(_marker(
            ty, stamp_ns, frame, "points", 0, "SPHERE_LIST", scale=(d, d, d),
            points=[_point(ty, p) for p in points.xyz],
            colors=[_color(ty, c) for c in unattended_colors(points.unattended, scale_s)]))
        where = {pid: i for i, pid in enumerate(points.ids)}
        targets = [where[p] for p in points.targets if p in where]
        if targets:
            markers.append(_marker(
                ty, stamp_ns, frame, "targets", 0, "SPHERE_LIST", scale=(2 * d, 2 * d, 2 * d),
                points=[_point(ty, points.xyz[i]) for i in targets],
                color=_color(ty, KIND_COLORS["target"])))
        if goal is not None:
            stops = tour_points(points, goal)
            if len(stops) > 1:
                markers.append(_marker(
                    ty, stamp_ns, frame, "tour", 0, "LINE_STRIP", scale=(d / 4, 0, 0),
                    points=[_point(ty, p) for p in stops],
                    color=_color(ty, KIND_COLORS["tour"])))
    for mid, (share, key) in enumerate(((1.0, "frustum"), (geometry.fovea, "fovea"))):
        markers.append(_marker(
            ty, stamp_ns, geometry.optical_frame, key, mid, "LINE_LIST", scale=(0.005, 0, 0),
            points=[_point(ty, p) for p in frustum_lines(geometry, FRUSTUM_DEPTH_M, share)],
            color=_color(ty, KIND_COLORS[key]), frame_locked=True))
    if scene is not None:
        for mid, item in enumerate(scene.items):
            qx, qy, qz, qw = (float(q) for q in item.rotation)
            pose = ty.make("geometry_msgs/msg/Pose", position=_point(ty, item.xyz),
                           orientation=ty.make("geometry_msgs/msg/Quaternion", x=qx, y=qy,
                                               z=qz, w=qw))
            markers.append(_marker(ty, stamp_ns, item.frame, f"scene.{item.kind}", mid, "CUBE",
                                   scale=item.size, pose=pose,
                                   color=_color(ty, KIND_COLORS[item.kind]), text=item.name))
            label = ty.make("geometry_msgs/msg/Pose", position=_point(
                ty, np.add(item.xyz, (0.0, 0.0, item.size[2] / 2 + 0.08))),
                orientation=ty.make("geometry_msgs/msg/Quaternion", w=1.0))
            markers.append(_marker(ty, stamp_ns, item.frame, "labels", mid, "TEXT_VIEW_FACING",
                                   scale=(0, 0, 0.08), pose=label,
                                   color=_color(ty, (1, 1, 1, 1)), text=item.name))
    return ty.make(TYPES["marker_array"], markers=markers)
