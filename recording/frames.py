"""The head's tf frames and its camera's frustum, from the head geometry and the joints.

Frames (DESIGN.md conventions, x forward, y left, z up): ``robot`` -> ``head_pan`` (at the
pan axis, turned by pan about z) -> ``head_tilt`` (at the tilt axis, turned by tilt: a
rotation of -tilt about y, since positive tilt looks up) -> ``camera`` (fixed) ->
``camera_optical`` (fixed; the ROS optical convention z forward, x right, y down, which
pinhole viewers expect). The first two move with the joints (``/tf``), the last two never
(``/tf_static``). The frustum and the fovea are rectangles in the optical frame whose
half-widths are image-plane tangents, as :mod:`attention.kinematics` defines the fovea.
"""

from __future__ import annotations

import math

import numpy as np

from .records import HeadGeometry, Transform

__all__ = ["head_transforms", "static_head_transforms", "frustum_lines", "quat_z", "quat_y",
           "quat_from_matrix", "OPTICAL_ROTATION"]

# camera (x forward, y left, z up) -> optical (z forward, x right, y down): rpy(-pi/2, 0, -pi/2)
OPTICAL_ROTATION = (-0.5, 0.5, -0.5, 0.5)


def quat_z(angle: float) -> tuple[float, float, float, float]:
    """Rotation by ``angle`` about z as a quaternion (x, y, z, w)."""
    return (0.0, 0.0, math.sin(angle / 2.0), math.cos(angle / 2.0))


def quat_y(angle: float) -> tuple[float, float, float, float]:
    return (0.0, math.sin(angle / 2.0), 0.0, math.cos(angle / 2.0))


def quat_from_matrix(m: np.ndarray) -> tuple[float, float, float, float]:
    """The quaternion (x, y, z, w) of a 3x3 rotation matrix (Shepperd's method: the
    largest of the four candidates keeps it well conditioned)."""
    m = np.asarray(m, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    cands = [tr, m[0, 0], m[1, 1], m[2, 2]]
    k = int(np.argmax(cands))
    if k == 0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4)
    elif k == 1:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = (s / 4, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    elif k == 2:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = ((m[0, 1] + m[1, 0]) / s, s / 4, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, s / 4, (m[1, 0] - m[0, 1]) / s)
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def head_transforms(geometry: HeadGeometry, pan: float, tilt: float) -> tuple[Transform, ...]:
    """The two joint transforms at ``pan``, ``tilt`` (rad)."""
    g = geometry
    return (Transform(g.robot_frame, g.pan_frame, g.pan_axis, quat_z(pan)),
            Transform(g.pan_frame, g.tilt_frame, g.tilt_offset, quat_y(-tilt)))


def static_head_transforms(geometry: HeadGeometry) -> tuple[Transform, ...]:
    """The fixed transforms: tilt axis -> camera -> optical frame."""
    g = geometry
    return (Transform(g.tilt_frame, g.camera_frame, g.camera_offset),
            Transform(g.camera_frame, g.optical_frame, (0.0, 0.0, 0.0), OPTICAL_ROTATION))


def frustum_lines(geometry: HeadGeometry, depth: float, share: float = 1.0) -> np.ndarray:
    """Line segments (2K, 3) in the optical frame: the pyramid from the lens to the
    rectangle at ``depth`` (m) covering ``share`` of the image (1 the field of view,
    ``geometry.fovea`` the fovea), as pairs of points."""
    x = depth * share * math.tan(geometry.hfov / 2.0)
    y = depth * share * math.tan(geometry.vfov / 2.0)
    corners = [(-x, -y, depth), (x, -y, depth), (x, y, depth), (-x, y, depth)]
    segments = []
    for i, c in enumerate(corners):
        segments += [(0.0, 0.0, 0.0), c, c, corners[(i + 1) % 4]]
    return np.asarray(segments, dtype=float)
