"""Fovea models and the regions of head poses that hold a point.

Conventions: a point is described by its *target pose*, the (pan, tilt) that puts it on
the optical axis (``targets``, an (n, 2) array); ``covers(poses (m, 2), idx (n',)) -> (m,
n') bool`` says whether the fovea at each pose holds each point. A covers may also offer
``covers.slack(poses, idx)`` (same shape, float: how far inside the fovea, >= 0 exactly
where it holds; the planner then searches poses by it) and ``covers.pairs(poses, idx)``
(pose i against point idx[i] only, for probing regions in O(m)). The *region* of a point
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

__all__ = ["Covers", "BoxCovers", "BoxFovea", "JointLimits", "as_limits", "clamp_to_limits",
           "pose_boxes", "boxes_overlap", "probe_extents", "box_covers", "held_pairs"]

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
        """A `covers(poses, idx)` over a fixed target array, with ``slack`` and ``pairs``."""
        t = np.asarray(targets, dtype=float).reshape(-1, 2).copy()
        e = self.half_extents(t)
        return box_covers(t - e, t + e)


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


class BoxCovers:
    """`covers` of axis-parallel boxes (the bound's model, and a fallback): pose p holds
    point i when lo[i] <= p <= hi[i]; its slack is the distance to the box's nearest side."""

    def __init__(self, lo, hi) -> None:
        self.lo = np.asarray(lo, dtype=float).reshape(-1, 2)
        self.hi = np.asarray(hi, dtype=float).reshape(-1, 2)

    def slack(self, poses, idx) -> np.ndarray:
        p = np.asarray(poses, dtype=float).reshape(-1, 2)[:, None, :]
        i = np.asarray(idx, dtype=int)
        return np.minimum(p - self.lo[i][None], self.hi[i][None] - p).min(axis=2) + _TOL

    def __call__(self, poses, idx) -> np.ndarray:
        return self.slack(poses, idx) >= 0

    def slack_pairs(self, poses, idx) -> np.ndarray:
        p = np.asarray(poses, dtype=float).reshape(-1, 2)
        i = np.asarray(idx, dtype=int)
        return np.minimum(p - self.lo[i], self.hi[i] - p).min(axis=1) + _TOL

    def pairs(self, poses, idx) -> np.ndarray:
        return self.slack_pairs(poses, idx) >= 0


def box_covers(lo, hi) -> Covers:
    """`covers` of the boxes themselves (used by the bound, and as a fallback model)."""
    return BoxCovers(lo, hi)


def held_pairs(covers: Covers, poses, idx) -> np.ndarray:
    """(m,) bool: pose i holds point idx[i] (``covers.pairs`` when it has one, else the
    diagonal of blocks of the full matrix)."""
    pairs = getattr(covers, "pairs", None)
    idx = np.asarray(idx, dtype=int)
    if pairs is not None:
        return np.asarray(pairs(poses, idx), dtype=bool)
    poses = np.asarray(poses, dtype=float).reshape(-1, 2)
    out = np.zeros(len(idx), dtype=bool)
    for start in range(0, len(idx), 256):     # bounded blocks: never an (m, m) matrix
        sl = slice(start, start + 256)
        out[sl] = np.diagonal(np.asarray(covers(poses[sl], idx[sl]), dtype=bool))
    return out


def probe_extents(covers: Covers, targets, *, rays: int = 32, max_extent: float = math.pi / 2,
                  margin: float = 1.02, iterations: int = 26,
                  idx: Sequence[int] | None = None) -> np.ndarray:
    """Estimate region half-extents of a black-box `covers` by bisection along rays.

    For each point and each of `rays` directions around its target pose, find how far the
    head can move before the point leaves the fovea; then the extreme ray of each axis is
    refined by a golden-section search over the ray angle between its neighbours, and the
    extents are `margin` times the largest pan and tilt offsets found (plus 1e-4 rad). This
    is exact for regions that are star-shaped around the target with one extreme per side
    (the camera's are); `margin` absorbs the rest. The lower bound is only as sound as these
    extents: prefer exact ones (BoxFovea's) when the caller has them. Pose-point pairs only
    (``covers.pairs`` when it has one): O(n rays) per bisection step.
    """
    t = np.asarray(targets, dtype=float).reshape(-1, 2)
    sel = np.arange(len(t)) if idx is None else np.asarray(idx, dtype=int)
    n = len(sel)
    if n == 0:
        return np.zeros((0, 2))
    centre = t[sel]

    def reach(angles: np.ndarray) -> np.ndarray:
        """(n, k) bracket ends: how far along each ray (angle per point) the point is held."""
        k = angles.shape[1]
        u = np.stack([np.cos(angles), np.sin(angles)], axis=-1)          # (n, k, 2)
        lo = np.zeros((n, k))
        hi = np.full((n, k), max_extent)
        owner = np.repeat(sel, k)
        for _ in range(iterations):
            mid = 0.5 * (lo + hi)
            poses = centre[:, None, :] + mid[:, :, None] * u
            ok = held_pairs(covers, poses.reshape(-1, 2), owner).reshape(n, k)
            lo = np.where(ok, mid, lo)
            hi = np.where(ok, hi, mid)
        return hi

    ang = np.broadcast_to(np.linspace(0.0, 2 * math.pi, rays, endpoint=False), (n, rays))
    r = reach(ang)
    out = np.zeros((n, 2))
    step = 2 * math.pi / rays
    for axis, trig in ((0, np.cos), (1, np.sin)):
        for sign in (1.0, -1.0):
            extent = sign * r * trig(ang)
            j = np.argmax(extent, axis=1)
            # Golden section over the angle in [a_j - step, a_j + step] for this side.
            a = ang[np.arange(n), j] - step
            b = ang[np.arange(n), j] + step
            best = extent[np.arange(n), j]
            for _ in range(10):
                x = np.column_stack([b - 0.618 * (b - a), a + 0.618 * (b - a)])
                f = sign * reach(x) * trig(x)
                best = np.maximum(best, f.max(axis=1))
                left = f[:, 0] >= f[:, 1]
                b = np.where(left, x[:, 1], b)
                a = np.where(left, a, x[:, 0])
            out[:, axis] = np.maximum(out[:, axis], best)
    return margin * out + 1e-4
