"""Pursuit: while the head moves to moving targets and dwells on them, it follows them.

:class:`Pursuit` watches the targets of one decision and follows them once they move
(their rate in the view, or their frames seen moving in a tick). Every tick it re-reads
where they are (the server's positions, through :func:`attention.sight.sight`), fits
their aim's rate over the last ``window`` s, and sends the head a goal: the reference pose
(their mean aim, or the decision's offset from it when centring them would lose one)
predicted a tick ahead, plus each joint's braking distance from their rate at its
max_acceleration. A servo re-plans a goal written mid-move from its present velocity at
full acceleration (the driver's velocity override), so a goal that far ahead holds the
joint at their speed: faster and it must brake, slower and it accelerates. The goal is
clamped into the aim limits; the driver keeps velocity and acceleration within the
joints' caps. docs/design.md ("Pursuit") says why this law and what it costs.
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
                 replan: float = 1.0, replan_error: float = 0.005, lag_time: float = 0.5,
                 lag_window: float = 0.1, max_lag: float = 0.2, enabled: bool = True):
        if not (min_rate > 0 and window > 0 and tick > 0 and horizon > 0 and replan > 0
                and replan_error > 0 and lag_time > 0 and lag_window > 0):
            raise ValueError("pursuit tick, min_rate, window, horizon, replan, replan_error, "
                             "lag_time and lag_window must be > 0")
        self.tick = float(tick)
        self.head = head
        self.model = model
        self.positions = positions
        self.store = store
        self.min_rate = float(min_rate)
        self.window = float(window)
        self.horizon = float(horizon)
        self.replan = float(replan)
        self.replan_error = float(replan_error)
        self.lag_time = float(lag_time)
        self.lag_window = float(lag_window)
        self.max_lag = float(max_lag)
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
        self._lag = np.zeros(2)        # s the measured head runs behind the targets
        self._lag_num = np.zeros(2)    # the fit of it: mean of error x rate
        self._lag_den = np.zeros(2)    # and of rate^2
        self._follow_error = 0.0       # and how far from the path of the plan under way
        self._sent_at: float | None = None     # the plan under way: when it was sent
        # and the targets' pose and rate then (the path the plan assumes)
        self._sent_plan = (np.zeros(2), np.zeros(2))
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
        self._lag = np.zeros(2)
        self._lag_num = np.zeros(2)
        self._lag_den = np.zeros(2)
        self._follow_error = 0.0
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
        """The goal of a plan sent at ``t``: where the targets will be ``horizon`` s on, less
        each joint's braking distance from their rate, plus the measured lag, within the aim
        limits.

        Why: a joint at the targets' rate w given a goal ``w H - w^2 / 2a`` ahead to reach
        in H s cruises at w and would start braking w / a before H; the plan is renewed
        well before then (docs/design.md, "Pursuit")."""
        pose, rate = self.reference(t + self.horizon)
        a = self._accel
        lead = rate * self._lag
        return np.clip(pose - rate * np.abs(rate) / (2.0 * a) + lead, self._lo, self._hi)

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
        """This tick's part: refit the targets' rate, and send the head a new plan when the
        one under way is ``replan`` s old or the rate has changed enough to miss them
        (while following; a watch starts following when the fit finds the targets moving).
        ``reading``: the latest measured state, whose offset from the targets' pose at its
        time is the lag the next plan makes up."""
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
        if reading is not None:
            self._track_lag(reading)
        if not self._replan_due(now):
            return
        pan, tilt = self.goal(now)
        try:
            try:
                self.head.move_to(float(pan), float(tilt), duration=self.horizon)
            except LimitError:
                # Too far to make in the horizon (a first catch-up, a reversal): at the
                # caps; the next plan takes over from wherever the head then is.
                self.head.move_to(float(pan), float(tilt))
        except LimitError as exc:
            # Within the aim limits by construction: a refusal is a head file at odds with
            # the model; stop following rather than send it again every tick.
            logger.warning("pursuit goal (%.3f, %.3f) refused: %s", pan, tilt, exc)
            self.stop()
            return
        self._sent_at, self._sent_plan = now, self.reference(now)
        self.goals += 1

    def _replan_due(self, now: float) -> bool:
        """The plan under way no longer serves: there is none, the targets have left the
        path it assumed by ``replan_error``, or it would soon start braking."""
        if self._sent_at is None:
            return True
        pose, rate = self.reference(now)
        (pose_s, rate_s) = self._sent_plan
        assumed = pose_s + rate_s * (now - self._sent_at)
        brake = float(np.max(np.abs(rate_s) / self._accel))
        return bool(np.abs(pose - assumed).max() > self.replan_error + self._follow_error
                    or now - self._sent_at >= min(self.replan, self.horizon - brake)
                    - self.tick - 1e-9)

    def _track_lag(self, s: HeadReading) -> None:
        """Fit how many seconds the measured head runs behind the targets on each joint
        (a servo's following error grows with speed), over the readings while it is on
        them (not on the way there) and the reference moves; and how far it runs from the
        path of the plan under way (what a new plan costs: the servo re-plans from the
        measured horn, dropping its following error)."""
        pose, rate = self.reference(s.timestamp)
        here = np.array([s.pan.position, s.tilt.position])
        err = pose - here
        k = min(1.0, self.tick / self.lag_time)
        on = (np.abs(err) < self.lag_window) & (np.abs(rate) > self.min_rate)
        self._lag_num = np.where(on, self._lag_num + k * (err * rate - self._lag_num),
                                 self._lag_num)
        self._lag_den = np.where(on, self._lag_den + k * (rate * rate - self._lag_den),
                                 self._lag_den)
        safe = np.where(self._lag_den > 0, self._lag_den, 1.0)
        self._lag = np.clip(np.where(self._lag_den > 0, self._lag_num / safe, 0.0),
                            0.0, self.max_lag)
        if self._sent_at is not None:
            pose_s, rate_s = self._sent_plan
            off = float(np.abs(pose_s + rate_s * (s.timestamp - self._sent_at) - here).max())
            self._follow_error += k * (min(off, self.lag_window) - self._follow_error)
