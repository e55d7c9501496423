"""Sliding fixation poses inside their freedom to shorten the tour (opt-in).

A fixation may sit anywhere in the common box of its points' regions and still hold them
all: centring it keeps the largest margin against model error and motion, moving it
towards its tour neighbours shortens the legs. :func:`slide_poses` moves each pose up to
``slack`` (0..1) of the box's half-width from the centre, by coordinate descent over the
tour: for a fixation between a and b it minimises d(a, p) + d(p, b) over a small grid per
axis (the interval's ends and centre, a's, b's and their midpoint's coordinates clamped
into it) - each axis time is concave in distance, so the best lies on that grid. The
common box is only a box around the poses that hold every member: when the best grid
pose does not hold them all (``covers`` decides), the pose moves towards it as far as it
still does (a bisection on the segment: the search ends near the regions' edges, where
overlapping regions leave their poses). A move is taken only if it strictly improves.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .fovea import Covers

__all__ = ["slide_poses"]


def slide_poses(poses: np.ndarray, clo: np.ndarray, chi: np.ndarray,
                members: Sequence[Sequence[int]], covers: Covers, metric_matrix,
                slack: float, passes: int = 2) -> np.ndarray:
    """New poses (k, 2) for the fixations of a tour in order (see the module docstring).

    clo / chi: (k, 2) common boxes of each fixation's points; members: each fixation's
    point indices, to verify a slid pose with `covers`."""
    P = np.array(poses, dtype=float).reshape(-1, 2)
    k = len(P)
    if k < 2 or slack <= 0:
        return P
    centre = 0.5 * (clo + chi)
    half = 0.5 * np.maximum(chi - clo, 0.0) * min(float(slack), 1.0)
    lo, hi = centre - half, centre + half
    for _ in range(passes):
        moved = False
        for i in range(k):
            a, b = P[(i - 1) % k], P[(i + 1) % k]
            axes = []
            for ax in range(2):
                vals = np.array([lo[i, ax], hi[i, ax], centre[i, ax], a[ax], b[ax],
                                 0.5 * (a[ax] + b[ax]), P[i, ax]])
                axes.append(np.unique(np.clip(vals, lo[i, ax], hi[i, ax])))
            grid = np.array(np.meshgrid(axes[0], axes[1])).reshape(2, -1).T
            ends = np.array([a, b]) if k > 2 else a[None]
            cost = metric_matrix(ends, grid).sum(axis=0)
            here = metric_matrix(ends, P[i][None]).sum()
            mem = list(members[i])
            for j in np.argsort(cost, kind="stable")[:3]:
                if not cost[j] < here - 1e-12:
                    break
                pose = _towards(P[i], grid[j], mem, covers)
                c = metric_matrix(ends, pose[None]).sum()
                if c < here - 1e-12:
                    P[i] = pose
                    moved = True
                    break
        if not moved:
            break
    return P


def _towards(start: np.ndarray, goal: np.ndarray, members: list[int], covers: Covers,
             steps: int = 14) -> np.ndarray:
    """The point nearest ``goal`` on the segment from ``start`` (which holds ``members``)
    that still holds them all (bisection; ``start`` itself if nothing further does)."""
    if not members or np.all(covers(goal[None], members)):
        return goal.copy()
    lo, hi = 0.0, 1.0
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        if np.all(covers((start + mid * (goal - start))[None], members)):
            lo = mid
        else:
            hi = mid
    return start + lo * (goal - start)
