"""The names the head's joints and frames go by on a ROS 2 graph: the ``[names]`` table
of the head file (:class:`Names`), each checked as a ROS name.

The defaults are the kg graph's frame names (the robot node is ``robot``), so the head's
tf tree and a scenario's transforms join into one tree.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, fields

from .errors import ConfigError

__all__ = ["Names"]

_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*")


@dataclass(frozen=True)
class Names:
    """What the joints and frames are called on a ROS 2 graph (joint_states, tf)."""

    pan_joint: str = "pan"
    tilt_joint: str = "tilt"
    robot_frame: str = "robot"
    pan_frame: str = "head_pan"
    tilt_frame: str = "head_tilt"
    camera_frame: str = "camera"
    optical_frame: str = "camera_optical"

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, str) or not _NAME.fullmatch(v) or len(v) > 255:
                raise ConfigError(f"{f.name} must be a ROS name (letters, digits, '_', parts "
                                  f"separated by '/'), got {v!r}", key=f.name)
        frames = [self.robot_frame, self.pan_frame, self.tilt_frame, self.camera_frame,
                  self.optical_frame]
        if len(set(frames)) != len(frames) or self.pan_joint == self.tilt_joint:
            raise ConfigError("the frames, and the two joints, must have different names",
                              key="robot_frame" if len(set(frames)) != len(frames)
                              else "tilt_joint")
