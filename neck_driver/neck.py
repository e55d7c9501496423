"""Neck: the pan-tilt head as two joints in SI units. What a user's code talks to.

Owns the ``Neck`` object: its construction (a ``Joint`` record per joint, the caps the
planner needs, the lock that keeps a move's plan and its bookkeeping together), ``connect``
(open, handshake, apply or read the configuration, torque, watchdog), ``close``, and the
one-round-trip ``state()``: one Sync Read of the block 122..146 of both joints, in SI units,
which also updates each joint's motion record. Above this module everything is SI.

The rest of ``Neck`` is assembled from one base per concern, each its own module:
``configure.NeckSetup`` (handshake, EEPROM write-with-verify, reading an unapplied head),
``motion.NeckMotion`` (safe moves, arrival prediction, torque, stop, rest, wait) and
``recovery.NeckRecovery`` (reboot after a latched alert, the Bus Watchdog). ``JointState``
and ``NeckState`` live in ``state``; the names callers import from here are re-exported.

It does not own wire transactions (``bus``), unit arithmetic (``units``), move timing
formulas (``profile``), the profile registers of a two-joint move (``moves``) or the file
format (``config``).
"""

from __future__ import annotations

import threading

from . import trajectory as tr
from .bus import DynamixelBus
from .clock import Clock
from .config import JOINTS, HeadConfig, default_config
from .configure import NeckSetup
from .control_table import Reg
from .joints import make_joint
from .motion import NeckMotion
from .moves import JointCaps
from .recovery import NeckRecovery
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


class Neck(NeckSetup, NeckMotion, NeckRecovery):
    """Two joints, pan and tilt, in SI units. Use ``Neck.connect``."""

    def __init__(self, bus: DynamixelBus, config: HeadConfig, *, clock: Clock | None = None):
        self.bus = bus
        self.config = config
        self.clock = clock if clock is not None else bus.clock
        self.mode = config.bus.profile
        self._j = {name: make_joint(name, config.joint(name)) for name in JOINTS}
        self._ids = tuple(self._j[n].cfg.id for n in JOINTS)
        self._caps = {n: JointCaps(n, j.cfg.id, j.cfg.max_velocity, j.cfg.max_acceleration,
                                   j.v_cap, j.a_cap, j.cfg.timing_excess_s)
                      for n, j in self._j.items()}
        self.applied: dict[str, dict[Reg, tuple[int, int]]] = {n: {} for n in JOINTS}
        self.firmware: dict[str, int] = {}
        self.watchdog_s: float | None = None
        self._mode_conflict = False
        # The bus locks each transaction; this keeps a move's plan and its bookkeeping
        # together when several threads share the neck.
        self._lock = threading.RLock()
        self._last_traffic = self.clock.now()
        self._watchdog_suspect = False  # a silence since the last check may have expired it
        self._arrival = self.clock.now()

    # -- connection ----------------------------------------------------------------------

    @classmethod
    def connect(cls, url: str, config: HeadConfig | None = None, *, clock: Clock | None = None,
                apply: bool = True, torque: bool = True, watchdog_s: float | None = None
                ) -> Neck:
        """Open ``url``, check both servos, apply the configuration and (``torque``) hold.

        ``apply=False, torque=False`` connects without changing anything (monitoring,
        diagnosis).

        Connecting never leaves a joint with torque on holding outside its range: a joint
        found outside it (turned there by hand, or torque enabled there by another tool) is
        brought back to the nearest limit at its max_velocity (``torque_on``'s hold, before
        any move of yours; ``arrival`` says when), with ``torque`` or, for a joint that
        already had torque on, with ``apply``. A joint a tick or two past a limit (a loaded
        servo resting there) gets that short correction. ``apply`` refuses a joint with
        torque on and settings to write that lies outside the new range (``OutsideLimits``,
        nothing written), and leaves one limp, its settings written, when only the write
        shows it outside (``OutsideLimits``; see ``apply_configuration``).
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
                neck._read_initial()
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

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def counters(self) -> dict[str, int]:
        return dict(self.bus.counters)

    @property
    def limits(self) -> dict[str, tuple[float, float]]:
        return {n: (j.cfg.min, j.cfg.max) for n, j in self._j.items()}

    # -- state ---------------------------------------------------------------------------

    def state(self) -> NeckState:
        """Positions, velocities, flags, load, temperature and voltage of both joints, in
        one Sync Read (or Fast Sync Read) of the contiguous block 122..146."""
        with self._lock:
            return self._state()

    def _state(self) -> NeckState:
        replies = self.bus.sync_read(self._ids, STATE_ADDRESS, STATE_LENGTH)
        now = self.clock.now()
        self._note_traffic(now)
        alerts = self.bus.alerts
        out = []
        for name in JOINTS:
            j = self._j[name]
            d = replies[j.cfg.id].data
            moving, mstatus, _pwm, load, vel, pos = STATE_HEAD.unpack_from(d, 0)
            volts, temp = STATE_TAIL.unpack_from(d, STATE_TAIL_OFFSET)
            out.append(JointState(j.units.to_rad(pos), j.units.velocity(vel), bool(moving),
                                  load_fraction(load, has_current=j.has_current,
                                                reverse=j.cfg.reverse),
                                  alerts.get(j.cfg.id, 0), float(temp), voltage_volts(volts),
                                  pos, mstatus))
            ongoing = bool(moving) or bool(mstatus & 0x02)
            j.seen = (now, ongoing, vel * tr.TICKS_PER_S_PER_VELOCITY_UNIT)
            if not ongoing:
                # At rest: the measured position is the best start of the next move.
                if now >= j.motion.end:
                    j.motion = tr.Motion.rest(now, float(pos))
        return NeckState(out[0], out[1], now)
