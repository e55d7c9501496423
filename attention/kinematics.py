"""Head kinematics: where a 3D point must put the pan and tilt joints, and what the camera sees.

:class:`HeadModel`, built from the head file (geometry, camera, joint limits), gives the
exact pan and tilt that put robot-frame points on the optical axis (:meth:`HeadModel.aim`,
vectorised, closed form), the forward camera pose and the fovea test. The rules: nothing
is clamped - a point that cannot be aimed at within the joint limits gets a reason; and
the fovea is a rectangle of image-plane tangents (the paper's "central area of the image,
half its size"), not of angles. docs/design.md ("Kinematics") derives the model.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "HeadModel",
    "Aim",
    "REACHABLE",
    "TOO_CLOSE",
    "PAN_LIMIT",
    "TILT_LIMIT",
    "NOT_FINITE",
    "NO_TRANSFORM",
    "REASONS",
]

# Reason codes of :class:`Aim` (small ints so that they vectorise).
REACHABLE = 0
TOO_CLOSE = 1      # inside the offset circle / between the tilt axis and the lens
PAN_LIMIT = 2
TILT_LIMIT = 3
NOT_FINITE = 4
NO_TRANSFORM = 5   # set by the server when a point's frame does not resolve
REASONS = {
    REACHABLE: "reachable",
    TOO_CLOSE: "too close to the head",
    PAN_LIMIT: "outside the pan limits",
    TILT_LIMIT: "outside the tilt limits",
    NOT_FINITE: "not a finite point",
    NO_TRANSFORM: "its frame does not resolve to the robot frame",
}

_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Aim:
    """Pan and tilt per point, and why a point cannot be aimed at (``reason != 0``).

    ``pan``/``tilt`` hold the geometric solution even when it lies outside the joint limits
    (NaN only when there is none), so callers can report how far out a point is.
    """

    pan: np.ndarray
    tilt: np.ndarray
    reason: np.ndarray

    @property
    def reachable(self) -> np.ndarray:
        return self.reason == REACHABLE

    def reason_name(self, i: int) -> str:
        return REASONS[int(self.reason[i])]


@dataclass(frozen=True)
class HeadModel:
    """Geometry, field of view and joint limits of the head (SI units: metres, radians)."""

    pan_axis: tuple[float, float, float] = (0.0, 0.0, 0.0)
    tilt_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hfov: float = math.radians(58.0)
    vfov: float = math.radians(45.0)
    fovea: float = 0.5
    pan_limits: tuple[float, float] = (-math.pi, math.pi)
    tilt_limits: tuple[float, float] = (-math.pi / 2, math.pi / 2)

    def __post_init__(self) -> None:
        for name in ("pan_axis", "tilt_offset", "camera_offset"):
            v = tuple(float(x) for x in getattr(self, name))
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"{name} must be 3 finite numbers, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if not (0 < self.hfov < math.pi and 0 < self.vfov < math.pi):
            raise ValueError("hfov and vfov must lie in (0, pi) radians")
        if not 0 < self.fovea <= 1:
            raise ValueError(f"fovea must lie in (0, 1], got {self.fovea}")
        for name in ("pan_limits", "tilt_limits"):
            lo, hi = (float(x) for x in getattr(self, name))
            if not lo <= hi:
                raise ValueError(f"{name} must be (lo, hi) with lo <= hi")
            object.__setattr__(self, name, (lo, hi))

    @classmethod
    def from_config(cls, config: Any) -> HeadModel:
        """From a ``neck_driver.config.HeadConfig`` (geometry, camera, joint limits)."""
        g, cam = config.geometry, config.camera
        return cls(
            pan_axis=tuple(g.pan_axis),
            tilt_offset=tuple(g.tilt_offset),
            camera_offset=tuple(g.camera_offset),
            hfov=math.radians(cam.hfov_deg),
            vfov=math.radians(cam.vfov_deg),
            fovea=cam.fovea,
            pan_limits=(config.pan.min, config.pan.max),
            tilt_limits=(config.tilt.min, config.tilt.max),
        )

    # -- fovea ------------------------------------------------------------------

    @property
    def fovea_tangents(self) -> tuple[float, float]:
        """Half-widths of the fovea as image-plane tangents (horizontal, vertical)."""
        return (self.fovea * math.tan(self.hfov / 2.0), self.fovea * math.tan(self.vfov / 2.0))

    @property
    def fovea_half_angles(self) -> tuple[float, float]:
        """The same half-widths as angles through the image centre (radians)."""
        th, tv = self.fovea_tangents
        return (math.atan(th), math.atan(tv))

    # -- forward ----------------------------------------------------------------

    def camera_rotation(self, pan: float, tilt: float) -> np.ndarray:
        """3x3 rotation of the camera frame in the robot frame: Rz(pan) @ Ry(-tilt)."""
        cp, sp = math.cos(pan), math.sin(pan)
        ct, st = math.cos(tilt), math.sin(tilt)
        return np.array([
            [cp * ct, -sp, -cp * st],
            [sp * ct, cp, -sp * st],
            [st, 0.0, ct],
        ])

    def camera_position(self, pan: float, tilt: float) -> np.ndarray:
        t, c = self.tilt_offset, self.camera_offset
        ct, st = math.cos(tilt), math.sin(tilt)
        # t + Ry(-tilt) c, in the pan frame.
        local = (t[0] + ct * c[0] - st * c[2], t[1] + c[1], t[2] + st * c[0] + ct * c[2])
        cp, sp = math.cos(pan), math.sin(pan)
        p0 = self.pan_axis
        return np.array([
            p0[0] + cp * local[0] - sp * local[1],
            p0[1] + sp * local[0] + cp * local[1],
            p0[2] + local[2],
        ])

    def camera_pose(self, pan: float, tilt: float) -> np.ndarray:
        """4x4 ``T_robot_camera``: the camera frame (x optical axis, y left, z up)."""
        m = np.identity(4)
        m[:3, :3] = self.camera_rotation(pan, tilt)
        m[:3, 3] = self.camera_position(pan, tilt)
        return m

    def optical_axis(self, pan: float, tilt: float) -> np.ndarray:
        """Unit direction of the optical axis in the robot frame."""
        return self.camera_rotation(pan, tilt)[:, 0].copy()

    def to_camera(self, pan: float, tilt: float, points: Any) -> np.ndarray:
        """Robot-frame points ``(N, 3)`` (or one ``(3,)``) expressed in the camera frame."""
        p = np.asarray(points, dtype=float)
        r = self.camera_rotation(pan, tilt)
        return (p - self.camera_position(pan, tilt)) @ r

    def in_fovea(self, pan: float, tilt: float, points: Any) -> np.ndarray:
        """Boolean per point: inside the fovea with the head at (pan, tilt).

        NaN points (unresolved frames) are never in the fovea.
        """
        v = self.to_camera(pan, tilt, points)
        th, tv = self.fovea_tangents
        x = v[..., 0]
        with np.errstate(invalid="ignore"):
            return (x > 0) & (np.abs(v[..., 1]) <= th * x) & (np.abs(v[..., 2]) <= tv * x)

    def in_fovea_many(self, pans: Any, tilts: Any, points: Any) -> np.ndarray:
        """``(M, N)`` fovea matrix for M head poses and N robot-frame points (planners)."""
        pan = np.atleast_1d(np.asarray(pans, dtype=float))
        tilt = np.atleast_1d(np.asarray(tilts, dtype=float))
        p = np.atleast_2d(np.asarray(points, dtype=float))
        cp, sp, ct, st = np.cos(pan), np.sin(pan), np.cos(tilt), np.sin(tilt)
        # Camera frame axes in the robot frame (columns of Rz(pan) Ry(-tilt)), per pose.
        ax = np.stack([cp * ct, sp * ct, st], axis=-1)
        ay = np.stack([-sp, cp, np.zeros_like(pan)], axis=-1)
        az = np.stack([-cp * st, -sp * st, ct], axis=-1)
        t, c, p0 = self.tilt_offset, self.camera_offset, self.pan_axis
        lx = t[0] + ct * c[0] - st * c[2]
        ly = np.full_like(pan, t[1] + c[1])
        lz = t[2] + st * c[0] + ct * c[2]
        centre = np.stack([p0[0] + cp * lx - sp * ly, p0[1] + sp * lx + cp * ly, p0[2] + lz], axis=-1)
        d = p[None, :, :] - centre[:, None, :]
        x = np.einsum("mnk,mk->mn", d, ax)
        y = np.einsum("mnk,mk->mn", d, ay)
        z = np.einsum("mnk,mk->mn", d, az)
        th, tv = self.fovea_tangents
        with np.errstate(invalid="ignore"):
            return (x > 0) & (np.abs(y) <= th * x) & (np.abs(z) <= tv * x)

    # -- inverse ----------------------------------------------------------------

    def aim(self, points: Any) -> Aim:
        """Pan and tilt that put each robot-frame point on the optical axis (vectorised).

        ``points`` is ``(N, 3)`` or ``(3,)``; the result's arrays have shape ``(N,)``
        (``(1,)`` for a single point).
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        if p.shape[-1] != 3 or p.ndim != 2:
            raise ValueError(f"expected points of shape (N, 3), got {np.shape(points)}")
        t, c = self.tilt_offset, self.camera_offset
        q = p - np.asarray(self.pan_axis)
        reason = np.zeros(len(p), dtype=np.int8)
        finite = np.isfinite(q).all(axis=1)
        reason[~finite] = NOT_FINITE
        with np.errstate(invalid="ignore", divide="ignore"):
            # 1. pan
            e = t[1] + c[1]
            rho = np.hypot(q[:, 0], q[:, 1])
            ratio = e / rho if e != 0.0 else np.zeros_like(rho)
            close = finite & ~(np.abs(ratio) <= 1.0)
            pan = np.arctan2(q[:, 1], q[:, 0]) - np.arcsin(ratio)
            pan = np.where(pan > math.pi, pan - _TWO_PI, np.where(pan <= -math.pi, pan + _TWO_PI, pan))
            h = np.sqrt(rho * rho - e * e)
            # 2. tilt, about the tilt axis in the pan frame's x-z plane
            ux = h - t[0]
            uz = q[:, 2] - t[2]
            r = np.hypot(ux, uz)
            ratio2 = c[2] / r if c[2] != 0.0 else np.zeros_like(r)
            close |= finite & ~(np.abs(ratio2) <= 1.0)
            tilt = np.arctan2(uz, ux) - np.arcsin(ratio2)
            # Ahead of the lens: distance along the optical axis must be positive.
            ahead = np.sqrt(r * r - c[2] * c[2]) - c[0]
            close |= finite & ~(ahead > 0.0)
            tilt = np.where(tilt > math.pi, tilt - _TWO_PI, np.where(tilt <= -math.pi, tilt + _TWO_PI, tilt))
        reason[close & (reason == 0)] = TOO_CLOSE
        pan = np.where(reason == 0, pan, np.nan)
        tilt = np.where(reason == 0, tilt, np.nan)
        # Joint limits: a pan outside may fit 2 pi away (limits wider than +-pi).
        lo, hi = self.pan_limits
        pan = np.where((pan < lo) & (pan + _TWO_PI <= hi), pan + _TWO_PI, pan)
        pan = np.where((pan > hi) & (pan - _TWO_PI >= lo), pan - _TWO_PI, pan)
        ok = reason == 0
        reason[ok & ((pan < lo) | (pan > hi))] = PAN_LIMIT
        tlo, thi = self.tilt_limits
        ok = reason == 0
        reason[ok & ((tilt < tlo) | (tilt > thi))] = TILT_LIMIT
        return Aim(pan, tilt, reason)

    def aim_one(self, point: Sequence[float]) -> tuple[float, float, int]:
        """(pan, tilt, reason) of one point."""
        a = self.aim(point)
        return float(a.pan[0]), float(a.tilt[0]), int(a.reason[0])
