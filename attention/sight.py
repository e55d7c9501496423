"""Where the head should look to see a point: the in-limits pose nearest its centring pose.

A point is *reachable* when some pose within the joint limits less
:attr:`HeadModel.limit_margin` holds it in the fovea shrunk by :attr:`HeadModel.fovea_margin`
(so the head, stopping a step off, still sees it). :func:`sight` gives each point that pose
- its centring pose when that lies within those limits, else the nearest pose on the
limits' boundary that holds it - or the reason none does. Every policy, the crediting and
the bound see points through it, so a point past a joint limit that the camera can still
see is attended, and only a point no pose holds is reported unreachable.

Why the boundary: the region of poses holding a point is star-shaped around its centring
pose c (moving the head towards c moves the point towards the image centre), so when c
lies outside the limits box L, the segment from any held pose in L to c leaves L through a
held boundary point nearer to c; only the one or two edges of L facing c need a search.
On an edge the fovea's slack ``g`` (how far inside the fovea's boundary, in tangent units
times depth) is concave in the free joint, so a coarse scan, a golden-section search for
its maximum and a bisection towards c's projection find the held pose nearest c.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .kinematics import NOT_FINITE, PAN_LIMIT, REACHABLE, REASONS, TILT_LIMIT, HeadModel

__all__ = ["SIGHT_REASONS", "Sight", "sight"]

_SCAN = 96          # samples of an edge before refining
_GOLDEN = 40        # golden-section steps (bracket shrinks 0.618 per step)
_BISECT = 40        # bisection steps towards the centring pose's projection
_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class Sight:
    """Per point: the pose to look at (``pan``, ``tilt``, within the aim limits; NaN when
    unreachable), the pose that centres it (``centre_pan``, ``centre_tilt``: the geometric
    solution, possibly outside the limits; NaN when there is none) and why it cannot be
    seen (``reason``, 0 when reachable; a limit reason means no pose within that joint's
    limits holds it)."""

    pan: np.ndarray
    tilt: np.ndarray
    centre_pan: np.ndarray
    centre_tilt: np.ndarray
    reason: np.ndarray

    @property
    def reachable(self) -> np.ndarray:
        return self.reason == REACHABLE

    @property
    def off_centre(self) -> np.ndarray:
        """Reachable points looked at off the image centre (their centre is out of limits)."""
        with np.errstate(invalid="ignore"):
            return self.reachable & ((self.pan != self.centre_pan)
                                     | (self.tilt != self.centre_tilt))

    def reason_name(self, i: int) -> str:
        return SIGHT_REASONS[int(self.reason[i])]


#: Reasons of :class:`Sight`: the kinematics' own, with the limit ones made exact.
SIGHT_REASONS = dict(REASONS)
SIGHT_REASONS[PAN_LIMIT] = "no pose within the pan limits holds it in the fovea"
SIGHT_REASONS[TILT_LIMIT] = "no pose within the tilt limits holds it in the fovea"


def sight(head: HeadModel, points: Any) -> Sight:
    """The pose to look at for each robot-frame point (``(N, 3)`` or ``(3,)``), see the
    module docstring; vectorised, searching only for points centred outside the limits."""
    aim = head.aim(points)
    p = np.atleast_2d(np.asarray(points, dtype=float))
    # The centring solution whatever the limits: aim() keeps it for limit reasons.
    geometric = (aim.reason == REACHABLE) | (aim.reason == PAN_LIMIT) | (aim.reason == TILT_LIMIT)
    cpan = np.where(geometric, aim.pan, np.nan)
    ctilt = np.where(geometric, aim.tilt, np.nan)
    (plo, phi), (tlo, thi) = head.aim_limits
    with np.errstate(invalid="ignore"):
        inside = geometric & (cpan >= plo) & (cpan <= phi) & (ctilt >= tlo) & (ctilt <= thi)
    pan = np.where(inside, cpan, np.nan)
    tilt = np.where(inside, ctilt, np.nan)
    reason = np.where(geometric, REACHABLE, aim.reason).astype(np.int8)
    reason[~np.isfinite(p).all(axis=1)] = NOT_FINITE
    out = np.flatnonzero(geometric & ~inside)
    if len(out):
        best_d = np.full(len(out), np.inf)
        best = np.full((len(out), 2), np.nan)
        cp, ct = cpan[out], ctilt[out]
        # Edges facing the centre: the pan edge it lies beyond, the tilt edge likewise.
        for axis, lo, hi, centre in ((0, plo, phi, cp), (1, tlo, thi, ct)):
            for edge, beyond in ((hi, centre > hi), (lo, centre < lo)):
                rows = np.flatnonzero(beyond)
                if not len(rows):
                    continue
                free_lo, free_hi = (tlo, thi) if axis == 0 else (plo, phi)
                other = (ct if axis == 0 else cp)[rows]
                s = _edge_search(head, p[out[rows]], axis, edge, free_lo, free_hi, other)
                pose = np.empty((len(rows), 2))
                pose[:, axis] = edge
                pose[:, 1 - axis] = s
                d = np.hypot(pose[:, 0] - cp[rows], pose[:, 1] - ct[rows])
                better = np.isfinite(s) & (d < best_d[rows])
                best_d[rows[better]] = d[better]
                best[rows[better]] = pose[better]
        found = np.isfinite(best_d)
        pan[out[found]] = best[found, 0]
        tilt[out[found]] = best[found, 1]
        lost = out[~found]
        with np.errstate(invalid="ignore"):
            pan_out = (cpan[lost] < plo) | (cpan[lost] > phi)
        reason[lost] = np.where(pan_out, PAN_LIMIT, TILT_LIMIT)
    return Sight(pan, tilt, cpan, ctilt, reason)


def _edge_search(head: HeadModel, pts: np.ndarray, axis: int, edge: float, lo: float,
                 hi: float, centre: np.ndarray) -> np.ndarray:
    """Per point, the free coordinate on the edge {joint ``axis`` = ``edge``} x [lo, hi]
    of the held pose nearest to ``centre`` (the centring pose's free coordinate), or NaN."""
    margin = head.fovea_margin
    k = len(pts)

    def slack(s: np.ndarray, rows: Any = slice(None)) -> np.ndarray:
        fixed = np.full(np.shape(s), edge)
        pan, tilt = (fixed, s) if axis == 0 else (s, fixed)
        q = pts[rows]
        if np.ndim(s) == 2:
            q = q[:, None, :]
        return head.fovea_slack(pan, tilt, q, margin)

    grid = np.linspace(lo, hi, _SCAN)
    g = slack(np.broadcast_to(grid, (k, _SCAN)).copy())
    j = np.argmax(g, axis=1)
    # Golden section for the maximum of the concave slack in the scan's bracket.
    a = grid[np.maximum(j - 1, 0)]
    b = grid[np.minimum(j + 1, _SCAN - 1)]
    x1 = b - _INV_PHI * (b - a)
    x2 = a + _INV_PHI * (b - a)
    f1, f2 = slack(x1), slack(x2)
    for _ in range(_GOLDEN):
        left = f1 >= f2
        b = np.where(left, x2, b)
        a = np.where(left, a, x1)
        x2n = np.where(left, x1, a + _INV_PHI * (b - a))
        x1n = np.where(left, b - _INV_PHI * (b - a), x2)
        x1, x2 = x1n, x2n
        f1, f2 = slack(x1), slack(x2)
    top = np.where(f1 >= f2, x1, x2)
    candidates = np.column_stack([top, grid[j]])
    gc = slack(candidates)
    pick = np.argmax(gc, axis=1)
    top = candidates[np.arange(k), pick]
    held = gc[np.arange(k), pick] >= 0.0
    target = np.clip(centre, lo, hi)
    at_target = slack(target) >= 0.0
    out = np.where(held & at_target, target, np.nan)
    need = held & ~at_target
    if need.any():
        inner, outer = top[need].copy(), target[need].copy()
        rows = np.flatnonzero(need)
        for _ in range(_BISECT):
            mid = 0.5 * (inner + outer)
            ok = slack(mid, rows) >= 0.0
            inner = np.where(ok, mid, inner)
            outer = np.where(ok, outer, mid)
        out[rows] = inner
    return out
