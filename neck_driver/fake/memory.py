"""The control-table memory of one emulated servo and the rules a write must pass.

The memory is the byte image a real servo answers reads from; ``check_write`` applies the
e-manual's access rules to a write without changing anything, so that a refused write
leaves no trace. Side effects of accepted writes (torque, goals, ID) are the servo's.

Rule order inside one write (the e-manual is silent on precedence): Access (read-only,
undefined, EEPROM while torque is on), then Data Length (a register only partly covered,
as the manual's example of 2 bytes of a 4-byte item), then Data Range (the static range;
Profile Velocity / Acceleration above 32737 under a time-based profile), then Data Limit
(Goal Position outside Min/Max Position Limit in Position mode, goals beyond Velocity /
PWM / Current Limit). Any error rejects the whole write. Reads past the modelled table
(indirect addressing is not modelled) are Access Errors; reserved gaps read as 0.
"""

from __future__ import annotations

import functools
import struct

from neck_driver import protocol as p
from neck_driver.control_table import (
    DRIVE_TIME_BASED,
    EEPROM_END,
    MODE_POSITION,
    MS_FOLLOWING_ERROR,
    MS_IN_POSITION,
    MS_PROFILE_ONGOING,
    MS_PROFILE_SHIFT,
    ControlTable,
    Reg,
    Register,
    control_table,
)
from neck_driver.fake.model import Reading
from neck_driver.fake.motion import VELOCITY_UNIT

EXTENDED_RANGE = 1_048_575
TIME_PROFILE_MAX = 32737
# Registers computed from the motion at read time live at and above this address.
LIVE_FROM = 120
_LIMIT_OF = {Reg.GOAL_VELOCITY: Reg.VELOCITY_LIMIT, Reg.GOAL_PWM: Reg.PWM_LIMIT,
             Reg.GOAL_CURRENT: Reg.CURRENT_LIMIT}
_PROFILE = (Reg.PROFILE_VELOCITY, Reg.PROFILE_ACCELERATION)
_U32 = 0xFFFFFFFF
# Realtime Tick, Moving, Moving Status, Present PWM, Present Load / Current, Present
# Velocity, Present Position, Velocity Trajectory, Position Trajectory, Input Voltage,
# Temperature: addresses 120..146 (e-manual control tables of the XL430 and XM430).
_LIVE = struct.Struct("<HBBHHIIIIHB")
_LIVE_LAYOUT = ((Reg.REALTIME_TICK, 120, 2), (Reg.MOVING, 122, 1), (Reg.MOVING_STATUS, 123, 1),
                (Reg.PRESENT_PWM, 124, 2), (Reg.PRESENT_VELOCITY, 128, 4),
                (Reg.PRESENT_POSITION, 132, 4), (Reg.VELOCITY_TRAJECTORY, 136, 4),
                (Reg.POSITION_TRAJECTORY, 140, 4), (Reg.PRESENT_INPUT_VOLTAGE, 144, 2),
                (Reg.PRESENT_TEMPERATURE, 146, 1))


@functools.cache
def _layout(model_number: int) -> tuple[int, tuple[Register | None, ...]]:
    """(table end, owner register of every byte address) for a model."""
    table = control_table(model_number)
    end = max(r.end for r in table)
    owner: list[Register | None] = [None] * end
    for r in table:
        for a in range(r.address, r.end):
            owner[a] = r
    return end, tuple(owner)


class ControlMemory:
    """The bytes of one model's control table, typed access to them and the write rules."""

    def __init__(self, model_number: int, firmware: int):
        self.table: ControlTable = control_table(model_number)
        self.model = self.table.model
        self.firmware = firmware
        self.end, self._owner = _layout(model_number)
        self._r = self.table.registers
        # reg -> (address, end, signed, mask): get/set are on every packet's path.
        self._span = {reg: (r.address, r.end, r.signed, (1 << (8 * r.size)) - 1)
                      for reg, r in self._r.items()}
        self.mem = bytearray(self.end)
        self._has_load = Reg.PRESENT_LOAD in self._r
        load = self._r[Reg.PRESENT_LOAD if self._has_load else Reg.PRESENT_CURRENT]
        layout = {(r.reg, r.address, r.size) for r in self._r.values()}
        if not set(_LIVE_LAYOUT) <= layout or (load.address, load.size) != (126, 2):
            raise ValueError(f"{self.model.name}: live registers not at 120..146")
        self.factory_eeprom()
        self.ram_defaults()

    # -- typed access ---------------------------------------------------------------------
    def __contains__(self, reg: Reg) -> bool:
        return reg in self._r

    def get(self, reg: Reg) -> int:
        a, e, signed, _ = self._span[reg]
        return int.from_bytes(self.mem[a:e], "little", signed=signed)

    def set(self, reg: Reg, value: int) -> None:
        a, e, _, mask = self._span[reg]
        self.mem[a:e] = (value & mask).to_bytes(e - a, "little")

    def set_bits(self, reg: Reg, flags: int) -> None:
        self.set(reg, self.get(reg) | flags)

    def factory_eeprom(self, keep: tuple[Reg, ...] = ()) -> None:
        """EEPROM to factory values, except the registers in ``keep``."""
        kept = {reg: self.get(reg) for reg in keep}
        for r in self.table:
            if r.eeprom:
                self.set(r.reg, r.default)
        self.set(Reg.FIRMWARE_VERSION, self.firmware)
        for reg, value in kept.items():
            self.set(reg, value)

    def ram_defaults(self) -> None:
        """RAM at boot: the table's defaults; Goal PWM (and Goal Current) start at their
        limit, "Initial Value of [PWM Limit(36)]" (e-manual, Goal PWM)."""
        for r in self.table:
            if not r.eeprom:
                self.set(r.reg, r.default)
        self.set(Reg.GOAL_PWM, self.get(Reg.PWM_LIMIT))
        if Reg.GOAL_CURRENT in self._r:
            self.set(Reg.GOAL_CURRENT, self.get(Reg.CURRENT_LIMIT))

    def write_live(self, r: Reading, offset: int, t: float) -> None:
        """Write a model's reading into the live registers (Present Position ...) at ``t``;
        ``offset`` is Present Position minus the servo-frame tick."""
        vel = int(round(r.velocity / VELOCITY_UNIT))
        status = r.kind << MS_PROFILE_SHIFT
        if r.ongoing:
            status |= MS_PROFILE_ONGOING
        if r.in_position:
            status |= MS_IN_POSITION
        if r.following_error:
            status |= MS_FOLLOWING_ERROR
        # One pack for the whole block (120..146, the same layout on every X430 model);
        # the masks wrap out-of-range values as a register of that size would.
        _LIVE.pack_into(
            self.mem, LIVE_FROM, int(t * 1000) % 32768,
            int(abs(vel) > self.get(Reg.MOVING_THRESHOLD)), status & 0xFF, r.pwm & 0xFFFF,
            (r.load if self._has_load else r.current) & 0xFFFF, vel & _U32,
            (int(round(r.position)) + offset) & _U32,
            int(round(r.traj_velocity / VELOCITY_UNIT)) & _U32,
            (int(round(r.traj_position)) + offset) & _U32, r.voltage & 0xFFFF,
            r.temperature & 0xFF)

    # -- the wire's view ------------------------------------------------------------------
    def read(self, address: int, length: int) -> tuple[int, bytes | None]:
        """(error number, bytes) of a read; live registers must be refreshed before."""
        end = address + length
        if length == 0 or end > self.end:
            return p.ERR_ACCESS, None
        return 0, bytes(self.mem[address:end])

    def check_write(self, address: int, data: bytes, *, torque: bool,
                    goals_locked: bool) -> tuple[int, list[tuple[Register, int]]]:
        """Validate a write; (error number, [(register, value)]), nothing applied.

        ``torque`` locks the EEPROM area; ``goals_locked`` (an expired Bus Watchdog) makes
        goal writes Data Range Errors until the watchdog is cleared.
        """
        end = address + len(data)
        if not data:
            return p.ERR_DATA_LENGTH, []
        if end > self.end:
            return p.ERR_ACCESS, []
        owner = self._owner
        out: list[tuple[Register, int]] = []
        a = address
        while a < end:
            r = owner[a]
            if r is None or not r.writable or (torque and r.address < EEPROM_END):
                return p.ERR_ACCESS, []
            r_end = r.address + r.size
            if r.address < address or r_end > end:
                return p.ERR_DATA_LENGTH, []
            raw = data[r.address - address:r_end - address]
            value = int.from_bytes(raw, "little", signed=r.signed)
            err = self._check_value(r, value, goals_locked)
            if err:
                return err, []
            out.append((r, value))
            a = r_end
        return 0, out

    def _check_value(self, r: Register, value: int, goals_locked: bool) -> int:
        reg = r.reg
        if reg is Reg.GOAL_POSITION:
            if goals_locked:
                return p.ERR_DATA_RANGE
            if self.get(Reg.OPERATING_MODE) == MODE_POSITION:
                lo, hi = self.get(Reg.MIN_POSITION_LIMIT), self.get(Reg.MAX_POSITION_LIMIT)
                if not lo <= value <= hi:
                    return p.ERR_DATA_LIMIT
            elif abs(value) > EXTENDED_RANGE:
                return p.ERR_DATA_RANGE
            return 0
        if not r.minimum <= value <= r.maximum:
            return p.ERR_DATA_RANGE
        if reg in _PROFILE and value > TIME_PROFILE_MAX \
                and self.get(Reg.DRIVE_MODE) & DRIVE_TIME_BASED:
            return p.ERR_DATA_RANGE  # as times (ms) the range is 0 ~ 32737 (e-manual)
        if reg in _LIMIT_OF:
            if goals_locked:
                return p.ERR_DATA_RANGE
            limit = _LIMIT_OF[reg]
            if limit in self._r and abs(value) > self.get(limit):
                return p.ERR_DATA_LIMIT
        if reg is Reg.OPERATING_MODE and value not in self.model.operating_modes:
            return p.ERR_DATA_RANGE
        if reg is Reg.PROTOCOL_TYPE and value != 2:
            return p.ERR_DATA_RANGE  # Protocol 1.0 is not emulated
        return 0
