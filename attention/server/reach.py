"""Which of the server's points are out of reach, why, and the round they rejoin.

:class:`Reach` keeps the points unreachable at the latest view with their reasons (the
sight: no pose within the joint limits holds it, no transform; or blocked by a stop the
head met: after an overload, or stalled), every point that ever was, and the blocks with
their cool-downs. Its round rules keep
the paper's fairness: a new point joins the current round (the minimum epoch of the
points not known to be unreachable), and a point that comes back into reach is lifted to
the round of the points that stayed, so no point is attended twice before every other
point was. The server never credits a point in :attr:`Reach.unreachable`.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..sight import SIGHT_REASONS
from .store import PointStore

__all__ = ["BLOCKED", "STALLED", "Reach"]

# One logger for the loop and its parts.
logger = logging.getLogger("attention.server")

# The unreachable reasons of points blocked by a stop the head met: an overload recovered
# after a stall, or a stall short of the goal on repeated moves (no overload).
BLOCKED = "blocked: overload"
STALLED = "blocked: stalled"


class Reach:
    """Reachability of ``store``'s points; ``emit(name, *args)`` reaches the listeners."""

    def __init__(self, store: PointStore, emit: Callable[..., None]):
        self.store = store
        self._emit = emit
        self.unreachable: dict[str, str] = {}     # id -> reason, while unreachable
        self.ever_unreachable: dict[str, str] = {}
        # (until, ids, joint, side, position, reason): a move's targets and, if the head
        # was stopped short, every point beyond where it stopped.
        self._blocks: list[tuple[float, frozenset[str], str | None, float, float, str]] = []

    def update(self, t: float, reason: np.ndarray, aim: Any) -> np.ndarray:
        """The reachable rows at ``t``, given each row's reason code (0: in reach; see
        :data:`attention.sight.SIGHT_REASONS`) and its ``aim`` (an
        :class:`attention.sight.Sight`: where the head would look); records and reports
        the changes and lifts the points that came back into reach to the current round."""
        reachable = reason == 0
        ids = self.store.ids
        before = self.unreachable
        now_out: dict[str, str] = {}
        for i in np.flatnonzero(~reachable):
            pid = ids[i]
            why = SIGHT_REASONS[int(reason[i])]
            now_out[pid] = why
            if before.get(pid) != why:
                self.ever_unreachable.setdefault(pid, why)
                self._emit("on_unreachable", pid, why, t)
        if self._blocks:
            blocked, reasons = self._blocked(t, ids, aim)
            blocked &= reachable
            for i in np.flatnonzero(blocked):
                pid, why = ids[i], reasons[i]
                now_out[pid] = why
                if before.get(pid) != why:
                    self.ever_unreachable.setdefault(pid, why)
                    self._emit("on_unreachable", pid, why, t)
            reachable &= ~blocked
        # A point that comes back into reach joins the current round: lift its epoch to
        # the minimum of the points that stayed reachable.
        back = [i for i, pid in ((self.store.index(p), p) for p in before)
                if i is not None and pid not in now_out]
        for row in back:
            self._emit("on_reachable", ids[row], t)
        if back:
            stayed = reachable.copy()
            stayed[back] = False
            if stayed.any():
                self.store.lift(np.array(back, dtype=np.intp), int(self.store.epoch[stayed].min()))
        self.unreachable = now_out
        return reachable

    def _blocked(self, t: float, ids: Sequence[str], aim: Any) -> tuple[np.ndarray, list[str]]:
        """The rows blocked at ``t`` and each row's reason (the first block's that holds
        it); cool-downs that ended are dropped: their points are tried again."""
        live = [b for b in self._blocks if t < b[0] - 1e-12]
        if len(live) != len(self._blocks):
            logger.info("a block's cool-down ended: its points are tried again")
            self._blocks = live
        out = np.zeros(len(ids), dtype=bool)
        reasons = [""] * len(ids)
        for _, block_ids, joint, side, position, reason in live:
            hit = np.zeros(len(ids), dtype=bool)
            if block_ids:
                hit |= np.fromiter((pid in block_ids for pid in ids), bool, len(ids))
            if joint is not None:
                angle = aim.pan if joint == "pan" else aim.tilt
                with np.errstate(invalid="ignore"):
                    hit |= side * (angle - position) > 0.0
            for i in np.flatnonzero(hit & ~out):
                reasons[i] = reason
            out |= hit
        return out, reasons

    def block(self, until: float, ids: Sequence[str], joint: str | None, side: float,
              position: float, now: float, reason: str = BLOCKED) -> None:
        """Block ``ids`` until ``until`` and, if ``joint`` is named, every point whose aim
        lies beyond ``position`` on ``side`` of it, for ``reason``; ``ids`` are reported
        unreachable now (the others at the next view)."""
        self._blocks.append((until, frozenset(ids), joint, side, position, reason))
        for pid in ids:
            if self.unreachable.get(pid) is None:
                self.unreachable[pid] = reason
                self.ever_unreachable.setdefault(pid, reason)
                self._emit("on_unreachable", pid, reason, now)

    def forget(self, ids: Sequence[str]) -> None:
        """Points removed from the store are no longer unreachable."""
        for pid in ids:
            self.unreachable.pop(pid, None)

    def join_epoch(self) -> int:
        """The current round: the minimum epoch of the points not known to be unreachable."""
        epochs = self.store.epoch
        if len(epochs) == 0:
            return 0
        if self.unreachable:
            mask = np.ones(len(epochs), dtype=bool)
            for pid in self.unreachable:
                i = self.store.index(pid)
                if i is not None:
                    mask[i] = False
            if mask.any():
                return int(epochs[mask].min())
        return int(epochs.min())
