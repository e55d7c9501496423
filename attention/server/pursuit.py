"""Pursuit: while the head moves to moving targets and dwells on them, it follows them.

:class:`Pursuit` watches the targets of one decision and follows them once they move
(their rate in the view, or their frames seen moving in a tick). Every tick it re-reads
where they are (the server's positions, through :func:`attention.sight.sight`), fits
their aim's rate over the last ``window`` s, and sends the head a goal: the reference pose
(their mean aim, or the decision's offset from it when centring them would lose one)
predicted a tick ahead, plus each joint's braking distance from their rate at its
max_acceleration. A servo re-plans a goal written mid-move from its present velocity at
full acceleration (the driver's velocity override), so a goal that far ahead holds the
joint at their speed: faster and it must brake, slower and it accelerates.

That needs a servo that follows its profile. One that re-plans every goal from its
lagging horn (a real one, the emulator's ``motor`` model) drops the following error its
position loop drives with at each goal, and barely moves under a goal a tick; when the
readings show the head left behind, the pursuit turns :attr:`Pursuit.sparse` and sends
plans instead: the target's rate fed forward through Profile Velocity, the measured
offset made up, renewed only when due. Goals are clamped into the aim limits; the driver
keeps velocity and acceleration within the joints' caps. docs/design.md ("Pursuit") says
why these laws and what they cost.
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
from .head import Head, HeadReading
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
                 min_rate: float = 0.01, window: float = 0.1, horizon: float = 0.5,
                 min_interval: float = 0.15, catch_time: float = 0.1,
                 replan_velocity: float = 0.03, replan_error: float = 0.005,
                 min_velocity: float = 0.03, lag_rate: float = 0.05,
                 loss_time: float = 0.5, lag_error: float = 0.02, lag_ticks: int = 8,
                 enabled: bool = True):
        if not (min_rate > 0 and window > 0 and tick > 0 and horizon > 0 and min_interval > 0
                and catch_time > 0 and replan_velocity > 0 and replan_error > 0
                and min_velocity > 0 and lag_rate > 0 and loss_time > 0 and lag_error > 0 and lag_ticks > 0):
            raise ValueError("pursuit tick, min_rate, window, horizon, min_interval, "
                             "catch_time, replan_velocity, replan_error, min_velocity, "
                             "lag_rate, loss_time, lag_error and lag_ticks must be > 0")
        self.tick = float(tick)
        self.head = head
        self.model = model
        self.positions = positions
        self.store = store
        self.min_rate = float(min_rate)
        self.window = float(window)
        self.horizon = float(horizon)
        self.min_interval = float(min_interval)
        self.catch_time = float(catch_time)
        self.replan_velocity = float(replan_velocity)
        self.replan_error = float(replan_error)
        self.min_velocity = float(min_velocity)
        self.lag_rate = float(lag_rate)
        self.loss_time = float(loss_time)
        self.lag_error = float(lag_error)
        self.lag_ticks = int(lag_ticks)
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
        self._vmax = np.array([move_time.pan_velocity, move_time.tilt_velocity])
        # Plans rather than a goal every tick, once the head was measured not following
        # the goals (a servo that re-plans from its lagging horn); a fact of the head, so
        # it outlives the targets.
        self.sparse = False
        self._slow = 0             # consecutive readings of the head left behind
        self._loss = np.zeros(2)   # the share of the targets' rate a plan loses, per joint
        self._sent_at: float | None = None     # the plan under way: when it was sent,
        self._sent_plan = (np.zeros(2), np.zeros(2))  # the targets' pose and rate then,
        self._sent_velocity = (0.0, 0)          # the lead joint's velocity, and which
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
        self._slow = 0
        self._sent_at = None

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

    def step(self, now: float, reading: HeadReading | None = None) -> None:
        """This tick's goal, sent to the head (while following; a watch starts following
        when the fit finds the targets moving): every tick, or a plan when one is due once
        the head is :attr:`sparse`. ``reading``: the latest measured state."""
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
        velocity = None
        if not self.sparse and reading is not None:
            self._check_following(reading)
        if self.sparse:
            plan = self.plan(now, reading)
            if plan is None:
                return
            (pan, tilt), velocity = plan
        else:
            pan, tilt = self.goal(now)
        try:
            self.head.move_to(float(pan), float(tilt), velocity=velocity)
        except LimitError as exc:
            # Within the aim limits by construction: a refusal is a head file at odds with
            # the model; stop following rather than send it again every tick.
            logger.warning("pursuit goal (%.3f, %.3f) refused: %s", pan, tilt, exc)
            self.stop()
            return
        self.goals += 1

    def _check_following(self, s: HeadReading) -> None:
        """Count the readings that show the head ``lag_error`` from the targets and slower
        than half their rate; ``lag_ticks`` in a row make the pursuit :attr:`sparse`. A servo that
        follows its profile never stays so (a reversal at the turns takes a few ticks); one
        that re-plans every goal from its horn, dropping the following error its position
        loop drives with, barely moves (docs/design.md, "Pursuit")."""
        pose, rate = self.reference(s.timestamp)
        v = np.array([s.pan.velocity, s.tilt.velocity])
        err = np.abs(pose - np.array([s.pan.position, s.tilt.position]))
        behind = (err > self.lag_error) & (np.abs(rate) >= self.min_rate) \
            & (np.abs(v) < 0.5 * np.abs(rate))
        self._slow = self._slow + 1 if bool(behind.any()) else 0
        if self._slow >= self.lag_ticks:
            self.sparse = True
            logger.info("pursuit: the head does not follow a goal a tick; planning ahead")

    def plan(self, now: float, reading: HeadReading | None
             ) -> tuple[np.ndarray, float] | None:
        """The goal and peak velocity of a new plan at ``now``, or ``None`` while the one
        under way still serves.

        The joint that must move faster (the lead) gets the velocity it needs: the targets'
        rate plus the measured offset made up over ``catch_time``, and a goal far enough
        ahead (``horizon`` s at it, plus its braking distance) that it cruises at that
        speed until the next plan; the other joint goes to where the targets will be then
        (the driver brings a joint at rest there with the lead). A plan is renewed when the
        lead's velocity should change by ``replan_velocity``, the other joint's targets
        left the path it assumed by ``replan_error``, or the lead nears its goal."""
        pose, rate = self.reference(now)
        if reading is not None:
            here = np.array([reading.pan.position, reading.tilt.position]) + np.array(
                [reading.pan.velocity, reading.tilt.velocity]) * (now - reading.timestamp)
        else:
            here = pose
        err = pose - here
        # Steady following only: not on the way there, nor turning round.
        moving = (np.abs(rate) > self.lag_rate) & (np.abs(err) < self.lag_error * 2.0)
        if reading is not None:
            moving &= np.array([reading.pan.velocity, reading.tilt.velocity]) * rate > 0
        if reading is not None and self._sent_at is not None:
            # The speed each plan loses (the servo drops its following error at every
            # plan) as a share of the targets' rate, integrated from the measured offset.
            share = err * np.sign(rate) / (np.maximum(np.abs(rate), self.lag_rate)
                                           * self.catch_time)
            self._loss = np.where(moving, np.clip(
                self._loss + share * (self.tick / self.loss_time), 0.0, 1.0), self._loss)
        want = rate * (1.0 + self._loss) + err / self.catch_time
        want = np.clip(want, -self._vmax, self._vmax)
        lead = int(np.argmax(np.abs(want) / self._vmax))
        other = 1 - lead
        if self._sent_at is not None:
            age = now - self._sent_at
            sent_v, sent_lead = self._sent_velocity
            assumed = self._sent_plan[0] + self._sent_plan[1] * age
            brake = abs(sent_v) / self._accel[sent_lead]
            reverse = sent_lead == lead and want[lead] * sent_v < 0 and \
                abs(want[lead]) >= self.replan_velocity
            if age < self.min_interval - 1e-9 and not reverse:
                return None
            if (sent_lead == lead and abs(want[lead] - sent_v) < self.replan_velocity
                    and abs(pose[other] - assumed[other]) < self.replan_error
                    and age < self.horizon - brake - self.tick - 1e-9):
                return None
        v = min(float(abs(want[lead])), float(self._vmax.min()))
        goal = np.empty(2)
        goal[lead] = here[lead] + want[lead] * self.horizon \
            + np.sign(want[lead]) * v * v / (2.0 * self._accel[lead])
        goal[other] = self.reference(now + self.horizon)[0][other]
        goal = np.clip(goal, self._lo, self._hi)
        self._sent_velocity = (float(want[lead]), lead)
        self._sent_at, self._sent_plan = now, (pose, rate)
        return goal, max(v, self.min_velocity)

