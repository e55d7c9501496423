"""Bringing the servos to the head configuration: the handshake, the EEPROM settings it asks
for, and reading a head that is not to be changed.

The rule: EEPROM is written only with torque off and is read back to verify, and a joint
with torque on never ends up holding outside its limits (``docs/design.md``, Driver:
applying a configuration). ``check_servos`` and ``write_eeprom`` are shared with
calibration.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Protocol

from . import profile as prof
from .bus import DynamixelBus, ServoInfo
from .config import JOINTS, JointConfig
from .control_table import (
    DRIVE_REVERSE,
    DRIVE_TIME_BASED,
    DRIVE_TORQUE_ON_GOAL,
    MODE_POSITION,
    MODELS,
    Reg,
)
from .errors import EepromNotKept, ModelMismatch, NeckError, ServoTimeout
from .joints import HOLD_REMEDY, HOLD_SLACK_TICKS, Joint, check_hold
from .registers import decode_block
from .units import TICKS_PER_REV

TIME_BASED_MIN_FIRMWARE = 42          # Drive Mode bit 2 (e-manual)
SETTINGS_LENGTH = 147  # 0..146: the whole control table in one read (1.6 ms at 1 Mbps)
HOMING_OFFSET_SINGLE_TURN = 1024      # larger offsets do not take effect in Position mode
SCAN_REMEDY = "`neck scan --all-bauds`"


def check_servos(bus: DynamixelBus, joints: Mapping[str, JointConfig], *,
                 remedy: str = SCAN_REMEDY) -> dict[str, ServoInfo]:
    """Ping each joint's ID at the bus's baud: ``ServoTimeout`` (naming ``remedy``) when it
    does not answer, ``ModelMismatch`` when it is another model than configured."""
    infos = {}
    for name, j in joints.items():
        try:
            info = bus.ping(j.id)
        except ServoTimeout as e:
            raise ServoTimeout(f"the {name} servo (ID {j.id}) does not answer at {bus.baud} bps: "
                               f"check power, cable, ID and baud ({remedy})",
                               servo_id=j.id) from e
        if info.model_number != j.model_number:
            found = MODELS[info.model_number].name if info.model_number in MODELS else \
                f"model number {info.model_number}"
            raise ModelMismatch(f"the {name} servo (ID {j.id}) is a {found}, the configuration "
                                f"says {j.model}", servo_id=j.id, expected=j.model_number,
                                found=info.model_number)
        infos[name] = info
    return infos


def write_eeprom(bus: DynamixelBus, servo_id: int, values: Mapping[Reg, int], *, joint: str,
                 read_back: Callable[[], Mapping[Reg, int]],
                 torque_off: Callable[[], None] | None = None) -> Mapping[Reg, int]:
    """Write the EEPROM registers ``values`` in address order, read them back with
    ``read_back()`` and return what it read; ``EepromNotKept`` for a value the servo did not
    keep. EEPROM is locked while torque is on: ``torque_off()`` runs first, else the caller
    has turned it off. ``ValueError`` for a register that is not EEPROM, before anything."""
    table = bus.table(servo_id)
    for reg in values:
        if not table[reg].eeprom:
            raise ValueError(f"{reg.value} is not an EEPROM register")
    if torque_off is not None:
        torque_off()
    for reg in sorted(values, key=lambda r: table[r].address):
        bus.write(servo_id, reg, int(values[reg]))
    back = read_back()
    bad = {r: (back[r], int(v)) for r, v in values.items() if back[r] != int(v)}
    if bad:
        raise EepromNotKept(f"the {joint} servo (ID {servo_id}) did not keep "
                            + ", ".join(f"{r.value} = {v} (reads {b})"
                                        for r, (b, v) in bad.items()),
                            servo_id=servo_id, differences=bad)
    return back


class Holder(Protocol):
    """What the configurator needs of the joints' torque and motion (``MotionPlanner``)."""

    def torque_on(self, joints: tuple[str, ...] = ...) -> None: ...

    def torque_off(self, joints: tuple[str, ...] = ...) -> None: ...

    def torque_found(self, name: str, on: bool) -> None: ...

    def rest_at(self, name: str, ticks: int) -> None: ...


class Configurator:
    """The configuration side of a ``Neck``: the handshake, the EEPROM it asks for, and
    what was found and written (``firmware``, ``applied``). Torque goes through ``holder``."""

    def __init__(self, bus: DynamixelBus, joints: dict[str, Joint], holder: Holder):
        self._bus = bus
        self._joints = joints
        self._holder = holder
        self.firmware: dict[str, int] = {}
        self.applied: dict[str, dict[Reg, tuple[int, int]]] = {n: {} for n in JOINTS}

    def handshake(self, mode: str) -> None:
        """Both IDs answer with the configured models, and with a firmware that has the
        profile ``mode``."""
        infos = check_servos(self._bus, {n: j.cfg for n, j in self._joints.items()})
        for name, info in infos.items():
            sid = self._joints[name].cfg.id
            self.firmware[name] = info.firmware
            if mode == prof.TIME_BASED and info.firmware < TIME_BASED_MIN_FIRMWARE:
                raise NeckError(f"the {name} servo (ID {sid}) has firmware "
                                f"{info.firmware}; time-based profiles need "
                                f"{TIME_BASED_MIN_FIRMWARE} or later: set [bus] profile = "
                                f"\"velocity\" or update the firmware", servo_id=sid)

    def desired_eeprom(self, name: str, mode: str, current_drive_mode: int = 0
                       ) -> dict[Reg, int]:
        """The EEPROM values the configuration asks of joint ``name`` under ``mode``."""
        j = self._joints[name]
        # Direction is ours (units); Torque On by Goal Update would let any goal write (a
        # stop(), a hold) switch torque on behind torque_off().
        drive = current_drive_mode & ~(DRIVE_REVERSE | DRIVE_TIME_BASED | DRIVE_TORQUE_ON_GOAL)
        if mode == prof.TIME_BASED:
            drive |= DRIVE_TIME_BASED
        return {Reg.RETURN_DELAY_TIME: 0, Reg.DRIVE_MODE: drive,
                Reg.OPERATING_MODE: MODE_POSITION, Reg.VELOCITY_LIMIT: j.v_cap,
                Reg.MAX_POSITION_LIMIT: j.tick_hi, Reg.MIN_POSITION_LIMIT: j.tick_lo}

    def read_settings(self, name: str) -> dict[Reg, int]:
        """The whole control table (0..146) of joint ``name``, in one read."""
        sid = self._joints[name].cfg.id
        reply = self._bus.read_block(sid, 0, SETTINGS_LENGTH)
        return decode_block(self._bus.table(sid), 0, reply.data)

    def eeprom_differences(self, mode: str) -> dict[str, dict[Reg, tuple[int, int]]]:
        """{joint: {reg: (found, wanted)}} of every EEPROM setting that differs."""
        out = {}
        for name in JOINTS:
            found = self.read_settings(name)
            diff = self._eeprom_diff(name, mode, found)
            out[name] = {r: (found[r], v) for r, v in diff.items()}
        return out

    def apply(self, joints: tuple[str, ...], mode: str) -> None:
        """Write the EEPROM settings that differ (torque off, read back) and reset the RAM
        settings the driver relies on (Status Return Level 2, no Bus Watchdog); record the
        changes in ``applied``. A joint with torque on is refused before anything is written
        (``OutsideLimits``) when the new limits would leave it holding outside its range,
        and left limp when only the write shows it outside; one holding outside limits
        already right is brought back to the nearest limit."""
        first = {name: self._read_settings_reachable(name) for name in joints}
        for name in joints:
            found = first[name]
            if found[Reg.TORQUE_ENABLE] and self._eeprom_diff(name, mode, found):
                ticks = self._present_after_write(name, mode, found)
                if ticks is not None:
                    check_hold(self._joints[name], ticks,
                               "its torque is on, and writing the new limits would leave it "
                               "holding there, so nothing was written", HOLD_REMEDY)
        limp = []
        for k, name in enumerate(joints):
            j = self._joints[name]
            sid = j.cfg.id
            # The first read is for the check above only: the joint before this one had its
            # EEPROM written and its torque cycled since, and this one may have moved.
            found = first[name] if k == 0 else self.read_settings(name)
            if found[Reg.STATUS_RETURN_LEVEL] != 2:
                # Writes are answered only at level 2 (e-manual, Status Return Level 68).
                self._bus.write_no_reply(sid, Reg.STATUS_RETURN_LEVEL, 2)
            was_on = bool(found[Reg.TORQUE_ENABLE])
            self._holder.torque_found(name, was_on)
            diff = self._eeprom_diff(name, mode, found)
            if diff:
                found = self._write(name, found, diff, was_on)
            if found[Reg.BUS_WATCHDOG] != 0:
                # An expired or armed watchdog from an earlier session would refuse goals.
                self._bus.write(sid, Reg.BUS_WATCHDOG, 0)
            ticks = found[Reg.PRESENT_POSITION]
            self._holder.rest_at(name, ticks)
            if diff and was_on:
                if j.inside(ticks, HOLD_SLACK_TICKS):
                    self._holder.torque_on((name,))   # holds there (clamped in the slack)
                else:
                    limp.append((j, ticks))
            elif was_on and not j.inside(ticks):
                self._holder.torque_on((name,))       # its hold brings it back to a limit
        self._bus.set_return_delay_us(0.0)
        for j, ticks in limp:
            check_hold(j, ticks, "its settings were written with torque off, and in the tick "
                       "frame they make (Operating Mode, Drive Mode, Homing Offset) it lies "
                       "outside its new limits, so its torque was left off: the joint is "
                       "limp", "turn it into the range by hand, or let a command that holds "
                       "the head (`neck look`) bring it back to the nearest limit; nothing "
                       "holds it meanwhile", written=True)

    def read_unapplied(self) -> set[str]:
        """Take the head as it is: each joint's torque and position, the slowest Return
        Delay for the port's timeouts; the profile modes the servos' Drive Modes say."""
        delay = 0
        modes = set()
        for name in self._joints:
            found = self.read_settings(name)
            self._holder.torque_found(name, bool(found[Reg.TORQUE_ENABLE]))
            delay = max(delay, found[Reg.RETURN_DELAY_TIME])
            modes.add(prof.TIME_BASED if found[Reg.DRIVE_MODE] & DRIVE_TIME_BASED
                      else prof.VELOCITY_BASED)
            self._holder.rest_at(name, found[Reg.PRESENT_POSITION])
        self._bus.set_return_delay_us(2.0 * delay)  # 2 us a unit
        return modes

    # -- helpers ---------------------------------------------------------------------------

    def _write(self, name: str, found: dict[Reg, int], diff: dict[Reg, int],
               was_on: bool) -> dict[Reg, int]:
        """Write ``diff`` to joint ``name`` with torque off and read the settings back;
        torque stays off (``apply`` decides whether it comes back)."""
        sid = self._joints[name].cfg.id
        if was_on:
            self._holder.torque_off((name,))
        try:
            check = write_eeprom(self._bus, sid, diff, joint=name,
                                 read_back=lambda: self.read_settings(name))
        except BaseException:
            if was_on:
                self._torque_back_if_inside(name)
            raise
        self.applied[name] = {r: (found[r], v) for r, v in diff.items()}
        return dict(check)

    def _torque_back_if_inside(self, name: str) -> None:
        """After a failed write: torque back on (holding) only if the joint lies inside its
        limits in whatever frame it is in now; otherwise, or if that cannot be read, it
        stays off rather than be driven to a limit."""
        j = self._joints[name]
        try:
            ticks = self._bus.read(j.cfg.id, Reg.PRESENT_POSITION)
            if j.inside(ticks, HOLD_SLACK_TICKS):
                self._holder.rest_at(name, ticks)
                self._holder.torque_on((name,))
        except Exception:
            pass  # the error being raised says what went wrong

    def _present_after_write(self, name: str, mode: str, found: dict[Reg, int]) -> int | None:
        """Present Position joint ``name`` will read once its EEPROM is as the configuration
        asks (the joint not moving), or None when that cannot be known beforehand."""
        want = self.desired_eeprom(name, mode, found[Reg.DRIVE_MODE])
        if found[Reg.OPERATING_MODE] != want[Reg.OPERATING_MODE]:
            # Leaving a multi-turn mode the servo folds its turn count, and whether a Homing
            # Offset takes effect changes: read again after the write instead.
            return None
        # Present = servo-frame tick + Homing Offset; in single-turn Position mode only an
        # offset within +-1024 takes effect, and its sign does not turn with reverse
        # (e-manual). Reverse mirrors the servo-frame tick about the centre: 4096 - x.
        offset = found[Reg.HOMING_OFFSET]
        if abs(offset) > HOMING_OFFSET_SINGLE_TURN:
            offset = 0
        ticks = found[Reg.PRESENT_POSITION] - offset
        if (found[Reg.DRIVE_MODE] ^ want[Reg.DRIVE_MODE]) & DRIVE_REVERSE:
            ticks = TICKS_PER_REV - ticks
        return ticks + offset

    def _read_settings_reachable(self, name: str) -> dict[Reg, int]:
        try:
            return self.read_settings(name)
        except ServoTimeout:
            # It answered the ping: Status Return Level 0 (ping only) silences reads.
            self._bus.write_no_reply(self._joints[name].cfg.id, Reg.STATUS_RETURN_LEVEL, 2)
            return self.read_settings(name)

    def _eeprom_diff(self, name: str, mode: str, found: dict[Reg, int]) -> dict[Reg, int]:
        """The EEPROM values the configuration wants that differ from ``found``."""
        want = self.desired_eeprom(name, mode, found[Reg.DRIVE_MODE])
        return {r: v for r, v in want.items() if found[r] != v}
