"""Fovea models and the regions of head poses that hold a point.

Conventions: a point is described by its *target pose*, the (pan, tilt) that puts it on
the optical axis (``targets``, an (n, 2) array); ``covers(poses (m, 2), idx (n',)) -> (m,
n') bool`` says whether the fovea at each pose holds each point. The *region* of a point
is the set of poses that hold it; planning and the bound need only an axis-aligned box
that CONTAINS it (centre the target, half-extents ``extents[i]``, clipped to the limits).
The rule: candidates from boxes are always verified with ``covers``, and the bound is
sound only if the boxes are never smaller than the true regions (``probe_extents`` keeps a
margin for a black-box ``covers``).

:class:`BoxFovea` holds point i at pose p when |p_tilt - tilt_i| <= half_tilt and
|p_pan - pan_i| <= half_pan / cos(tilt_i): a point at elevation tilt_i off-axis by dpan
appears about dpan cos(tilt_i) off the image centre, and using the point's own tilt makes
every region an exact box (cos is floored so the pan half-width stays under pi).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = ["Covers", "BoxFovea", "JointLimits", "as_limits", "clamp_to_limits", "pose_boxes",
           "boxes_overlap", "probe_extents", "box_covers"]

# covers(poses (m, 2), idx) -> (m, len(idx)) bool; idx: point indices, an array or a list.
Covers = Callable[[np.ndarray, Any], np.ndarray]

# Inclusive comparisons get a little slack so that a pose computed as the corner or centre of
# an intersection of boxes is not lost to rounding.
_TOL = 1e-9


class JointLimits(NamedTuple):
    """Normalised joint limits: lo = (pan_lo, tilt_lo), hi = (pan_hi, tilt_hi), as arrays.
    A distinct type so that the raw ((pan_lo, pan_hi), (tilt_lo, tilt_hi)) form, also 2 x 2,
    can never be mistaken for it."""

    lo: np.ndarray
    hi: np.ndarray


def as_limits(limits) -> JointLimits | None:
    """Normalise joint limits: None (no limits), a `JointLimits` (returned as is), or
    ((pan_lo, pan_hi), (tilt_lo, tilt_hi)) in radians. Every public entry point of the
    package calls this, so any of the three forms may be passed anywhere."""
    if limits is None or isinstance(limits, JointLimits):
        return limits
    arr = np.asarray(limits, dtype=float)
    if arr.shape != (2, 2):
        raise ValueError("limits must be ((pan_lo, pan_hi), (tilt_lo, tilt_hi))")
    lo, hi = arr[:, 0].copy(), arr[:, 1].copy()
    if np.any(lo > hi) or not np.all(np.isfinite(arr)):
        raise ValueError(f"empty or non-finite joint limits: {limits!r}")
    return JointLimits(lo, hi)


def clamp_to_limits(poses, limits) -> np.ndarray:
    poses = np.asarray(poses, dtype=float)
    limits = as_limits(limits)
    if limits is None:
        return poses.copy()
    return np.clip(poses, limits.lo, limits.hi)


class BoxFovea:
    """Angle-space box fovea; see the module docstring for the model and why 1/cos(tilt)."""

    def __init__(self, half_pan: float, half_tilt: float) -> None:
        if not (half_pan > 0 and half_tilt > 0):
            raise ValueError("fovea half-widths must be > 0")
        self.half_pan = float(half_pan)
        self.half_tilt = float(half_tilt)

    @classmethod
    def from_camera(cls, hfov_deg: float, vfov_deg: float, fovea: float) -> BoxFovea:
        """The central `fovea` fraction of a camera's field of view (e.g. 58 x 45 deg, 0.5)."""
        return cls(math.radians(hfov_deg) * fovea / 2.0, math.radians(vfov_deg) * fovea / 2.0)

    def __repr__(self) -> str:
        return f"BoxFovea(half_pan={self.half_pan!r}, half_tilt={self.half_tilt!r})"

    def half_extents(self, targets) -> np.ndarray:
        """(n, 2) exact half-extents of each point's region."""
        t = np.asarray(targets, dtype=float).reshape(-1, 2)
        c = np.maximum(np.cos(t[:, 1]), self.half_pan / math.pi)
        return np.column_stack([self.half_pan / c, np.full(len(t), self.half_tilt)])

    def covers_targets(self, poses, targets) -> np.ndarray:
        """(m, n) bool: pose j holds the point whose target pose is targets[i]."""
        p = np.asarray(poses, dtype=float).reshape(-1, 2)
        t = np.asarray(targets, dtype=float).reshape(-1, 2)
        e = self.half_extents(t)
        d = np.abs(p[:, None, :] - t[None, :, :])
        return np.all(d <= e[None, :, :] + _TOL, axis=2)

    def bind(self, targets) -> Covers:
        """A `covers(poses, idx)` callable over a fixed target array."""
        t = np.asarray(targets, dtype=float).reshape(-1, 2).copy()

        def covers(poses, idx):
            return self.covers_targets(poses, t[np.asarray(idx, dtype=int)])

        return covers


def pose_boxes(targets, extents, limits):
    """Conservative region boxes clipped to the limits: (lo (n,2), hi (n,2), nonempty (n,))."""
    limits = as_limits(limits)
    t = np.asarray(targets, dtype=float).reshape(-1, 2)
    e = np.asarray(extents, dtype=float).reshape(-1, 2)
    if np.any(e < 0):
        raise ValueError("extents must be >= 0")
    lo, hi = t - e, t + e
    if limits is not None:
        lo = np.maximum(lo, limits.lo)
        hi = np.minimum(hi, limits.hi)
    return lo, hi, np.all(lo <= hi + _TOL, axis=1)


def boxes_overlap(lo, hi, lo2=None, hi2=None) -> np.ndarray:
    """(n, k) bool: box i intersects box j (touching counts: conservative for the bound)."""
    if lo2 is None:
        lo2, hi2 = lo, hi
    return np.all((lo[:, None, :] <= hi2[None, :, :] + _TOL)
                  & (lo2[None, :, :] <= hi[:, None, :] + _TOL), axis=2)


def box_covers(lo, hi) -> Covers:
    """`covers` of the boxes themselves (used by the bound, and as a fallback model)."""
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)

    def covers(poses, idx):
        p = np.asarray(poses, dtype=float).reshape(-1, 2)
        i = np.asarray(idx, dtype=int)
        return np.all((p[:, None, :] >= lo[i][None] - _TOL)
                      & (p[:, None, :] <= hi[i][None] + _TOL), axis=2)

    return covers


def probe_extents(covers: Covers, targets, *, rays: int = 16, max_extent: float = math.pi / 2,
                  margin: float = 1.15, iterations: int = 24,
                  idx: Sequence[int] | None = None) -> np.ndarray:
    """Estimate region half-extents of a black-box `covers` by bisection along rays.

    For each point and each of `rays` directions around its target pose, find how far the
    head can move before the point leaves the fovea; the extents are `margin` times the
    largest pan and tilt offsets found. This is exact only for regions that are star-shaped
    around the target and whose extreme pan/tilt lies near a probed ray; `margin` absorbs the
    rest. The lower bound is only as sound as these extents: prefer exact ones (BoxFovea, or
    the camera model's own) when the caller has them. One `covers` call per bisection step.
    """
    t = np.asarray(targets, dtype=float).reshape(-1, 2)
    sel = np.arange(len(t)) if idx is None else np.asarray(idx, dtype=int)
    n = len(sel)
    if n == 0:
        return np.zeros((0, 2))
    ang = np.linspace(0.0, 2 * math.pi, rays, endpoint=False)
    u = np.column_stack([np.cos(ang), np.sin(ang)])            # (K, 2)
    lo = np.zeros((n, rays))
    hi = np.full((n, rays), max_extent)
    owner = np.repeat(np.arange(n), rays)                       # pose row -> local point
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        poses = t[sel][:, None, :] + mid[:, :, None] * u[None, :, :]
        held = np.asarray(covers(poses.reshape(-1, 2), sel), dtype=bool)
        ok = held[np.arange(n * rays), owner].reshape(n, rays)
        lo = np.where(ok, mid, lo)
        hi = np.where(ok, hi, mid)
    reach = hi[:, :, None] * np.abs(u)[None, :, :]              # outer end of the bracket
    return margin * reach.max(axis=1)
