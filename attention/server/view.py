"""The policy's view of the server's points at one moment.

:class:`ViewBuilder` recomputes every point's position and where to look for it
(:func:`attention.sight.sight`: the in-limits pose nearest the one that centres it), lets
:class:`attention.server.reach.Reach` settle which points are in reach, and builds the
:class:`attention.policies.PointView` of the reachable points with the
:class:`attention.policies.HeadState` a policy selects from. Every policy gets this same
view. The only thing kept between views is the sight of points that did not move (the
search at the limits is the costly part; the aim rates are the positions' business).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..kinematics import NO_TRANSFORM, HeadModel
from ..policies import HeadState, PointView
from ..sight import Sight, sight
from .positions import PointPositions
from .reach import Reach
from .store import PointStore

__all__ = ["ViewBuilder"]

_FIELDS = ("pan", "tilt", "centre_pan", "centre_tilt", "reason")


class ViewBuilder:
    """Views of ``store``'s points for ``head``."""

    def __init__(self, store: PointStore, positions: PointPositions, head: HeadModel,
                 reach: Reach):
        self.store = store
        self.positions = positions
        self.head = head
        self.reach = reach
        self._last: tuple[np.ndarray, Sight] | None = None

    def sight(self, xyz: np.ndarray) -> Sight:
        """Where to look for each point, recomputed only for the rows that moved."""
        last = self._last
        if last is None or last[0].shape != xyz.shape:
            out = sight(self.head, xyz)
        else:
            old_xyz, old = last
            same = np.all((old_xyz == xyz) | (np.isnan(old_xyz) & np.isnan(xyz)), axis=1)
            if same.all():
                out = old
            else:
                rows = np.flatnonzero(~same)
                new = sight(self.head, xyz[rows])
                cols = [getattr(old, f).copy() for f in _FIELDS]
                for col, f in zip(cols, _FIELDS):
                    col[rows] = getattr(new, f)
                out = Sight(*cols)
        self._last = (xyz.copy(), out)
        return out

    def aim(self, t: float) -> tuple[np.ndarray, Sight, np.ndarray]:
        """Every point's xyz and sight at ``t``, and the mask of the reachable rows."""
        xyz, ok = self.positions.resolve()
        seen = self.sight(xyz)
        reason = seen.reason.copy()
        reason[~ok] = NO_TRANSFORM
        return xyz, seen, self.reach.update(t, reason, seen)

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
            arrived=self.store.arrived[rows],
            xyz=sub,
            pan=aim.pan[rows],
            tilt=aim.tilt[rows],
            centre_pan=aim.centre_pan[rows],
            centre_tilt=aim.centre_tilt[rows],
            in_fovea=self.head.in_fovea(state.pan, state.tilt, sub),
            pan_rate=pan_rate[rows],
            tilt_rate=tilt_rate[rows],
        )
        return view, state
