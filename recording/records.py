"""The plain data a recording is made of: what a run hands the recorder and a viewer.

These records are the recorder's only input from the rest of the stack (the head, the
attention server, the scene), so the message layer depends on nothing of ours. Every time
``t`` is the run's own clock in seconds (simulated time in a simulation); the encoder turns
it into message stamps. Arrays are numpy arrays the producer no longer changes: hand over
copies, never a buffer the loop keeps writing.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["JointSample", "JointHealth", "Health", "PointsSample", "Event", "Goal", "Transform",
           "Transforms", "SceneItem", "Scene", "RunInfo", "HeadGeometry", "EVENT_KINDS",
           "RUN_PHASES", "SCENE_KINDS", "Record"]

EVENT_KINDS = ("added", "removed", "attend", "unreachable", "fixation", "watchdog", "fault",
               "reachable", "dwell", "dwell_end", "ignored", "served")
RUN_PHASES = ("start", "end")
SCENE_KINDS = ("table", "person", "object", "other")

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class JointSample:
    """One read of the joints: positions (rad), velocities (rad/s), efforts (the servos'
    load, a signed fraction of full scale), in ``names`` order."""

    t: float
    names: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...] = ()


@dataclass(frozen=True)
class JointHealth:
    """What ``neck monitor`` shows of one joint beyond its state: goal, servo health and
    limits. ``outside`` is true when the present position lies outside ``limits``."""

    name: str
    position: float
    goal: float
    velocity: float
    load: float
    temperature: float
    voltage: float
    torque: bool
    moving: bool
    limits: tuple[float, float]
    hardware_error: int = 0
    alerts: tuple[str, ...] = ()

    @property
    def outside(self) -> bool:
        lo, hi = self.limits
        return not lo <= self.position <= hi


@dataclass(frozen=True)
class Health:
    """Every joint's :class:`JointHealth` at one read."""

    t: float
    joints: tuple[JointHealth, ...]


@dataclass(frozen=True)
class PointsSample:
    """The attention points at one state read, in the robot frame: ``xyz`` (N, 3) m,
    ``unattended`` (N,) s since each last left the fovea (0 in it), ``in_fovea`` (N,)."""

    t: float
    ids: tuple[str, ...]
    xyz: np.ndarray
    unattended: np.ndarray
    in_fovea: np.ndarray
    targets: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.ids)
        if (np.shape(self.xyz) != (n, 3) or np.shape(self.unattended) != (n,)
                or np.shape(self.in_fovea) != (n,)):
            raise ValueError(f"PointsSample: {n} ids need xyz (n, 3), unattended (n,) and "
                             f"in_fovea (n,); got {np.shape(self.xyz)}, "
                             f"{np.shape(self.unattended)}, {np.shape(self.in_fovea)}")


@dataclass(frozen=True)
class Event:
    """An attention server event; ``kind`` is one of :data:`EVENT_KINDS`. ``detail``: how
    (attend), why (unreachable, ignored), the fault's kind (fault) or the policy's note
    (fixation); ``values``: the goal (pan, tilt) of a fixation or watchdog; ``info``: a
    fault's details, an ignored node's ``type`` (JSON-able)."""

    t: float
    kind: str
    ids: tuple[str, ...] = ()
    detail: str = ""
    values: tuple[float, ...] = ()
    info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"Event.kind must be one of {', '.join(EVENT_KINDS)}, "
                             f"got {self.kind!r}")


@dataclass(frozen=True)
class Goal:
    """A commanded move: its goal (rad), the targets it is for, the predicted arrival on
    the run's clock, and the policy's planned next fixations if any (``tour``: one entry
    per fixation, its point ids separated by spaces)."""

    t: float
    targets: tuple[str, ...]
    pan: float
    tilt: float
    arrival_t: float
    tour: tuple[str, ...] = ()


@dataclass(frozen=True)
class Transform:
    """The pose of ``child`` in ``parent``: translation (m), rotation quaternion (x, y, z,
    w)."""

    parent: str
    child: str
    translation: Vec3 = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)


@dataclass(frozen=True)
class Transforms:
    """Transforms at ``t``: on ``/tf_static`` when ``static`` (they never change), else
    ``/tf``."""

    t: float
    transforms: tuple[Transform, ...]
    static: bool = False


@dataclass(frozen=True)
class SceneItem:
    """A thing in the scene, drawn as a box: a table, a person or an object (``kind``, one
    of :data:`SCENE_KINDS`), centred at ``xyz`` in ``frame``, turned by ``rotation``
    (quaternion x, y, z, w), with ``size`` (m)."""

    kind: str
    name: str
    xyz: Vec3
    size: Vec3
    frame: str = "robot"
    rotation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if self.kind not in SCENE_KINDS:
            raise ValueError(f"SceneItem.kind must be one of {', '.join(SCENE_KINDS)}, "
                             f"got {self.kind!r}")


@dataclass(frozen=True)
class Scene:
    """Everything in the scene at ``t`` (a whole new set replaces the previous one)."""

    t: float
    items: tuple[SceneItem, ...]


@dataclass(frozen=True)
class RunInfo:
    """What the run is (``phase`` "start") or how it ended ("end"): a JSON-able mapping
    whose keys docs/recording.md lists."""

    t: float
    phase: str
    data: Mapping[str, Any]

    def __post_init__(self) -> None:
        if self.phase not in RUN_PHASES:
            raise ValueError(f"RunInfo.phase must be one of {', '.join(RUN_PHASES)}, "
                             f"got {self.phase!r}")


@dataclass(frozen=True)
class HeadGeometry:
    """The head's frames and camera (DESIGN.md conventions): the pan axis in the robot
    frame, the tilt axis from the pan axis (pan-turned frame), the camera from the tilt axis
    (pan-and-tilt-turned frame), in metres; the field of view (rad) and the fovea's share
    of the image. Frame names are the tf names."""

    pan_axis: Vec3 = (0.0, 0.0, 0.0)
    tilt_offset: Vec3 = (0.0, 0.0, 0.0)
    camera_offset: Vec3 = (0.0, 0.0, 0.0)
    hfov: float = math.radians(58.0)
    vfov: float = math.radians(45.0)
    fovea: float = 0.5
    robot_frame: str = "robot"
    pan_frame: str = "head_pan"
    tilt_frame: str = "head_tilt"
    camera_frame: str = "camera"
    optical_frame: str = "camera_optical"


Record = (JointSample | Health | PointsSample | Event | Goal | Transforms | Scene
          | RunInfo)
