"""The neck's moves: safe goals for both joints, the arrival they predict, torque and stop.

Owns ``NeckMotion``, the part of ``Neck`` that moves: targets checked against the joint
limits and velocity against max_velocity before anything is sent, a refused move for a
joint with a latched alert or torque off, the plan glue (each joint's present motion from
its record, ``moves.plan`` for the registers, their last range check) and one Sync Write of
profile and goal for both joints, the predicted arrival, ``wait``; torque on and off, the
hold that ``torque_on``, ``stop`` and ``rest`` write, and the motion records they keep.

It does not own the move timing formulas (``profile``), the profile registers of a
two-joint move (``moves``), the per-joint record (``joints``), the wire (``bus``) or the
watchdog re-arming before a goal (``recovery``).

Profile mode: velocity-based by default (``[bus] profile = "velocity"``). In that mode the
servo itself caps Profile Velocity at the Velocity Limit (44) we write from max_velocity, a
hardware backstop a time-based profile does not give, and it works on every firmware. Both
joints still arrive together (``moves``): the shorter move gets V and A scaled by the
distance ratio. ``profile = "time"`` writes the same t3 to both.

Moves commanded while a joint still moves: the servo re-plans from its present position and
velocity at the new Profile Acceleration, braking first when it moves away from the new goal
or too fast to stop before it (the e-manual's Velocity Override; ``profile``). The neck keeps
the predicted motion of each joint (``profile.Motion``: what it last commanded, when, from
where and at what speed), so it knows without a bus read whether a joint still moves and at
what velocity. A joint moving at the command gets its full acceleration, not one scaled to
synchronise it (``moves``): it then brakes no softer than the profile it was on and stops
within the span of where it was going and where it is sent, never past a joint limit. The
arrival returned is that of the re-planned motion, braking included. The record is the
servo's own desired trajectory (Velocity Trajectory 136), which the profile generator
continues from, so it beats a Present Velocity read (noisy, lagging, a round trip). What
could make it wrong is covered conservatively: a motion counts as ongoing until its arrival
plus the joint's timing excess, and a joint that a ``state()`` read in the last 0.5 s saw
moving after its predicted arrival counts as moving at the velocity read. ``stop()`` and
``torque_on()`` record the braking their hold goal causes (they read the state anyway).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from contextlib import contextmanager

from . import profile as prof
from . import trajectory as tr
from .config import JOINTS
from .control_table import Reg
from .errors import HardwareAlert, LimitError, NeckError, OutsideLimits, decode_hardware_error
from .joints import check_target, goal_ticks, present
from .moves import plan as plan_moves
from .moves import plan_move
from .state import NeckState

MOVE_ADDRESS = 108                    # Profile Acceleration 108, Profile Velocity 112, Goal 116
MOVE_BLOCK = struct.Struct("<IIi")    # Profile Acceleration, Profile Velocity, Goal Position
MOVE_LENGTH = MOVE_BLOCK.size         # 12 bytes, 108..119
PROFILE_MAX = 32767                   # Profile Acceleration / Velocity range


class NeckMotion:
    """Moves, torque and stop, for ``Neck`` (which provides ``bus``, ``clock``, ``config``,
    ``mode``, ``_j``, ``_caps``, ``_lock``, ``_arrival``, ``_last_traffic``, ``state``,
    ``_check_mode`` and ``_rearm_watchdog_if_needed``)."""

    def move_to(self, pan: float, tilt: float, velocity: float | None = None,
                duration: float | None = None) -> float:
        """Move both joints (rad); return the predicted arrival (absolute clock time).

        ``velocity`` (rad/s) is the peak speed of the longer move, default and maximum the
        joints' max_velocity; ``duration`` (s) asks both joints to arrive after that time.
        Anything out of range raises ``LimitError`` and nothing is sent.
        """
        with self._lock:
            return self._move_to(pan, tilt, velocity, duration)

    def _move_to(self, pan, tilt, velocity, duration) -> float:
        self._check_mode()
        targets = {"pan": check_target(self._j["pan"], pan),
                   "tilt": check_target(self._j["tilt"], tilt)}
        for name, j in self._j.items():
            flags = self.bus.alerts.get(j.cfg.id)
            if flags:
                raise HardwareAlert(f"the {name} servo (ID {j.cfg.id}) has a latched alert "
                                    f"({', '.join(decode_hardware_error(flags))}): call "
                                    f"recover()", servo_id=j.cfg.id, flags=flags, joint=name)
            if not j.torque:
                raise NeckError(f"torque is off on the {name} servo; call torque_on()",
                                servo_id=j.cfg.id)
        now = self.clock.now()
        start, goal, sign, dist, speed = {}, {}, {}, {}, {}
        for n, j in self._j.items():
            x, v, moving = present(j, now)
            g = goal_ticks(j, targets[n])
            if not moving:
                x = float(round(x))  # at rest the plan counts whole ticks
            sign[n], u = tr.heading(x, g, v)
            start[n], goal[n], dist[n] = x, g, abs(g - x)
            if moving:
                speed[n] = u
        plan = plan_moves(self.mode, self._caps, dist, speed, velocity, duration)
        regs = plan.registers
        top = prof.TIME_REGISTER_MAX if self.mode == prof.TIME_BASED else PROFILE_MAX
        for n, (a, v) in regs.items():
            # Profile registers are 0..32767, as times 0..32737 (e-manual); the plan keeps
            # them there, and this is the last line before the wire.
            if not (0 <= a <= top and 0 <= v <= top
                    and self._j[n].tick_lo <= goal[n] <= self._j[n].tick_hi):
                raise LimitError(f"{n} move registers out of range: A={a}, V={v}, "
                                 f"goal={goal[n]}", servo_id=self._j[n].cfg.id, joint=n)
        self._rearm_watchdog_if_needed(now)
        try:
            self.bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH,
                                {j.cfg.id: MOVE_BLOCK.pack(*regs[n], goal[n])
                                 for n, j in self._j.items()})
        finally:
            # Recorded even if the write failed: it may have reached the servos, and a
            # motion that did not happen only makes the next move more careful.
            for n, j in self._j.items():
                j.motion = tr.Motion(now, start[n], sign[n], plan.shapes[n])
        self._last_traffic = now
        self._arrival = now + plan.arrival_ms / 1000.0
        return self._arrival

    def predict_move_time(self, from_pose: tuple[float, float], to_pose: tuple[float, float],
                          velocity: float | None = None) -> float:
        """Seconds a move from ``from_pose`` to ``to_pose``, starting at rest, would take (no
        bus traffic). ``move_to`` returns the arrival of a move started mid-move."""
        start, goal = {}, {}
        for (name, j), a, b in zip(self._j.items(), from_pose, to_pose):
            start[name] = goal_ticks(j, check_target(j, a))
            goal[name] = goal_ticks(j, check_target(j, b))
        return self._plan(start, goal, velocity, None)[1] / 1000.0

    @property
    def arrival(self) -> float:
        """Predicted arrival time of the latest move (absolute clock time)."""
        return self._arrival

    def _plan(self, start: dict[str, int], goal: dict[str, int], velocity: float | None,
              duration: float | None) -> tuple[dict[str, tuple[int, int]], float]:
        dist = {n: abs(goal[n] - start[n]) for n in self._j}
        return plan_move(self.mode, self._caps, dist, velocity, duration)

    def wait(self, timeout: float | None = None, poll_s: float = 0.02) -> NeckState:
        """Sleep until the predicted arrival, then poll until neither joint moves."""
        deadline = None if timeout is None else self.clock.now() + timeout
        delay = self._arrival - self.clock.now()
        if delay > 0:
            self.clock.sleep(delay if deadline is None else min(delay, timeout))
        while True:
            st = self.state()
            if not st.moving and not (st.pan.moving_status & 0x02) \
                    and not (st.tilt.moving_status & 0x02):
                return st
            if deadline is not None and self.clock.now() >= deadline:
                return st
            self.clock.sleep(poll_s)

    # -- torque, stop ---------------------------------------------------------------------

    def _hold_blocks(self, names, outside: list[str] | None = None) -> dict[int, bytes]:
        """Sync Write blocks that make ``names`` hold where they are now, gently.

        ``outside`` collects the joints with torque off that lie outside their range
        (``torque_on`` brings them back once Torque Enable has held them there)."""
        self._check_mode()
        st = self.state()
        now = self.clock.now()
        blocks = {}
        for n in names:
            j = self._j[n]
            pos = st.joint(n).ticks
            x, vel, moving = present(j, now)
            if not moving:
                x, vel = float(pos), 0.0
            goal = min(max(pos, j.tick_lo), j.tick_hi)
            a, v = (j.a_cap, j.v_cap)
            if self.mode == prof.TIME_BASED:
                # A joint outside its range comes back into it: no faster than its limits.
                d = abs(goal - pos) * 2 * math.pi / 4096
                t = max(2.0, prof.move_time(d, j.cfg.max_velocity, j.cfg.max_acceleration))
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
            if not j.torque:
                # A goal written limp is not acted on: Torque Enable then holds the present
                # position (goal := present), in range or not.
                j.motion = tr.Motion.rest(now, float(pos))
                if goal != pos and outside is not None:
                    outside.append(n)
                continue
            # Outside its range the joint travels to the goal: the next move starts from
            # where it is on the way, not from the goal (a time-based profile would be
            # timed for the wrong distance). Still moving, it brakes (at full acceleration)
            # and comes back to ``goal``.
            sign, u = tr.heading(x, goal, vel)
            j.motion = tr.Motion(now, x, sign, tr.register_shape(
                self.mode, abs(goal - x), u, v, a, velocity_limit=j.v_cap))
        return blocks

    def torque_on(self, joints: tuple[str, ...] = JOINTS) -> None:
        """Hold the present position (goal := present, gentle profile), then torque on.

        A joint outside its range (turned there by hand with torque off, or its limits
        rewritten by another tool) is not left holding there: it is brought back to the
        nearest limit at its max_velocity and max_acceleration; so is one that already had
        torque on there (its hold goal is clamped to the limit). ``arrival`` says when. No
        goal outside the limits is ever sent."""
        outside: list[str] = []
        blocks = self._hold_blocks(joints, outside)
        self.bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH, blocks)
        for n in joints:
            self.bus.write(self._j[n].cfg.id, Reg.TORQUE_ENABLE, 1)
            self._j[n].torque = True
        if outside:
            # Torque Enable made them hold where they are (goal := present, e-manual, Torque
            # Enable 64), outside their limits: the hold of a joint with torque on brings
            # them back.
            self.bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH, self._hold_blocks(tuple(outside)))
        # Every joint's motion, as stop(): a joint that had torque on outside its range
        # travels back to the limit its hold goal is clamped to.
        self._arrival = max([self.clock.now()] + [j.motion.end for j in self._j.values()])

    def torque_off(self, joints: tuple[str, ...] = JOINTS) -> None:
        for n in joints:
            self.bus.write(self._j[n].cfg.id, Reg.TORQUE_ENABLE, 0)
            self._j[n].torque = False

    @contextmanager
    def torque_disabled(self, joints: tuple[str, ...] = JOINTS) -> Iterator[None]:
        """Torque off for EEPROM work; afterwards each joint's torque is as it was: one that
        had torque on gets it back with ``torque_on``, holding where it is (a hold goal at
        its present position, clamped to its limits). ``apply_configuration`` does not use
        this: it decides after its write whether torque may come back."""
        was = {n: bool(self.bus.read(self._j[n].cfg.id, Reg.TORQUE_ENABLE)) for n in joints}
        on = tuple(n for n in joints if was[n])
        if on:
            self.torque_off(on)
        try:
            yield
        finally:
            if on:
                self.torque_on(on)

    def stop(self) -> NeckState:
        """Hold the present position (goal := present). A joint still moving brakes at its
        max_acceleration and comes back there; ``arrival`` says when."""
        blocks = self._hold_blocks(JOINTS)
        self.bus.sync_write(MOVE_ADDRESS, MOVE_LENGTH, blocks)
        self._arrival = max([self.clock.now()] + [j.motion.end for j in self._j.values()])
        return self.state()

    def rest(self) -> float:
        """Go to the configured rest pose; without one, hold. Returns the arrival time."""
        if self.config.rest is None:
            self.stop()
            return self.clock.now()
        return self.move_to(*self.config.rest)
