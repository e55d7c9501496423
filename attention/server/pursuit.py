"""Pursuit: while the head moves to moving targets and dwells on them, it follows them.

:class:`Pursuit` follows the targets of one decision whose aim poses move (their rates in
the view exceed ``min_rate``). Every tick it re-reads where the targets are (the server's
positions, seen through :func:`attention.sight.sight`), fits their aim's rate over the
last ``window`` s, and sends the head a goal: the reference pose (the targets' mean aim
plus the decision's offset from it) predicted for this tick, plus for each joint the
distance it needs to brake from the targets' rate at its max_acceleration. A servo
re-plans a goal written mid-move from its present velocity at full acceleration (the
driver's velocity override), so a goal that far ahead holds the joint at the targets'
speed: faster and it must brake, slower and it accelerates. The goal is clamped into the
aim limits; the driver keeps velocity and acceleration within the joints' caps.
docs/design.md ("Pursuit") says why this law and what it costs.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Sequence

import numpy as np

from neck_driver.errors import LimitError

from ..kinematics import HeadModel
from ..movetime import MoveTimeModel
from ..policies import PointView
from ..sight import sight
from .head import Head
from .positions import PointPositions
from .store import PointStore

__all__ = ["Pursuit"]

logger = logging.getLogger("attention.server")


class Pursuit:
    """Follows a decision's moving targets on ``head`` (see the module docstring).

    ``min_rate`` rad/s: slower targets are held still, as before pursuit; ``window`` s of
    samples fit the rate; ``enabled=False`` turns pursuit off (the head aims at the
    snapshot the policy chose from)."""

    def __init__(self, head: Head, model: HeadModel, move_time: MoveTimeModel,
                 positions: PointPositions, store: PointStore, *, tick: float,
                 min_rate: float = 0.01, window: float = 0.1, enabled: bool = True):
        if not (min_rate > 0 and window > 0 and tick > 0):
            raise ValueError("pursuit tick, min_rate and window must be > 0")
        self.tick = float(tick)
        self.head = head
        self.model = model
        self.positions = positions
        self.store = store
        self.min_rate = float(min_rate)
        self.window = float(window)
        self.enabled = bool(enabled)
        self._accel = np.array([move_time.pan_acceleration, move_time.tilt_acceleration])
        # A faster aim is a jump of a frame (a new pose set at once), not motion to follow.
        self._jump = 0.5 * min(move_time.pan_velocity, move_time.tilt_velocity)
        self._move_time = move_time
        (plo, phi), (tlo, thi) = model.aim_limits
        self._lo, self._hi = np.array([plo, tlo]), np.array([phi, thi])
        self._targets: tuple[str, ...] = ()
        self._active = False
        self._version = -1         # the positions' version at the latest sample
        self._offset = np.zeros(2)
        self._samples: deque[tuple[float, np.ndarray]] = deque()
        self._rate = np.zeros(2)
        self.goals = 0             # goals sent while following (for reports and tests)

    @property
    def active(self) -> bool:
        """The targets move and the head is sent after them."""
        return self._active

    @property
    def watching(self) -> bool:
        """Some targets are watched: followed once they move (:attr:`active`)."""
        return bool(self._targets)

    def follow(self, ids: Sequence[str], pose: tuple[float, float] | None,
               view: PointView | None, now: float) -> bool:
        """Watch the points ``ids``, centred on their mean aim when the fovea holds them all
        there, else at ``pose`` (the decision's, kept at its offset from their mean aim;
        ``None``: a hold on points already in the fovea, centred), and
        follow them when they move: at once when their rate in ``view`` says so (True),
        else from the tick their frames are seen moving (a point the view has no earlier
        aim of shows no rate)."""
        self.stop()
        if not (self.enabled and ids and view is not None):
            return False
        assert view.pan_rate is not None and view.tilt_rate is not None
        rows = [view.index(pid) for pid in ids if pid in view.ids]
        if not rows:
            return False
        rate = np.array([view.pan_rate[rows].mean(), view.tilt_rate[rows].mean()])
        if np.abs(rate).max() > self._jump:
            rate = np.zeros(2)
        aim = np.array([view.pan[rows].mean(), view.tilt[rows].mean()])
        self._targets = tuple(view.ids[i] for i in rows)
        self._offset = np.zeros(2)
        if pose is not None and not np.all(self.model.fovea_mask(
                aim[0], aim[1], view.xyz[rows], self.model.fovea_margin)):
            # Centred on their mean the fovea does not hold them all: keep the decision's
            # pose relative to them (a fixation of several points).
            self._offset = np.array(pose) - aim
        self._samples = deque([(now, aim)])
        self._version = self.positions.version
        self._rate = rate
        self._active = bool(np.abs(rate).max() >= self.min_rate)
        return self._active

    @property
    def targets(self) -> tuple[str, ...]:
        """The points followed (empty when none)."""
        return self._targets

    def stop(self) -> None:
        self._targets = ()
        self._active = False
        self._samples.clear()
        self._rate = np.zeros(2)

    # -- where the targets are --------------------------------------------------

    def _aim(self) -> np.ndarray | None:
        """The targets' mean aim pose now (``None``: none of them can be seen)."""
        rows = [r for r in (self.store.index(pid) for pid in self._targets) if r is not None]
        if not rows:
            return None
        seen = sight(self.model, self.positions.positions()[rows])
        ok = seen.reachable & np.isfinite(seen.pan) & np.isfinite(seen.tilt)
        if not ok.any():
            return None
        return np.array([seen.pan[ok].mean(), seen.tilt[ok].mean()])

    def update(self, now: float) -> bool:
        """Take this tick's aim of the targets and refit the rate; False (and no longer
        following) when they are gone or out of sight."""
        if not self._targets:
            return False
        aim = self._aim()
        if aim is None:
            self.stop()
            return False
        samples = self._samples
        if samples and now <= samples[-1][0]:
            samples[-1] = (samples[-1][0], aim)
        else:
            samples.append((now, aim))
        while len(samples) > 2 and samples[0][0] < now - self.window - 1e-9:
            samples.popleft()
        if len(samples) >= 2:
            t = np.array([s[0] for s in samples])
            x = np.array([s[1] for s in samples])
            tc = t - t.mean()
            rate = (tc[:, None] * (x - x.mean(axis=0))).sum(axis=0) / (tc * tc).sum()
            if np.abs(rate).max() > self._jump:
                # A jump: restart the fit from the new pose, moving as before.
                self._samples = deque([(now, aim)])
            else:
                self._rate = rate
        return True

    def reference(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """The pose that holds the targets at ``t`` (predicted from the latest sample and
        the rate; within the aim limits) and its rate (zero on a joint clamped still)."""
        t_last, aim = self._samples[-1]
        pose = aim + self._offset + self._rate * (t - t_last)
        inside = np.clip(pose, self._lo, self._hi)
        rate = np.where(inside == pose, self._rate, 0.0)
        return inside, rate

    def goal(self, t: float) -> np.ndarray:
        """What to send at ``t``: the reference at the next tick plus each joint's braking
        distance from the targets' rate, within the aim limits.

        Why the next tick: the goal holds until then, and a joint that re-plans to rest at
        it every tick, at full acceleration ``a``, keeps the targets' speed ``w`` when it
        accelerates for half the tick and brakes for the other half - the goal then lies
        ``w^2 / 2a + w dt + a dt^2 / 4`` ahead of the joint (docs/design.md, "Pursuit")."""
        dt = self.tick
        pose, rate = self.reference(t + dt)
        a = self._accel
        # The ripple term fades out for a joint (nearly) at rest, which must not dither.
        ripple = np.sign(rate) * np.minimum(1.0, np.abs(rate) / (a * dt)) * a * dt * dt / 4.0
        return np.clip(pose + rate * np.abs(rate) / (2.0 * a) + ripple, self._lo, self._hi)

    @property
    def ripple_velocity(self) -> float:
        """How far a followed joint's velocity swings about the targets' within a tick
        (it accelerates and brakes at full acceleration by turns): half a tick of it."""
        return 0.5 * float(self._accel.max()) * self.tick

    def intercept(self, t: float, here: Sequence[float]) -> tuple[float, float]:
        """Where the targets will be when a move from ``here`` started at ``t`` reaches
        them (a few fixed-point steps of the move-time model): the first goal."""
        mt = self._move_time
        eta = 0.0
        pose = self.reference(t)[0]
        for _ in range(4):
            pose = self.reference(t + eta)[0]
            eta = float(mt.time(here[0], here[1], pose[0], pose[1]))
        return float(pose[0]), float(pose[1])

    def move_seconds(self, here: Sequence[float], there: Sequence[float]) -> float:
        """The move-time model's seconds from ``here`` to ``there`` (from rest)."""
        return float(self._move_time.time(here[0], here[1], there[0], there[1]))

    # -- every tick -------------------------------------------------------------

    def step(self, now: float) -> None:
        """This tick's goal, sent to the head (while following; a watch starts following
        when the fit finds the targets moving)."""
        if not self._targets:
            return
        version = self.positions.version
        if not self._active and version == self._version:
            return                      # nothing moved since the latest sample
        self._version = version
        if not self.update(now):
            return
        if not self._active:
            if np.abs(self._rate).max() < self.min_rate:
                return
            self._active = True
        pan, tilt = self.goal(now)
        try:
            self.head.move_to(float(pan), float(tilt))
        except LimitError as exc:
            # Within the aim limits by construction: a refusal is a head file at odds with
            # the model; stop following rather than send it again every tick.
            logger.warning("pursuit goal (%.3f, %.3f) refused: %s", pan, tilt, exc)
            self.stop()
            return
        self.goals += 1

