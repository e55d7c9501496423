"""The ``visualization_msgs/MarkerArray`` a viewer draws the attention with.

One array is the whole picture of one moment (it starts with DELETEALL, so a viewer that
seeks anywhere shows that moment): the points coloured by unattended time, the current
targets, the tour through the planned fixations, and the parts that change rarely - the
camera's field of view and fovea, the scene's items. Those are built once
(:func:`static_markers`) and stamped 0, "the latest transform" to RViz and Foxglove, so
the frustum follows the head and the cost of an array is the points'.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .colors import KIND_COLORS, unattended_colors
from .frames import frustum_lines
from .messages import TYPES, header, point
from .records import Goal, HeadGeometry, PointsSample, Scene
from .types import Types

__all__ = ["marker_array", "static_markers", "tour_points", "POINT_DIAMETER_M",
           "FRUSTUM_DEPTH_M", "MARKER_ARRAY"]

MARKER_ARRAY = TYPES["marker_array"]
POINT_DIAMETER_M = 0.04
FRUSTUM_DEPTH_M = 1.0
_MARKER = "visualization_msgs/msg/Marker"


def _color(ty: Types, rgba: Any) -> Any:
    r, g, b, a = (float(c) for c in rgba)
    return ty.cls("std_msgs/msg/ColorRGBA")(r=r, g=g, b=b, a=a)


def _pose(ty: Types, xyz: Any = (0.0, 0.0, 0.0), q: Any = (0.0, 0.0, 0.0, 1.0)) -> Any:
    qx, qy, qz, qw = (float(v) for v in q)
    return ty.make("geometry_msgs/msg/Pose", position=point(ty, xyz),
                   orientation=ty.cls("geometry_msgs/msg/Quaternion")(x=qx, y=qy, z=qz, w=qw))


def _marker(ty: Types, stamp_ns: int, frame: str, ns: str, mid: int, kind: str,
            scale: Any = (1.0, 1.0, 1.0), pose: Any = None, **fields: Any) -> Any:
    return ty.make(
        _MARKER, header=header(ty, stamp_ns, frame), ns=ns, id=mid,
        type=ty.constant(_MARKER, kind), action=ty.constant(_MARKER, "ADD"),
        pose=pose if pose is not None else _pose(ty),
        scale=ty.cls("geometry_msgs/msg/Vector3")(x=float(scale[0]), y=float(scale[1]),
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


def static_markers(ty: Types, geometry: HeadGeometry, scene: Scene | None) -> list[Any]:
    """The field of view and fovea (in the optical frame) and the scene's items with their
    labels, stamped 0."""
    out = []
    for mid, (share, key) in enumerate(((1.0, "frustum"), (geometry.fovea, "fovea"))):
        out.append(_marker(
            ty, 0, geometry.optical_frame, key, mid, "LINE_LIST", scale=(0.005, 0, 0),
            points=[point(ty, p) for p in frustum_lines(geometry, FRUSTUM_DEPTH_M, share)],
            color=_color(ty, KIND_COLORS[key]), frame_locked=True))
    for mid, item in enumerate(scene.items if scene is not None else ()):
        out.append(_marker(ty, 0, item.frame, f"scene.{item.kind}", mid, "CUBE",
                           scale=item.size, pose=_pose(ty, item.xyz, item.rotation),
                           color=_color(ty, KIND_COLORS[item.kind]), text=item.name))
        above = np.add(item.xyz, (0.0, 0.0, item.size[2] / 2 + 0.08))
        out.append(_marker(ty, 0, item.frame, "labels", mid, "TEXT_VIEW_FACING",
                           scale=(0, 0, 0.08), pose=_pose(ty, above),
                           color=_color(ty, (1, 1, 1, 1)), text=item.name))
    return out


def marker_array(ty: Types, stamp_ns: int, geometry: HeadGeometry, *,
                 points: PointsSample | None = None, goal: Goal | None = None,
                 static: list[Any] | None = None, scale_s: float = 10.0) -> Any:
    """The picture at ``stamp_ns``: the points (``scale_s`` of unattended time is red), the
    targets, the tour, and ``static`` (:func:`static_markers`; built here when not given)."""
    frame = geometry.robot_frame
    markers = [ty.make(_MARKER, header=header(ty, stamp_ns, frame),
                       action=ty.constant(_MARKER, "DELETEALL"), pose=_pose(ty))]
    d = POINT_DIAMETER_M
    if points is not None and len(points.ids):
        markers.append(_marker(
            ty, stamp_ns, frame, "points", 0, "SPHERE_LIST", scale=(d, d, d),
            points=[point(ty, p) for p in points.xyz],
            colors=[_color(ty, c) for c in unattended_colors(points.unattended, scale_s)]))
        where = {pid: i for i, pid in enumerate(points.ids)}
        targets = [where[p] for p in points.targets if p in where]
        if targets:
            markers.append(_marker(
                ty, stamp_ns, frame, "targets", 0, "SPHERE_LIST", scale=(2 * d, 2 * d, 2 * d),
                points=[point(ty, points.xyz[i]) for i in targets],
                color=_color(ty, KIND_COLORS["target"])))
        if goal is not None:
            stops = tour_points(points, goal)
            if len(stops) > 1:
                markers.append(_marker(
                    ty, stamp_ns, frame, "tour", 0, "LINE_STRIP", scale=(d / 4, 0, 0),
                    points=[point(ty, p) for p in stops],
                    color=_color(ty, KIND_COLORS["tour"])))
    markers += static if static is not None else static_markers(ty, geometry, None)
    return ty.make(MARKER_ARRAY, markers=markers)
