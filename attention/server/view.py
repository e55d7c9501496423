"""The policy's view of the server's points at one moment.

:class:`ViewBuilder` recomputes every point's position and the pan/tilt that centres it,
lets :class:`attention.server.reach.Reach` settle which points are in reach, and builds the
:class:`attention.policies.PointView` of the reachable points with the
:class:`attention.policies.HeadState` a policy selects from. It keeps nothing between
views (the aim rates are the positions' business).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..kinematics import NO_TRANSFORM, HeadModel
from ..policies import HeadState, PointView
from .positions import PointPositions
from .reach import Reach
from .store import PointStore

__all__ = ["ViewBuilder"]


class ViewBuilder:
    """Views of ``store``'s points for ``head``."""

    def __init__(self, store: PointStore, positions: PointPositions, head: HeadModel,
                 reach: Reach):
        self.store = store
        self.positions = positions
        self.head = head
        self.reach = reach

    def aim(self, t: float) -> tuple[np.ndarray, Any, np.ndarray]:
        """Every point's xyz and aim at ``t``, and the mask of the reachable rows."""
        xyz, ok = self.positions.resolve()
        aim = self.head.aim(xyz)
        reason = aim.reason.copy()
        reason[~ok] = NO_TRANSFORM
        return xyz, aim, self.reach.update(t, reason, aim)

    def build(self, s: Any, now: float) -> tuple[PointView, HeadState] | None:
        """The view at ``now`` with the head in measured state ``s`` (``None``: nothing
        is reachable)."""
        xyz, aim, reachable = self.aim(now)
        state = HeadState(s.pan.position, s.tilt.position, s.pan.velocity, s.tilt.velocity, now)
        pan_rate, tilt_rate = self.positions.rates(now, aim.pan, aim.tilt)
        rows = np.flatnonzero(reachable)
        if len(rows) == 0:
            return None
        ids = self.store.ids
        sub = xyz[rows]
        view = PointView(
            ids=tuple(ids[i] for i in rows) if len(rows) != len(ids) else ids,
            seq=self.store.seq[rows],
            epoch=self.store.epoch[rows],
            xyz=sub,
            pan=aim.pan[rows],
            tilt=aim.tilt[rows],
            in_fovea=self.head.in_fovea(state.pan, state.tilt, sub),
            pan_rate=pan_rate[rows],
            tilt_rate=tilt_rate[rows],
        )
        return view, state
