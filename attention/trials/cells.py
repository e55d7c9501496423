"""A finer, still conservative, model of which poses can hold which points: pose cells.

The bound (:mod:`attention.planning.bound`) needs supersets of the truth: for every pose, a
set containing the points its fovea holds, and for every group of points, a box
containing the poses that hold them all. Boxes around each point's region give both but
lose where regions curve; :class:`PoseCells` does better with a grid of cells of side
``delta`` over the joint limits: a cell *may hold* a point when its centre holds it with
the fovea widened by ``margin``, which is chosen so that every pose in the cell that holds
the point makes the centre hold it widened (one margin per point: it grows as the point
nears the head). Then:

- ``may`` rows are supersets of what any pose of their cell holds (every pose is in a
  cell), so a cover of the points by poses gives a cover by rows: K from the rows is <=
  the true minimum cover;
- the cells whose row holds a whole group contain every pose holding the group: their
  bounding box is ``group_box``.

The margin. Moving the head from a pose by (dp, dt) turns the camera frame by at most
|dp| + |dt| (a composition of two rotations) and moves the camera centre by at most
r (|dp| + |dt|), r = |tilt offset| + |camera offset|; a point at distance D >= D_min from the
pan axis is at least D_min - r from the camera, so its direction in the camera frame turns
by at most theta = (|dp| + |dt|) (1 + r / (D_min - 2 r)). The fovea's two image angles
(atan vy/vx, atan vz/vx) change at most sqrt(1 + th^2 + tv^2) times as fast as the
direction while the point is inside the widened fovea (th, tv its tangents), so a point
held at some pose of the cell is held at the centre with the fovea widened by
margin = sqrt(1 + th^2 + tv^2) theta_max, theta_max for |dp| + |dt| <= delta. (It cannot
leave the widened fovea on the way: it would have to turn by more than the margin first.)
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..kinematics import HeadModel

__all__ = ["PoseCells"]

#: Most cell-point pairs evaluated (a coarser grid beyond).
CELL_PAIRS = 6_000_000


class PoseCells:
    """Cells of side about ``delta`` over the boxes [lo, hi] (clipped to the head's
    limits) and which of the points ``xyz`` each may hold; see the module docstring."""

    def __init__(self, head: HeadModel, xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                 delta: float = 0.004):
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        n = len(xyz)
        (plo, phi), (tlo, thi) = head.pan_limits, head.tilt_limits
        a = np.maximum(lo.min(axis=0), (plo, tlo))
        b = np.minimum(hi.max(axis=0), (phi, thi))
        span = np.maximum(b - a, 1e-9)
        cells = np.prod(np.ceil(span / delta))
        if cells * n > CELL_PAIRS:
            delta *= math.sqrt(cells * n / CELL_PAIRS)
        counts = np.maximum(np.ceil(span / delta).astype(int), 1)
        size = span / counts
        centres = [a[k] + size[k] * (np.arange(counts[k]) + 0.5) for k in range(2)]
        g = np.meshgrid(*centres, indexing="ij")
        self.centres = np.column_stack([g[0].ravel(), g[1].ravel()])
        self.half = 0.5 * size
        self.margin = self._margin(head, xyz, 0.5 * float(size.sum()))
        may = np.zeros((len(self.centres), n), dtype=bool)
        block = max(1, 500_000 // max(n, 1))     # the fovea test's arrays stay small
        for s in range(0, len(self.centres), block):
            c = self.centres[s:s + block]
            may[s:s + block] = head.fovea_mask(c[:, 0, None], c[:, 1, None], xyz[None],
                                               -np.minimum(self.margin, 1.0))
        self.may = may

    @staticmethod
    def _margin(head: HeadModel, xyz: np.ndarray, reach: float) -> np.ndarray:
        """Per point, the widening for cells whose poses are |dp| + |dt| <= ``reach`` from
        the centre (inf for a point too near the lens to bound)."""
        r = float(np.linalg.norm(head.tilt_offset) + np.linalg.norm(head.camera_offset))
        d = np.linalg.norm(xyz - np.asarray(head.pan_axis), axis=1)
        with np.errstate(divide="ignore"):
            theta = np.where(d > 2 * r + 1e-3, reach * (1.0 + r / (d - 2 * r)), np.inf)
        th, tv = head.fovea_tangents
        margin = np.zeros(len(xyz))
        for _ in range(4):             # the rate bound is for the widened fovea
            wide_h = np.tan(np.minimum(math.atan(th) + margin, 1.5))
            wide_v = np.tan(np.minimum(math.atan(tv) + margin, 1.5))
            margin = np.sqrt(1.0 + wide_h ** 2 + wide_v ** 2) * theta
        return 1.001 * margin

    @property
    def held_sets(self) -> np.ndarray:
        """The distinct rows of :attr:`may` (supersets of what each pose holds)."""
        rows = self.may[self.may.any(axis=1)]
        packed = np.packbits(rows, axis=1)
        _, first = np.unique(packed, axis=0, return_index=True)
        return rows[np.sort(first)]

    def group_box(self, rows: Sequence[int]) -> tuple[np.ndarray, np.ndarray]:
        """A box containing every pose that holds all the points ``rows`` (lo > hi: none)."""
        hit = self.may[:, list(rows)].all(axis=1)
        if not hit.any():
            return np.full(2, np.inf), np.full(2, -np.inf)
        c = self.centres[hit]
        return c.min(axis=0) - self.half, c.max(axis=0) + self.half
