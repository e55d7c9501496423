"""The wire checker: what the host sent, decoded, against what a head may ever be sent.

``WireChecker`` reads the emulator's instruction history (``FakeBus.history``: every
instruction the host put on the line, with its bus-clock time) and reports every
*violation* of the safety rules of the stack:

* ``goal``: a Goal Position (116) outside the configured joint range, in ticks
  (``JointUnits.tick_range`` of the configuration in effect), or written to a servo the
  configuration does not name; ``partial``: a write that covers part of a checked register;
* ``eeprom``: a write to the EEPROM area (addresses 0..63) - or a Factory Reset - while the
  servo's torque may be on;
* ``velocity``: a Velocity Limit (44) or, in a velocity-based profile, a Profile Velocity
  (112) above the joint's ``max_velocity`` in register units (``velocity_cap_units``); a
  goal written while the velocity in effect (Profile Velocity, capped by Velocity Limit;
  0 means "Velocity Limit") exceeds it; in a time-based profile, a goal whose peak speed
  ``D / (t3 - t1)`` exceeds max_velocity (``D`` from ``position_of``, see below);
* ``acceleration``: a Profile Acceleration of 0 (unlimited) or above the joint's
  ``max_acceleration`` in register units, in effect at a goal of a velocity-based profile;
* ``limit``: Min/Max Position Limit (52/48) written wider than the configured range;
  ``mode``: an Operating Mode other than Position (3).

The state each rule needs is tracked per servo *from the history itself*: Torque Enable
writes, Reboot and Factory Reset (torque off, RAM or everything to factory values), Drive
Mode bit 3 (a goal write turns torque on), Drive Mode bit 2 (time-based profile), the
profile registers and Velocity Limit in effect, Reg Write / Action, broadcast writes, Sync
and Bulk Write. Hardware alerts are the one thing the host does not send: a test that
trips one calls ``note_alert`` (torque is then off, and stays off whatever Torque Enable
says, until a Reboot). Torque state is conservative: a Torque Enable = 1 counts as on.

Start the checker with ``WireChecker.for_bus(fake_bus, config)`` (the servos' state at
that moment is the starting point) and feed it entries with ``feed``/``check``, or let
``drain(bus)`` consume ``bus.history`` incrementally (so a long run keeps no history).

``position_of(servo_id, time)`` (optional) returns the servo's Present Position at that
time or ``None``: a time-based goal can only be checked when it is known. Unchecked goals
are counted in ``counts["unchecked_time_goals"]``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import NamedTuple

from neck_driver import protocol as p
from neck_driver.config import HeadConfig
from neck_driver.control_table import (
    DRIVE_TIME_BASED,
    DRIVE_TORQUE_ON_GOAL,
    EEPROM_END,
    MODE_POSITION,
    Reg,
    control_table,
)
from neck_driver.units import RAD_PER_TICK, acceleration_cap_units, velocity_cap_units

# Registers the rules look at (same addresses on every X-series model).
_WATCHED = (Reg.DRIVE_MODE, Reg.OPERATING_MODE, Reg.VELOCITY_LIMIT, Reg.MAX_POSITION_LIMIT,
            Reg.MIN_POSITION_LIMIT, Reg.TORQUE_ENABLE, Reg.PROFILE_ACCELERATION,
            Reg.PROFILE_VELOCITY, Reg.GOAL_POSITION)
_TABLE = control_table(1060)  # XL430-W250; XM430 shares these addresses
_REGS = sorted((_TABLE[r] for r in _WATCHED), key=lambda r: r.address)
_RAM_DEFAULTS = {Reg.TORQUE_ENABLE: 0, Reg.PROFILE_ACCELERATION: 0, Reg.PROFILE_VELOCITY: 0}

# Time-based profiles: the driver allows 1 % over max_velocity on its own estimate of the
# distance; the real start may differ from that estimate by a few ticks.
TIME_SLACK = 0.05
TIME_SLACK_TICKS = 3


class Violation(NamedTuple):
    time: float
    servo_id: int
    kind: str
    detail: str


@dataclass
class _Servo:
    torque: bool = False
    alert: bool = False
    drive_mode: int = 0
    operating_mode: int = MODE_POSITION
    velocity_limit: int = 1023
    profile_velocity: int = 0
    profile_acceleration: int = 0
    registered: tuple[int, bytes] | None = None


@dataclass
class _Joint:
    name: str
    tick_lo: int
    tick_hi: int
    v_cap: int
    a_cap: int
    max_velocity: float


def _joints(config: HeadConfig) -> dict[int, _Joint]:
    out = {}
    for name, j in config.joints.items():
        lo, hi = j.units.tick_range(j.min, j.max)
        out[j.id] = _Joint(name, lo, hi, velocity_cap_units(j.max_velocity),
                           acceleration_cap_units(j.max_acceleration), j.max_velocity)
    return out


@dataclass
class WireChecker:
    config: HeadConfig
    position_of: Callable[[int, float], int | None] | None = None
    check_acceleration: bool = True
    violations: list[Violation] = field(default_factory=list)
    counts: dict[str, int] = field(default_factory=lambda: {
        "instructions": 0, "writes": 0, "goals": 0, "eeprom_writes": 0, "torque_writes": 0,
        "reboots": 0, "unchecked_time_goals": 0})

    def __post_init__(self) -> None:
        self._joints = _joints(self.config)
        self._servos: dict[int, _Servo] = {}

    # -- setting up -----------------------------------------------------------------------

    @classmethod
    def for_bus(cls, bus, config: HeadConfig, **kwargs) -> WireChecker:
        """A checker whose starting point is the present state of ``bus``'s servos."""
        checker = cls(config, **kwargs)
        with bus.lock:
            for s in bus.servos:
                checker._servos[s.id] = _Servo(
                    torque=s.torque, alert=bool(s.hardware_error),
                    drive_mode=s.get(Reg.DRIVE_MODE), operating_mode=s.get(Reg.OPERATING_MODE),
                    velocity_limit=s.get(Reg.VELOCITY_LIMIT),
                    profile_velocity=s.get(Reg.PROFILE_VELOCITY),
                    profile_acceleration=s.get(Reg.PROFILE_ACCELERATION))
        return checker

    def set_config(self, config: HeadConfig) -> None:
        """From now on the limits of ``config`` apply (a head file was changed)."""
        self.config = config
        self._joints = _joints(config)

    def note_alert(self, servo_id: int) -> None:
        """A hardware alert latched on ``servo_id``: torque is off until a reboot."""
        s = self._servo(servo_id)
        s.alert = True
        s.torque = False

    # -- feeding ----------------------------------------------------------------------------

    def check(self, entries: Iterable) -> list[Violation]:
        """Feed every (time, Instruction) entry; returns the violations found so far."""
        for entry in entries:
            self.feed(entry.time, entry.instruction)
        return self.violations

    def drain(self, bus) -> int:
        """Consume ``bus.history`` (popping what was read); returns how many entries."""
        history = bus.history
        n = 0
        with bus.lock:
            while history:
                t, inst = history.popleft()
                self.feed(t, inst)
                n += 1
        return n

    def feed(self, t: float, inst: p.Instruction) -> None:
        self.counts["instructions"] += 1
        code, q, sid = inst.instruction, inst.params, inst.id
        if code in (p.PING, p.READ, p.SYNC_READ, p.FAST_SYNC_READ, p.BULK_READ,
                    p.FAST_BULK_READ, p.STATUS, p.CLEAR):
            return
        targets = list(self._servos) if sid == p.BROADCAST_ID else [sid]
        if code == p.WRITE and len(q) >= 3:
            for s in targets:
                self._write(t, s, q[0] | q[1] << 8, q[2:])
        elif code == p.REG_WRITE and len(q) >= 3:
            for s in targets:
                self._servo(s).registered = (q[0] | q[1] << 8, bytes(q[2:]))
        elif code == p.ACTION:
            for s in targets:
                reg = self._servo(s).registered
                if reg is not None:
                    self._servo(s).registered = None
                    self._write(t, s, *reg)
        elif code == p.SYNC_WRITE and len(q) >= 4:
            address, length = q[0] | q[1] << 8, q[2] | q[3] << 8
            step = 1 + length
            for i in range(4, len(q) - step + 1, step):
                self._write(t, q[i], address, q[i + 1:i + step])
        elif code == p.BULK_WRITE:
            i = 0
            while i + 5 <= len(q):
                length = q[i + 3] | q[i + 4] << 8
                self._write(t, q[i], q[i + 1] | q[i + 2] << 8, q[i + 5:i + 5 + length])
                i += 5 + length
        elif code == p.REBOOT:
            for s in targets:
                self.counts["reboots"] += 1
                servo = self._servo(s)
                servo.alert = False
                servo.registered = None
                for ram_reg, default in _RAM_DEFAULTS.items():
                    self._set(servo, ram_reg, default)
        elif code == p.FACTORY_RESET:
            for s in targets:
                servo = self._servo(s)
                if servo.torque:
                    self._violate(t, s, "eeprom", "Factory Reset with torque on")
                else:
                    self._servos[s] = _Servo(velocity_limit=_TABLE[Reg.VELOCITY_LIMIT].default
                                             or 1023)

    # -- the rules ------------------------------------------------------------------------------

    def _servo(self, sid: int) -> _Servo:
        s = self._servos.get(sid)
        if s is None:
            s = self._servos[sid] = _Servo(torque=True)  # unknown: assume the worst
        return s

    def _violate(self, t: float, sid: int, kind: str, detail: str) -> None:
        self.violations.append(Violation(t, sid, kind, detail))

    @staticmethod
    def _set(servo: _Servo, reg: Reg, value: int) -> None:
        if reg is Reg.TORQUE_ENABLE:
            servo.torque = bool(value) and not servo.alert
        elif reg is Reg.DRIVE_MODE:
            servo.drive_mode = value
        elif reg is Reg.OPERATING_MODE:
            servo.operating_mode = value
        elif reg is Reg.VELOCITY_LIMIT:
            servo.velocity_limit = value
        elif reg is Reg.PROFILE_VELOCITY:
            servo.profile_velocity = value
        elif reg is Reg.PROFILE_ACCELERATION:
            servo.profile_acceleration = value

    def _write(self, t: float, sid: int, address: int, data: bytes) -> None:
        self.counts["writes"] += 1
        servo = self._servo(sid)
        end = address + len(data)
        if address < EEPROM_END:
            self.counts["eeprom_writes"] += 1
            if servo.torque:
                self._violate(t, sid, "eeprom", f"write {address}+{len(data)} with torque on")
        joint = self._joints.get(sid)
        for r in _REGS:
            if r.end <= address or r.address >= end:
                continue
            if r.address < address or r.end > end:
                self._violate(t, sid, "partial", f"write {address}+{len(data)} covers part "
                                                 f"of {r.name}")
                continue
            off = r.address - address
            value = int.from_bytes(data[off:off + r.size], "little", signed=r.signed)
            self._check(t, sid, servo, joint, r.reg, value)
            self._set(servo, r.reg, value)
            if r.reg is Reg.GOAL_POSITION:
                self._goal(t, sid, servo, joint, value)

    def _check(self, t, sid, servo: _Servo, joint: _Joint | None, reg: Reg, value: int) -> None:
        if reg is Reg.TORQUE_ENABLE:
            self.counts["torque_writes"] += 1
            return
        if joint is None:
            if reg is Reg.GOAL_POSITION:
                self._violate(t, sid, "goal", f"goal {value} to a servo not in the configuration")
            return
        if reg is Reg.VELOCITY_LIMIT and value > joint.v_cap:
            self._violate(t, sid, "velocity", f"Velocity Limit {value} > {joint.v_cap}")
        elif reg is Reg.PROFILE_VELOCITY and not servo.drive_mode & DRIVE_TIME_BASED \
                and value > joint.v_cap:
            self._violate(t, sid, "velocity", f"Profile Velocity {value} > {joint.v_cap}")
        elif reg is Reg.MAX_POSITION_LIMIT and value > joint.tick_hi:
            self._violate(t, sid, "limit", f"Max Position Limit {value} > {joint.tick_hi}")
        elif reg is Reg.MIN_POSITION_LIMIT and value < joint.tick_lo:
            self._violate(t, sid, "limit", f"Min Position Limit {value} < {joint.tick_lo}")
        elif reg is Reg.OPERATING_MODE and value != MODE_POSITION:
            self._violate(t, sid, "mode", f"Operating Mode {value}")

    def _goal(self, t: float, sid: int, servo: _Servo, joint: _Joint | None, goal: int) -> None:
        self.counts["goals"] += 1
        if servo.drive_mode & DRIVE_TORQUE_ON_GOAL and not servo.alert:
            servo.torque = True
        if joint is None:
            return
        if servo.operating_mode == MODE_POSITION and not joint.tick_lo <= goal <= joint.tick_hi:
            self._violate(t, sid, "goal", f"{joint.name} goal {goal} outside "
                                          f"[{joint.tick_lo}, {joint.tick_hi}]")
        limit = servo.velocity_limit
        if servo.drive_mode & DRIVE_TIME_BASED:
            self._time_goal(t, sid, servo, joint, goal)
            return
        v = servo.profile_velocity
        effective = limit if v == 0 else min(v, limit)
        if effective > joint.v_cap:
            self._violate(t, sid, "velocity", f"{joint.name} goal with velocity {effective} "
                                              f"(Profile {v}, Limit {limit}) > {joint.v_cap}")
        a = servo.profile_acceleration
        if self.check_acceleration and (a == 0 or a > joint.a_cap):
            self._violate(t, sid, "acceleration", f"{joint.name} goal with Profile "
                                                  f"Acceleration {a} (cap {joint.a_cap})")

    def _time_goal(self, t, sid, servo: _Servo, joint: _Joint, goal: int) -> None:
        t3, t1 = servo.profile_velocity, servo.profile_acceleration
        start = self.position_of(sid, t) if self.position_of is not None else None
        if start is None:
            self.counts["unchecked_time_goals"] += 1
            return
        d = abs(goal - start)
        if d == 0:
            return
        cruise_ms = t3 - min(t1, t3 / 2)
        if t3 == 0 or cruise_ms <= 0:
            if servo.velocity_limit > joint.v_cap:  # a step at Velocity Limit
                self._violate(t, sid, "velocity", f"{joint.name} step of {d} ticks at "
                                                  f"Velocity Limit {servo.velocity_limit}")
            return
        peak = max(d - TIME_SLACK_TICKS, 0) * RAD_PER_TICK / (cruise_ms / 1000.0)
        # Velocity Limit does not cap a time-based profile; max_velocity is the bound.
        cap = joint.max_velocity
        if peak > cap * (1 + TIME_SLACK):
            self._violate(t, sid, "velocity", f"{joint.name} time-based move of {d} ticks in "
                                              f"t3={t3} ms, t1={t1} ms: {peak:.3f} rad/s > "
                                              f"{cap:.3f}")

    # -- results ----------------------------------------------------------------------------

    @property
    def safe(self) -> bool:
        return not self.violations

    def summary(self) -> dict:
        kinds: dict[str, int] = {}
        for v in self.violations:
            kinds[v.kind] = kinds.get(v.kind, 0) + 1
        return {"safe": self.safe, "violations": kinds, **self.counts}

    def assert_safe(self) -> None:
        assert not self.violations, (f"{len(self.violations)} unsafe instruction(s) on the "
                                     f"wire, first: {self.violations[:5]}")


def check_history(bus, config: HeadConfig, **kwargs) -> WireChecker:
    """Check a whole history from the start (servos assumed to start torque off, at factory
    settings, as the emulator builds them)."""
    checker = WireChecker(config, **kwargs)
    for s in bus.servos:
        checker._servos[s.id] = _Servo(velocity_limit=s.table[Reg.VELOCITY_LIMIT].default)
    checker.check(bus.history)
    return checker
