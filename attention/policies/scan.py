"""Scan: the paper's fixed-pattern baseline, restricted to the box that holds the points.

:class:`ScanPolicy` sweeps the pan/tilt bounding box of the current points boustrophedon-
wise: columns half the horizontal field of view apart, the tilt toggling between the box's
ends at each column, turning back at the last. Each stop dwells (``dwell``; 0 makes a
continuous sweep) and every point seen on the way or during the dwell is credited. It
ignores epochs and never targets a point; when the box changes the sweep keeps its column
index and direction.
"""

from __future__ import annotations

import math

import numpy as np

from .base import Context, Decision, HeadState, PointView, Policy, register

__all__ = ["ScanPolicy", "scan_columns"]


def scan_columns(pan_min: float, pan_max: float, step: float) -> np.ndarray:
    """Pan of each column: pan_min, pan_min + step, ..., the last one at pan_max."""
    span = pan_max - pan_min
    if span <= 1e-12:
        return np.array([pan_min])
    n = int(math.ceil(span / step - 1e-9))
    cols = pan_min + step * np.arange(n + 1)
    cols[-1] = pan_max
    return cols


@register
class ScanPolicy(Policy):
    name = "scan"

    def __init__(self, dwell: float | None = None, velocity: float | None = None,
                 step_fraction: float = 0.5):
        self.dwell = dwell
        self.velocity = velocity
        self.step_fraction = step_fraction
        self.reset()

    def reset(self) -> None:
        self._col: int | None = None
        self._side = 0          # 0: box minimum tilt, 1: maximum
        self._second = False    # the current stop is the second of its column
        self._dir = 1

    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        cols = scan_columns(float(view.pan.min()), float(view.pan.max()),
                            self.step_fraction * ctx.head.hfov)
        tilts = (float(view.tilt.min()), float(view.tilt.max()))
        single = tilts[1] - tilts[0] <= 1e-9
        last = len(cols) - 1
        if self._col is None:
            # Start at the column nearest the head, sweeping towards the far end.
            self._col = int(np.argmin(np.abs(cols - state.pan)))
            self._dir = 1 if self._col <= last / 2 else -1
            self._side = int(abs(state.tilt - tilts[1]) < abs(state.tilt - tilts[0]))
            self._second = False
        self._col = min(self._col, last)
        pan, tilt = float(cols[self._col]), tilts[self._side]
        note = f"column {self._col}/{last}"
        # Advance to the next stop.
        if self._second or single:
            if last == 0:
                pass
            else:
                if not 0 <= self._col + self._dir <= last:
                    self._dir = -self._dir
                self._col += self._dir
            self._second = False
        else:
            self._side = 1 - self._side
            self._second = True
        return Decision(pan, tilt, credit_fovea="sweep", dwell=self.dwell,
                        velocity=self.velocity, note=note)
