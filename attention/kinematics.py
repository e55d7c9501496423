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

from neck_driver.units import RAD_PER_TICK

__all__ = [
    "HeadModel",
    "CameraCovers",
    "LIMIT_MARGIN_TICKS",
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
#: Steps of the encoder kept between an aimed pose and a joint limit.
LIMIT_MARGIN_TICKS = 3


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
    tick: float = RAD_PER_TICK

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
        if not 0 < self.tick < 0.1:
            raise ValueError(f"tick must lie in (0, 0.1) rad, got {self.tick}")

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

    # -- margins ----------------------------------------------------------------

    @property
    def fovea_margin(self) -> float:
        """What planning shrinks the fovea by: one step of the joints' encoder, so that a
        head stopping a step off its goal still holds every planned point."""
        return self.tick

    @property
    def limit_margin(self) -> float:
        """How far inside the joint limits the attention system aims (LIMIT_MARGIN_TICKS
        steps): a goal at the very limit can round past it."""
        return LIMIT_MARGIN_TICKS * self.tick

    @property
    def aim_limits(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """((pan_lo, pan_hi), (tilt_lo, tilt_hi)): the limits less :attr:`limit_margin`."""
        m = self.limit_margin
        (plo, phi), (tlo, thi) = self.pan_limits, self.tilt_limits
        return ((min(plo + m, 0.5 * (plo + phi)), max(phi - m, 0.5 * (plo + phi))),
                (min(tlo + m, 0.5 * (tlo + thi)), max(thi - m, 0.5 * (tlo + thi))))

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

    def camera_coordinates(self, pan: Any, tilt: Any, points: Any
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(vx, vy, vz): robot-frame ``points`` (``(..., 3)``) in the camera frame of each
        pose, broadcasting ``pan``/``tilt`` against the points' leading axes."""
        pan = np.asarray(pan, dtype=float)
        tilt = np.asarray(tilt, dtype=float)
        p = np.asarray(points, dtype=float)
        cp, sp, ct, st = np.cos(pan), np.sin(pan), np.cos(tilt), np.sin(tilt)
        t, c, p0 = self.tilt_offset, self.camera_offset, self.pan_axis
        # Camera centre C = p0 + Rz(pan) (t + Ry(-tilt) c), in the pan frame first.
        lx = t[0] + ct * c[0] - st * c[2]
        ly = t[1] + c[1]
        lz = t[2] + st * c[0] + ct * c[2]
        dx = p[..., 0] - (p0[0] + cp * lx - sp * ly)
        dy = p[..., 1] - (p0[1] + sp * lx + cp * ly)
        dz = p[..., 2] - (p0[2] + lz)
        # v = R^T d with R = Rz(pan) Ry(-tilt).
        fwd = dx * cp + dy * sp
        return fwd * ct + dz * st, dy * cp - dx * sp, dz * ct - fwd * st

    def fovea_slack(self, pan: Any, tilt: Any, points: Any, margin: float = 0.0) -> np.ndarray:
        """How far inside the fovea (half-angles shrunk by ``margin`` rad) each point is,
        per (pose, point) pair: min(th vx - |vy|, tv vx - |vz|), >= 0 inside; NaN for NaN
        points. Concave along either joint near the centre, which the searches rely on."""
        return self._slack(pan, tilt, points, margin)[0]

    def fovea_mask(self, pan: Any, tilt: Any, points: Any, margin: Any = 0.0) -> np.ndarray:
        """THE fovea test: per (pose, point) pair, broadcasting ``pan``/``tilt`` against the
        leading axes of ``points`` (``(..., 3)``, robot frame), the half-angles shrunk by
        ``margin`` radians (negative: widened; an array: one per point). A point is in it when it is ahead of the lens and its slack
        (:meth:`fovea_slack`) is >= 0; NaN points never are.

        Planning (with the tick margin), crediting and the metrics (with none) all call
        this one function, so they can never disagree about what the camera sees."""
        slack, vx = self._slack(pan, tilt, points, margin)
        with np.errstate(invalid="ignore"):
            return (vx > 0) & (slack >= 0)

    def _slack(self, pan: Any, tilt: Any, points: Any, margin: Any
               ) -> tuple[np.ndarray, np.ndarray]:
        th, tv = self.fovea_tangents
        if np.ndim(margin):             # one margin per point (the last axis of points)
            m = np.asarray(margin, dtype=float)
            th = np.tan(np.clip(math.atan(th) - m, 1e-6, 1.5))
            tv = np.tan(np.clip(math.atan(tv) - m, 1e-6, 1.5))
        elif margin:
            th = math.tan(min(max(math.atan(th) - margin, 1e-6), 1.5))
            tv = math.tan(min(max(math.atan(tv) - margin, 1e-6), 1.5))
        vx, vy, vz = self.camera_coordinates(pan, tilt, points)
        return np.minimum(th * vx - np.abs(vy), tv * vx - np.abs(vz)), vx

    def in_fovea(self, pan: float, tilt: float, points: Any) -> np.ndarray:
        """Boolean per point: inside the fovea with the head at (pan, tilt) (crediting and
        the metrics: no margin). NaN points (unresolved frames) are never in the fovea."""
        return self.fovea_mask(pan, tilt, points)

    def in_fovea_many(self, pans: Any, tilts: Any, points: Any, margin: float = 0.0) -> np.ndarray:
        """``(M, N)`` fovea matrix for M head poses and N robot-frame points (planners)."""
        pan = np.atleast_1d(np.asarray(pans, dtype=float))[:, None]
        tilt = np.atleast_1d(np.asarray(tilts, dtype=float))[:, None]
        p = np.atleast_2d(np.asarray(points, dtype=float))
        return self.fovea_mask(pan, tilt, p[None, :, :], margin)

    def covers(self, points: Any, margin: float = 0.0) -> CameraCovers:
        """The planner's ``covers(poses, idx)`` over these robot-frame points: this head's
        :meth:`fovea_mask` with ``margin``."""
        return CameraCovers(self, points, margin)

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


class CameraCovers:
    """``covers(poses (m, 2), idx) -> (m, len(idx)) bool``: which points each head pose
    holds, by :meth:`HeadModel.fovea_mask` (the planner's form of the camera test);
    :meth:`pairs` tests pose i against point idx[i] only (O(m), for probing regions) and
    :meth:`slack` (:meth:`slack_pairs`) says how far inside the fovea
    (:meth:`HeadModel.fovea_slack`)."""

    def __init__(self, head: HeadModel, points: Any, margin: float = 0.0):
        self.head = head
        self.xyz = np.asarray(points, dtype=float).reshape(-1, 3)
        self.margin = float(margin)

    def __call__(self, poses: Any, idx: Any) -> np.ndarray:
        P = np.asarray(poses, dtype=float).reshape(-1, 2)
        pts = self.xyz[np.asarray(idx, dtype=int)]
        return self.head.fovea_mask(P[:, 0, None], P[:, 1, None], pts[None, :, :], self.margin)

    def pairs(self, poses: Any, idx: Any) -> np.ndarray:
        P = np.asarray(poses, dtype=float).reshape(-1, 2)
        pts = self.xyz[np.asarray(idx, dtype=int)]
        return self.head.fovea_mask(P[:, 0], P[:, 1], pts, self.margin)

    def slack(self, poses: Any, idx: Any) -> np.ndarray:
        P = np.asarray(poses, dtype=float).reshape(-1, 2)
        pts = self.xyz[np.asarray(idx, dtype=int)]
        return self.head.fovea_slack(P[:, 0, None], P[:, 1, None], pts[None, :, :], self.margin)

    def slack_pairs(self, poses: Any, idx: Any) -> np.ndarray:
        P = np.asarray(poses, dtype=float).reshape(-1, 2)
        pts = self.xyz[np.asarray(idx, dtype=int)]
        return self.head.fovea_slack(P[:, 0], P[:, 1], pts, self.margin)
