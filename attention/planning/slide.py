"""Sliding fixation poses inside their freedom to shorten the tour (opt-in).

Owns: `slide_poses`. A fixation may sit anywhere in the common box of its points' regions
and still hold them all; centring it (the default everywhere else) keeps the largest margin
against model error and motion, while moving it towards its neighbours in the tour shortens
the legs. `slack` in [0, 1] is the fraction of the half-width of the common box the pose
may use around the centre: 0 keeps centres, 1 allows the box edges. Every slid pose is
verified with `covers` and the tour order is not changed here.

Method: coordinate descent over the tour, a few passes. For fixation i with neighbours a
and b the cost d(a, p) + d(p, b) is minimised over a small grid of candidate p: per axis
the allowed interval's ends, its centre, and a's, b's and their midpoint's coordinates
clamped into it. Each axis time is concave in distance, so the best position along an axis
between a and b sits at an end of the feasible range or at a neighbour's coordinate;
the grid contains all of them (the max over axes couples the two, hence a grid, not a
per-axis choice). A move is taken only if it strictly improves, so passes converge.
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
            j = int(np.argmin(cost))
            if cost[j] < here - 1e-12 and np.all(covers(grid[j][None], list(members[i]))):
                P[i] = grid[j]
                moved = True
        if not moved:
            break
    return P
