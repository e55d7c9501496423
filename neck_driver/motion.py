"""The motion planner: what each joint was last commanded, and the bus writes that move it.

It keeps, per joint, the predicted motion of the latest goal (``trajectory.Motion``), the
latest state read and whether torque is on, plus the profile mode the servos run and the
predicted arrival. From these it plans moves that start at rest or mid-move (``moves.plan``)
and the holds of ``torque_on`` and ``stop``, without a bus read. The rule: no goal outside
a joint's limits, nor profile registers outside their range, is ever sent.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence

from . import profile as prof
from . import trajectory as tr
from .bus import DynamixelBus
from .clock import Clock
from .config import JOINTS
from .control_table import MS_PROFILE_ONGOING, Reg
from .errors import (
    HardwareAlert,
    LimitError,
    NeckError,
    OutsideLimits,
    TorqueOff,
    decode_hardware_error,
)
from .joints import Joint, check_target, goal_ticks
from .moves import MovePlan, plan_move
from .moves import plan as plan_moves
from .state import (
    STATE_ADDRESS,
    STATE_HEAD,
    STATE_LENGTH,
    STATE_TAIL,
    STATE_TAIL_OFFSET,
    JointState,
    NeckState,
)
from .units import load_fraction, voltage_volts
from .watchdog import Watchdog

MOVE_ADDRESS = 108                    # Profile Acceleration 108, Profile Velocity 112, Goal 116
MOVE_BLOCK = struct.Struct("<IIi")    # Profile Acceleration, Profile Velocity, Goal Position
MOVE_LENGTH = MOVE_BLOCK.size         # 12 bytes, 108..119
PROFILE_MAX = 32767                   # Profile Acceleration / Velocity range
SEEN_MOVING_S = 0.5                   # a state() read this recent that saw motion counts
HOLD_MIN_S = 2.0                      # a time-based hold brings a joint back no faster
SETTLE_S = 0.5                        # a horn may still creep this long after its arrival
CONTROL_PERIOD_S = 0.001              # the servo samples its state this often (at most)


class MotionPlanner:
    """Moves, holds and torque of the ``joints`` on ``bus``; the goal writes go through
    ``watchdog`` (re-armed before a goal after a silence)."""

    def __init__(self, bus: DynamixelBus, joints: dict[str, Joint], clock: Clock,
                 watchdog: Watchdog, mode: str):
        self._bus = bus
        self._joints = joints
        self._clock = clock
        self._watchdog = watchdog
        self.mode = mode                       # the profile mode the servos run
        self._mode_conflict = False
        self._ids = tuple(joints[n].cfg.id for n in JOINTS)
        self._caps = {n: j.caps for n, j in joints.items()}
        self._motion = {n: tr.Motion.rest(0.0, 2048.0) for n in joints}
        # the latest state read: (clock time, moving or profile ongoing, velocity tick/s)
        self._seen = {n: (-math.inf, False, 0.0) for n in joints}
        self._torque = {n: False for n in joints}
        self._arrival = clock.now()

    # -- what the planner knows -----------------------------------------------------------

    @property
    def arrival(self) -> float:
        return self._arrival

    def adopt_modes(self, found: set[str]) -> None:
        """The profile modes the servos' Drive Modes say, for a head connected without
        applying the configuration: the profile registers mean what the servos make of them
        (a velocity read as a time-based t3 would be a far faster move), and servos that
        disagree refuse every move."""
        if len(found) == 1:
            self.mode = found.pop()
        else:
            self._mode_conflict = True

    def check_mode(self) -> None:
        if self._mode_conflict:
            raise NeckError("the servos disagree on the profile mode (Drive Mode bit 2): "
                            "connect with apply=True (or `neck config --apply`) before moving")

    def torque_found(self, name: str, on: bool) -> None:
        """Torque Enable as read from the servo."""
        self._torque[name] = on

    def rest_at(self, name: str, ticks: int) -> None:
        """Joint ``name`` is at rest at ``ticks`` now (read from the servo)."""
        self._motion[name] = tr.Motion.rest(self._clock.now(), float(ticks))

    def present(self, name: str, now: float) -> tuple[float, float, bool]:
        """(position ticks, velocity tick/s, still moving) of joint ``name`` at ``now``,
        from what it was last commanded (no bus traffic). A motion counts as ongoing until
        its arrival plus the joint's timing excess; a joint a recent ``read_state`` saw
        moving after that counts as moving at the velocity read."""
        m = self._motion[name]
        if m.moves and now < m.end + self._joints[name].cfg.timing_excess_s:
            x, v = m.at(now)
            return x, v, True
        t_seen, seen_moving, v_seen = self._seen[name]
        if seen_moving and t_seen >= m.end and now - t_seen < SEEN_MOVING_S:
            # Read moving after its predicted arrival (a real servo lags its profile, or
            # something else moved it): trust the reading's velocity.
            return m.target, v_seen, True
        return m.target, 0.0, False

    # -- state -----------------------------------------------------------------------------

    def read_state(self) -> NeckState:
        """Both joints in SI units from one Sync Read of the block 122..146; a joint at rest
        starts its next move from the position read."""
        replies = self._bus.sync_read(self._ids, STATE_ADDRESS, STATE_LENGTH)
        now = self._clock.now()
        self._watchdog.note_traffic(now)
        alerts = self._bus.alerts
        out = []
        for name in JOINTS:
            j = self._joints[name]
            d = replies[j.cfg.id].data
            moving, mstatus, _pwm, load, vel, pos = STATE_HEAD.unpack_from(d, 0)
            volts, temp = STATE_TAIL.unpack_from(d, STATE_TAIL_OFFSET)
            out.append(JointState(j.units.to_rad(pos), j.units.velocity(vel), bool(moving),
                                  load_fraction(load, has_current=j.has_current,
                                                reverse=j.cfg.reverse),
                                  alerts.get(j.cfg.id, 0), float(temp), voltage_volts(volts),
                                  pos, mstatus))
            ongoing = bool(moving) or bool(mstatus & MS_PROFILE_ONGOING)
            self._seen[name] = (now, ongoing, vel * tr.TICKS_PER_S_PER_VELOCITY_UNIT)
            if not ongoing and now >= self._motion[name].end:
                self._motion[name] = tr.Motion.rest(now, float(pos))
        return NeckState(out[0], out[1], now)

    # -- moves -----------------------------------------------------------------------------

    def move(self, pan: float, tilt: float, velocity: float | None,
             duration: float | None) -> float:
        """Move both joints (rad); the predicted arrival (absolute clock time)."""
        self.check_mode()
        targets = {"pan": check_target(self._joints["pan"], pan),
                   "tilt": check_target(self._joints["tilt"], tilt)}
        for name, j in self._joints.items():
            flags = self._bus.alerts.get(j.cfg.id)
            if flags:
                raise HardwareAlert(f"the {name} servo (ID {j.cfg.id}) has a latched alert "
                                    f"({', '.join(decode_hardware_error(flags))}); its torque "
                                    f"stays off until it is rebooted", servo_id=j.cfg.id,
                                    flags=flags, joint=name)
            if not self._torque[name]:
                raise TorqueOff(f"torque is off on the {name} servo (ID {j.cfg.id}); nothing "
                                f"was sent", servo_id=j.cfg.id, joint=name)
        now = self._clock.now()
        fresh: dict[str, tuple[float, float, bool]] = {}
        spread: dict[str, float] = {}
        if self.mode == prof.TIME_BASED and any(self._may_move(n, now) for n in self._joints):
            # Refused on the prediction before anything is sent; then planned from the read.
            self._plan(targets, now, fresh, spread, velocity, duration)
            now = self._read_fresh(fresh, spread)
        start, goal, sign, plan = self._plan(targets, now, fresh, spread, velocity, duration)
        regs = plan.registers
        top = prof.TIME_REGISTER_MAX if self.mode == prof.TIME_BASED else PROFILE_MAX
        for n, (a, v) in regs.items():
            # Profile registers are 0..32767, as times 0..32737 (e-manual); the plan keeps
            # them there, and this is the last line before the wire.
            if not (0 <= a <= top and 0 <= v <= top and self._joints[n].inside(goal[n])):
                raise LimitError(f"{n} move registers out of range: A={a}, V={v}, "
                                 f"goal={goal[n]}", servo_id=self._joints[n].cfg.id, joint=n)
        self._watchdog.before_goal(now)
        try:
            self._bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH,
                                 {j.cfg.id: MOVE_BLOCK.pack(*regs[n], goal[n])
                                  for n, j in self._joints.items()})
        finally:
            # Recorded even if the write failed: it may have reached the servos, and a
            # motion that did not happen only makes the next move more careful.
            for n in self._joints:
                self._motion[n] = tr.Motion(now, start[n], sign[n], plan.shapes[n])
        self._watchdog.note_traffic(now)
        self._arrival = now + plan.arrival_ms / 1000.0
        return self._arrival

    def _plan(self, targets: dict[str, float], now: float,
              fresh: dict[str, tuple[float, float, bool]], spread: dict[str, float],
              velocity: float | None, duration: float | None
              ) -> tuple[dict[str, float], dict[str, int], dict[str, int], MovePlan]:
        """(start, goal, sign, plan) of a move to ``targets`` from the predicted state at
        ``now``, or from ``fresh`` (position, velocity, moving) where given."""
        start: dict[str, float] = {}
        goal: dict[str, int] = {}
        sign: dict[str, int] = {}
        dist: dict[str, float] = {}
        speed: dict[str, float] = {}
        for n, j in self._joints.items():
            x, v, moving = fresh[n] if n in fresh else self.present(n, now)
            g = goal_ticks(j, targets[n])
            if not moving:
                x = float(round(x))  # at rest the plan counts whole ticks
            sign[n], u = tr.heading(x, g, v)
            start[n], goal[n], dist[n] = x, g, abs(g - x)
            if moving:
                speed[n] = u
        plan = plan_moves(self.mode, self._caps, dist, speed, velocity, duration, spread)
        return start, goal, sign, plan

    def _may_move(self, name: str, now: float) -> bool:
        """Whether joint ``name`` may still be moving at ``now``: predicted moving, or its
        last motion ended less than ``SETTLE_S`` ago and no read has seen it at rest."""
        m = self._motion[name]
        return self.present(name, now)[2] or (
            m.moves and now < m.end + self._joints[name].cfg.timing_excess_s + SETTLE_S)

    def _read_fresh(self, fresh: dict[str, tuple[float, float, bool]],
                    spread: dict[str, float]) -> float:
        """Read both joints before a time-based goal that may reach them moving: the servo
        re-plans from where its horn is, and takes the acceleration from the distance it sees
        (``docs/design.md``, Driver: time-based goals sent mid-move). Fills ``fresh`` with
        each joint's (position, velocity, moving) to plan from - the prediction when the
        read agrees with it to the encoder's resolution, else the read - and ``spread`` with
        how far (ticks) the horn may be from that position when the goal arrives. Returns
        the clock time after the read."""
        t0 = self._clock.now()
        st = self.read_state()
        now = self._clock.now()
        late = 2.0 * (now - t0) + CONTROL_PERIOD_S   # the goal lands after the sample
        for n in self._joints:
            pos, v_read = float(st.joint(n).ticks), self._seen[n][2]
            x, v, moving = self.present(n, now)
            if not (abs(x - pos) <= 0.5 + 1e-6
                    and abs(v - v_read) <= 0.5 * tr.TICKS_PER_S_PER_VELOCITY_UNIT + 1e-6):
                x, v, moving = pos, v_read, v_read != 0.0
            fresh[n] = (x, v, moving)
            spread[n] = 0.5 + abs(v) * late
        return now

    def predict(self, from_pose: Sequence[float], to_pose: Sequence[float],
                velocity: float | None) -> float:
        """Seconds a move from ``from_pose`` to ``to_pose`` started at rest would take."""
        dist = {}
        for (name, j), a, b in zip(self._joints.items(), from_pose, to_pose):
            start = goal_ticks(j, check_target(j, a))
            dist[name] = abs(goal_ticks(j, check_target(j, b)) - start)
        return plan_move(self.mode, self._caps, dist, velocity, None)[1] / 1000.0

    # -- holds and torque --------------------------------------------------------------------

    def _hold_blocks(self, names: Iterable[str], outside: list[str] | None = None
                     ) -> dict[int, bytes]:
        """Sync Write blocks that make ``names`` hold where they are now, gently; the
        joints with torque off that lie outside their range go to ``outside``."""
        self.check_mode()
        st = self.read_state()
        now = self._clock.now()
        blocks = {}
        for n in names:
            j = self._joints[n]
            pos = st.joint(n).ticks
            x, vel, moving = self.present(n, now)
            if not moving:
                x, vel = float(pos), 0.0
            goal = min(max(pos, j.tick_lo), j.tick_hi)
            a, v = (j.a_cap, j.v_cap)
            if self.mode == prof.TIME_BASED:
                # A joint outside its range comes back into it: no faster than its limits.
                d = abs(goal - pos) * 2 * math.pi / 4096
                t = max(HOLD_MIN_S, prof.move_time(d, j.cfg.max_velocity,
                                                   j.cfg.max_acceleration))
                r = prof.time_profile_for_duration(d, t, j.cfg.max_acceleration)
                if r is None:
                    # The head's state, not the caller's input (exit 1, not usage).
                    raise OutsideLimits(f"the {n} joint is {d:.2f} rad outside its range: a "
                                        f"time-based profile cannot bring it back within "
                                        f"its limits; turn it into the range by hand",
                                        servo_id=j.cfg.id, joint=n,
                                        value=j.units.to_rad(pos),
                                        allowed=(j.cfg.min, j.cfg.max), ticks=pos)
                a, v = r.acceleration, r.velocity
            blocks[j.cfg.id] = MOVE_BLOCK.pack(a, v, goal)
            if not self._torque[n]:
                # A goal written limp is not acted on: Torque Enable then holds the present
                # position (goal := present), in range or not.
                self._motion[n] = tr.Motion.rest(now, float(pos))
                if goal != pos and outside is not None:
                    outside.append(n)
                continue
            # Outside its range the joint travels to the goal: the next move starts from
            # where it is on the way (a time-based profile would be timed for the wrong
            # distance from the goal). Still moving, it brakes at full acceleration and
            # comes back to ``goal``.
            sign, u = tr.heading(x, goal, vel)
            self._motion[n] = tr.Motion(now, x, sign, tr.register_shape(
                self.mode, abs(goal - x), u, v, a, velocity_limit=j.v_cap))
        return blocks

    def _settle_arrival(self) -> None:
        # Every joint's motion: a hold may bring a joint back from outside its range.
        self._arrival = max([self._clock.now()] + [m.end for m in self._motion.values()])

    def torque_on(self, joints: tuple[str, ...] = JOINTS) -> None:
        """Hold the present position (goal := present, gentle profile), then torque on; a
        joint outside its range is brought back to the nearest limit at its max_velocity
        and max_acceleration."""
        outside: list[str] = []
        self._bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH, self._hold_blocks(joints, outside))
        for n in joints:
            self._bus.write(self._joints[n].cfg.id, Reg.TORQUE_ENABLE, 1)
            self._torque[n] = True
        if outside:
            # Torque Enable made them hold where they are, outside their limits (goal :=
            # present, e-manual, Torque Enable 64): a hold with torque on brings them back.
            self._bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH, self._hold_blocks(tuple(outside)))
        self._settle_arrival()

    def torque_off(self, joints: tuple[str, ...] = JOINTS) -> None:
        for n in joints:
            self._bus.write(self._joints[n].cfg.id, Reg.TORQUE_ENABLE, 0)
            self._torque[n] = False

    def torque_off_where_on(self, joints: tuple[str, ...]) -> tuple[str, ...]:
        """Torque off on those of ``joints`` that have it on (read now); those joints."""
        on = tuple(n for n in joints
                   if self._bus.read(self._joints[n].cfg.id, Reg.TORQUE_ENABLE))
        if on:
            self.torque_off(on)
        return on

    def stop(self) -> NeckState:
        """Hold the present position; a joint still moving brakes at its max_acceleration
        and comes back there (``arrival`` says when)."""
        self._bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH, self._hold_blocks(JOINTS))
        self._settle_arrival()
        return self.read_state()
