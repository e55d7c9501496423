"""Neck: the pan-tilt head as two joints in SI units; what a user's code talks to.

A facade over three parts, each the only owner of its state: the ``Watchdog`` (the Bus
Watchdog and the silences that may expire it), the ``MotionPlanner`` (each joint's motion,
torque and the predicted arrival; moves, holds, state reads) and the ``Configurator``
(handshake, EEPROM, what was applied). The lock here keeps a call's plan and bookkeeping
together when threads share the neck; ``recover`` coordinates the parts.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from contextlib import contextmanager

from .bus import DynamixelBus
from .clock import Clock
from .config import JOINTS, HeadConfig, default_config
from .configure import Configurator
from .control_table import MS_IN_POSITION, MS_PROFILE_ONGOING, Reg
from .errors import CorruptPacket, ServoTimeout
from .joints import make_joint
from .motion import MotionPlanner
from .state import JointState, NeckState
from .watchdog import Watchdog

__all__ = ["JointState", "Neck", "NeckState"]

REBOOT_TIMEOUT_S = 2.0


class Neck:
    """Two joints, pan and tilt, in SI units. Use ``Neck.connect``."""

    def __init__(self, bus: DynamixelBus, config: HeadConfig, *, clock: Clock | None = None):
        self.bus = bus
        self.config = config
        self.clock = clock if clock is not None else bus.clock
        joints = {name: make_joint(name, config.joint(name)) for name in JOINTS}
        self._joints = joints
        self._lock = threading.RLock()
        self._watchdog = Watchdog(bus, [j.cfg.id for j in joints.values()], self.clock)
        self._motion = MotionPlanner(bus, joints, self.clock, self._watchdog,
                                     config.bus.profile)
        self._setup = Configurator(bus, joints, self._motion)

    # -- connection ----------------------------------------------------------------------

    @classmethod
    def connect(cls, url: str, config: HeadConfig | None = None, *, clock: Clock | None = None,
                apply: bool = True, torque: bool = True, watchdog_s: float | None = None
                ) -> Neck:
        """Open ``url``, check both servos, apply the configuration and (``torque``) hold.

        ``apply=False, torque=False`` connects without changing anything (monitoring,
        diagnosis). The neck runs on ``clock``, by default the port's. A joint found outside
        its range is never left holding there: ``torque_on`` brings it back to the nearest
        limit; ``apply`` refuses one with torque on that the new limits would leave outside
        (``OutsideLimits``; see ``apply_configuration``).
        """
        config = config or default_config()
        bus = DynamixelBus.open(url, baud=config.bus.baud, latency_ms=config.bus.latency_ms,
                                retries=config.bus.retries)
        try:
            neck = cls(bus, config, clock=clock)
            neck.handshake()
            if apply:
                neck.apply_configuration()
            else:
                with neck._lock:
                    neck._motion.adopt_modes(neck._setup.read_unapplied())
            if torque:
                neck.torque_on()
            if watchdog_s is not None:
                neck.set_watchdog(watchdog_s)
            return neck
        except BaseException:
            bus.close()
            raise

    def close(self) -> None:
        self.bus.close()

    def __enter__(self) -> Neck:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- what the neck knows ----------------------------------------------------------------

    @property
    def mode(self) -> str:
        """The profile mode the servos run: "velocity" or "time" (Drive Mode bit 2)."""
        return self._motion.mode

    @property
    def arrival(self) -> float:
        """Predicted arrival time of the latest move (absolute clock time)."""
        return self._motion.arrival

    @property
    def applied(self) -> dict[str, dict[Reg, tuple[int, int]]]:
        """{joint: {reg: (before, after)}} of the EEPROM settings written."""
        return self._setup.applied

    @property
    def firmware(self) -> dict[str, int]:
        return self._setup.firmware

    @property
    def watchdog_s(self) -> float | None:
        """The Bus Watchdog's period, None when disarmed."""
        return self._watchdog.seconds

    @property
    def counters(self) -> dict[str, int]:
        return dict(self.bus.counters)

    @property
    def limits(self) -> dict[str, tuple[float, float]]:
        return {n: (j.cfg.min, j.cfg.max) for n, j in self._joints.items()}

    # -- configuration ----------------------------------------------------------------------

    def handshake(self) -> None:
        """Both IDs answer and their model numbers (and firmware, for time-based profiles)
        match the configuration."""
        with self._lock:
            self._setup.handshake(self.mode)

    def desired_eeprom(self, name: str, current_drive_mode: int = 0) -> dict[Reg, int]:
        """The EEPROM values the configuration asks of joint ``name``."""
        return self._setup.desired_eeprom(name, self.mode, current_drive_mode)

    def read_settings(self, name: str) -> dict[Reg, int]:
        """The whole control table (0..146) of joint ``name``, in one read."""
        with self._lock:
            return self._setup.read_settings(name)

    def eeprom_differences(self) -> dict[str, dict[Reg, tuple[int, int]]]:
        """{joint: {reg: (found, wanted)}} of every EEPROM setting that differs."""
        with self._lock:
            return self._setup.eeprom_differences(self.mode)

    def apply_configuration(self, joints: tuple[str, ...] = JOINTS) -> None:
        """Write the EEPROM settings that differ (torque off, read back to verify) and reset
        the RAM settings this driver relies on; the changes go to ``applied``.

        A joint with torque on never holds outside its limits afterwards: one the new limits
        would leave outside is refused before anything is written to either joint
        (``OutsideLimits``); one that only the write shows outside is left limp, its
        settings written (``OutsideLimits`` with ``written``); one found holding outside
        limits already right is brought back to the nearest limit (``arrival`` says when).
        """
        with self._lock:
            self._setup.apply(joints, self.mode)

    # -- state and moves --------------------------------------------------------------------

    def state(self) -> NeckState:
        """Positions, velocities, flags, load, temperature and voltage of both joints, in
        one Sync Read (or Fast Sync Read) of the contiguous block 122..146."""
        with self._lock:
            return self._motion.read_state()

    def move_to(self, pan: float, tilt: float, velocity: float | None = None,
                duration: float | None = None) -> float:
        """Move both joints (rad); return the predicted arrival (absolute clock time).

        ``velocity`` (rad/s) is the peak speed of the longer move, default and maximum the
        joints' max_velocity; ``duration`` (s) asks both joints to arrive after that time.
        Anything out of range raises ``LimitError`` and nothing is sent.
        """
        with self._lock:
            return self._motion.move(pan, tilt, velocity, duration)

    def predict_move_time(self, from_pose: tuple[float, float], to_pose: tuple[float, float],
                          velocity: float | None = None) -> float:
        """Seconds a move from ``from_pose`` to ``to_pose``, starting at rest, would take (no
        bus traffic). ``move_to`` returns the arrival of a move started mid-move."""
        with self._lock:
            return self._motion.predict(from_pose, to_pose, velocity)

    def wait(self, timeout: float | None = None, poll_s: float = 0.02) -> NeckState:
        """Sleep until the predicted arrival, then poll until neither joint moves: each has
        its profile over, the Moving flag clear, and either reports In-Position (Moving
        Status bit 0) or has not moved since the last poll. Moving clears below the Moving
        Threshold, while a real horn can still creep a dozen ticks into the firmware's
        window; a joint held short (a stop, an alert, torque off) never gets there, and
        stands still instead."""
        deadline = None if timeout is None else self.clock.now() + timeout
        delay = self.arrival - self.clock.now()
        if delay > 0:
            self.clock.sleep(delay if timeout is None else min(delay, timeout))
        last: NeckState | None = None
        while True:
            st = self.state()
            if not st.moving and not (st.pan.moving_status & MS_PROFILE_ONGOING) \
                    and not (st.tilt.moving_status & MS_PROFILE_ONGOING):
                if all(j.moving_status & MS_IN_POSITION
                       or (last is not None and j.ticks == last.joint(n).ticks)
                       for n, j in (("pan", st.pan), ("tilt", st.tilt))):
                    return st
                last = st
            else:
                last = None
            if deadline is not None and self.clock.now() >= deadline:
                return st
            self.clock.sleep(poll_s)

    def stop(self) -> NeckState:
        """Hold the present position (goal := present). A joint still moving brakes at its
        max_acceleration and comes back there; ``arrival`` says when."""
        with self._lock:
            return self._motion.stop()

    def rest(self) -> float:
        """Go to the configured rest pose; without one, hold. Returns the arrival time."""
        if self.config.rest is None:
            self.stop()
            return self.clock.now()
        return self.move_to(*self.config.rest)

    # -- torque ------------------------------------------------------------------------------

    def torque_on(self, joints: tuple[str, ...] = JOINTS) -> None:
        """Hold the present position (goal := present, gentle profile), then torque on.

        A joint outside its range (turned there by hand with torque off, or its limits
        rewritten by another tool) is brought back to the nearest limit at its max_velocity
        and max_acceleration; so is one that already had torque on there. ``arrival`` says
        when. No goal outside the limits is ever sent."""
        with self._lock:
            self._motion.torque_on(joints)

    def torque_off(self, joints: tuple[str, ...] = JOINTS) -> None:
        with self._lock:
            self._motion.torque_off(joints)

    @contextmanager
    def torque_disabled(self, joints: tuple[str, ...] = JOINTS) -> Iterator[None]:
        """Torque off for EEPROM work; afterwards a joint that had torque on gets it back
        with ``torque_on``, holding where it is (clamped to its limits)."""
        with self._lock:
            on = self._motion.torque_off_where_on(joints)
        try:
            yield
        finally:
            if on:
                self.torque_on(on)

    # -- recovery ----------------------------------------------------------------------------

    def set_watchdog(self, seconds: float | None) -> None:
        """Arm the Bus Watchdog (98): the servos stop if the host is silent this long.

        20 ms units, 1..127 (20 ms .. 2.54 s); ``None`` or 0 disarms. Needs torque on.
        """
        with self._lock:
            self._watchdog.arm(seconds)

    def recover(self, joint: str | None = None) -> dict[str, int]:
        """Reboot each joint with a latched alert (or ``joint``), re-apply the configuration
        and hold position; the watchdog is armed again. Returns {joint: flags it had}."""
        names = JOINTS if joint is None else (joint,)
        done = {}
        with self._lock:
            for n in names:
                sid = self._joints[n].cfg.id
                flags = self.bus.hardware_error(sid)
                if not flags and joint is None:
                    continue
                try:
                    self.bus.reboot(sid)
                except (ServoTimeout, CorruptPacket):
                    pass  # the status was lost, not necessarily the reboot: wait_for tells
                self.bus.wait_for(sid, REBOOT_TIMEOUT_S, self.clock)
                self.bus.alerts.pop(sid, None)
                done[n] = flags
            if done:
                self._setup.apply(tuple(done), self.mode)
                self._motion.torque_on(tuple(done))
                self._watchdog.rearm()
        return done
