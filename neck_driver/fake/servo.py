"""One emulated X-series servo: its control-table memory, access rules and instructions.

Owns: the memory image of the control table (``control_table`` gives addresses, sizes,
ranges and defaults), the rules a real servo applies to reads and writes (Access, Data
Length, Data Range and Data Limit errors, the EEPROM lock while torque is on), the
instructions addressed to one servo (ping, read, write, reg write / action, reboot, factory
reset, clear), Status Return Level, the alert flag, the hardware alerts and their latching
(overload after pushing against a hard stop, overheating, input voltage), the Bus Watchdog,
and the test hooks (``move_by_hand``, ``set_temperature``, ``set_voltage``, ``trip_alert``).

It does not own the line: framing, timing, ordering of replies to group instructions, faults
and history are ``bus``'s. Motion is ``motion.Joint``'s; this module maps registers onto it.
What each instruction does to one servo is ``instructions``' (a mixin of this class).
It never imports ``dynamixel_sdk``.

Documented choices (where the e-manual is silent or we simplify):
- Error precedence inside one write: Access (read-only, undefined, EEPROM locked), then Data
  Length (a register only partly covered; the manual's example: 2 bytes of a 4-byte item),
  then Data Range (the register's static range; Profile Velocity / Acceleration above 32737
  under a time-based profile), then Data Limit (Goal Position outside Min/Max Position
  Limit in Position mode, goals beyond Velocity/PWM/Current Limit). Any
  error rejects the whole write, as if nothing had been sent; real servos ignore such goals.
- A read touching bytes beyond the modelled table (address 147 on; indirect addressing is not
  modelled) answers Access Error; reserved gaps inside the table read as 0; a status that
  carries an error carries no data.
- Torque Enable 0 -> 1 sets Goal Position to Present Position, so enabling never jumps.
  Writing Torque Enable 1 while an alert is latched is accepted but torque stays off (the
  alert bit of that status tells why). Torque off freezes the horn where it is.
- Hardware conditions latch (torque off, Hardware Error Status bit, alert bit in every
  status) only when their Shutdown bit is set; ``trip_alert`` forces them regardless.
  Overload trips after ``overload_time`` (default 2 s) of continuous pushing against a stop.
- Bus Watchdog expiry holds the present position at once; the register then reads -1 and
  goal writes answer Data Range Error until 0 is written.
- ID and Baud Rate changes take effect after the status reply (it comes from the old ID at
  the old rate); a new Status Return Level already decides whether its own write is answered.
- Min/Max Position Limit bound the Goal Position value as written (Homing Offset included).
"""

from __future__ import annotations

import functools
import math
import threading
from collections.abc import Callable

from neck_driver import protocol as p
from neck_driver.clock import RealClock
from neck_driver.control_table import (
    BAUD_CODES,
    BAUD_RATES,
    DRIVE_REVERSE,
    DRIVE_TIME_BASED,
    DRIVE_TORQUE_ON_GOAL,
    EEPROM_END,
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    MODE_CURRENT_POSITION,
    MODE_EXTENDED_POSITION,
    MODE_POSITION,
    MODELS,
    MS_FOLLOWING_ERROR,
    MS_IN_POSITION,
    MS_PROFILE_ONGOING,
    MS_PROFILE_SHIFT,
    Reg,
    Register,
    control_table,
    model_by_name,
)
from neck_driver.fake.instructions import ServoInstructions
from neck_driver.fake.motion import (
    TICKS_PER_REV,
    VELOCITY_UNIT,
    Joint,
    Trajectory,
    rad_to_ticks,
    time_profile,
    velocity_profile,
)

_POSITION_MODES = (MODE_POSITION, MODE_EXTENDED_POSITION, MODE_CURRENT_POSITION)
_EXTENDED_RANGE = 1_048_575
_GOALS = (Reg.GOAL_POSITION, Reg.GOAL_VELOCITY, Reg.GOAL_PWM, Reg.GOAL_CURRENT)
_LIMIT_OF = {Reg.GOAL_VELOCITY: Reg.VELOCITY_LIMIT, Reg.GOAL_PWM: Reg.PWM_LIMIT,
             Reg.GOAL_CURRENT: Reg.CURRENT_LIMIT}
_PROFILE = (Reg.PROFILE_VELOCITY, Reg.PROFILE_ACCELERATION)
_TIME_PROFILE_MAX = 32737
# Registers computed from the motion at read time live at and above this address.
_LIVE_FROM = 120


class ServoFault(RuntimeError):
    """A test hook was used in a state where a real servo would not allow it."""


def _locked(method):
    """Test hooks run under the bus lock: a serving thread may be inside the servo."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self.lock:
            return method(self, *args, **kwargs)
    return wrapper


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


class EmulatedServo(ServoInstructions):
    """The model of one X-series servo.

    ``model`` is a name (``xl430-w250``, ``xm430-w350``, ``xm430-w210``) or a model number.
    ``baud`` (bps), ``return_delay`` (Return Delay Time register, 2 us units; None keeps the
    factory 250) and ``registers`` (Reg -> value, applied after the factory defaults) are
    its configuration. ``stops`` are mechanical hard stops in radians from the centre tick
    2048, in the horn's physical frame (they do not turn with Drive Mode reverse).
    ``position`` is where the horn starts, in physical ticks (default the centre).
    """

    def __init__(self, servo_id: int, model: str | int = "xl430-w250", *, baud: int = 1_000_000,
                 stops: tuple[float, float] | None = None, return_delay: int | None = None,
                 firmware: int = 48, position: float = 2048.0, temperature: int = 30,
                 overload_time: float = 2.0, registers: dict[Reg, int] | None = None,
                 clock=None):
        info = MODELS[model] if isinstance(model, int) else model_by_name(model)
        if not 0 <= servo_id <= p.MAX_ID:
            raise ValueError(f"servo id {servo_id} outside 0..{p.MAX_ID}")
        if baud not in BAUD_CODES:
            raise ValueError(f"baud {baud} is not a Dynamixel rate: {sorted(BAUD_CODES)}")
        self.model = info
        self.table = control_table(info.number)
        self._end, self._owner = _layout(info.number)
        self._r = self.table.registers
        self.clock = clock if clock is not None else RealClock()
        self.lock = threading.RLock()  # replaced by the bus's lock when attached
        self.firmware = firmware
        self.overload_time = float(overload_time)
        self.temperature = int(temperature)
        self.voltage = self.table[Reg.PRESENT_INPUT_VOLTAGE].default
        self.mem = bytearray(self._end)
        self.on_goal: Callable[[float, int, int], None] | None = None  # set by the bus
        self._pending_id: int | None = None
        self._pending_baud: int | None = None
        self._registered: tuple[int, bytes] | None = None
        self._wd_expired = False
        self._last_comm = 0.0
        self._t = 0.0
        self._turns = 0  # whole turns dropped from the count by Clear / reboot (servo frame)
        self._stops_phys = self._stop_ticks(stops)
        self._factory_eeprom()
        self._ram_defaults()
        self._set(Reg.ID, servo_id)
        self._set(Reg.BAUD_RATE, BAUD_CODES[baud])
        if return_delay is not None:
            self._set(Reg.RETURN_DELAY_TIME, return_delay)
        for reg, value in (registers or {}).items():
            self._set(reg, value)
        self._sync_cache()
        lo, hi = self._bounds()
        self.joint = Joint(self._to_servo(position), lo, hi)
        self._set(Reg.GOAL_POSITION, self._present_ticks(self._t))

    # ------------------------------------------------------------------ registers
    def _get(self, reg: Reg) -> int:
        r = self._r[reg]
        return int.from_bytes(self.mem[r.address:r.end], "little", signed=r.signed)

    def _set(self, reg: Reg, value: int) -> None:
        r = self._r[reg]
        self.mem[r.address:r.end] = (value & ((1 << (8 * r.size)) - 1)).to_bytes(r.size, "little")

    @_locked
    def get(self, reg: Reg) -> int:
        """The register's value as the servo would answer it now (test convenience)."""
        t = self.clock.now()
        self.sync(t)
        self._refresh(t)
        return self._get(reg)

    @_locked
    def set(self, reg: Reg, value: int) -> None:
        """Poke a register without access rules (test setup; side effects are not run)."""
        self._set(reg, value)
        self._sync_cache()

    def _factory_eeprom(self, keep: tuple[Reg, ...] = ()) -> None:
        kept = {reg: self._get(reg) for reg in keep}
        for r in self.table:
            if r.eeprom:
                self._set(r.reg, r.default)
        self._set(Reg.FIRMWARE_VERSION, self.firmware)
        for reg, value in kept.items():
            self._set(reg, value)

    def _ram_defaults(self) -> None:
        for r in self.table:
            if not r.eeprom:
                self._set(r.reg, r.default)
        self._registered = None
        self._wd_expired = False

    def _sync_cache(self) -> None:
        """Cache what the hot path reads on every packet."""
        self.id = self._get(Reg.ID)
        self.secondary_id = self._get(Reg.SECONDARY_ID)
        self.baud = BAUD_RATES.get(self._get(Reg.BAUD_RATE), 0)
        self.return_delay = self._get(Reg.RETURN_DELAY_TIME) * 2e-6  # seconds
        self.status_level = self._get(Reg.STATUS_RETURN_LEVEL)

    # ------------------------------------------------------------------ frames
    @staticmethod
    def _stop_ticks(stops) -> tuple[float, float]:
        if stops is None:
            return -math.inf, math.inf
        lo, hi = stops
        if not lo < hi:
            raise ValueError(f"hard stops need lo < hi, got {stops}")
        return rad_to_ticks(lo), rad_to_ticks(hi)

    @property
    def reverse(self) -> bool:
        return bool(self._get(Reg.DRIVE_MODE) & DRIVE_REVERSE)

    def _to_servo(self, x: float) -> float:
        # Reverse mode mirrors the direction about the centre tick (2048 stays 2048).
        return TICKS_PER_REV - x if self.reverse else x

    def _bounds(self) -> tuple[float, float]:
        lo, hi = self._stops_phys
        return (self._to_servo(hi), self._to_servo(lo)) if self.reverse else (lo, hi)

    def _offset(self) -> int:
        """Present Position minus the joint's servo-frame tick."""
        off = self._get(Reg.HOMING_OFFSET)
        # In single-turn Position mode only offsets within +-1024 take effect (e-manual).
        if self._get(Reg.OPERATING_MODE) == MODE_POSITION and abs(off) > 1024:
            off = 0
        return off - self._turns

    def _rest_physical(self) -> float:
        return self._to_servo(self.joint.traj.target)

    def _place(self, physical: float) -> None:
        """Re-express a resting horn in the (possibly new) servo frame and stops."""
        self.joint.traj = Trajectory.hold(self._t, self._to_servo(physical))
        self.joint.set_bounds(*self._bounds())

    def _present_ticks(self, t: float) -> int:
        return int(round(self.joint.state(t)[0])) + self._offset()

    @property
    @_locked
    def physical_position(self) -> float:
        """Where the horn is now, in physical ticks (centre 2048), whatever Drive Mode says."""
        t = self.clock.now()
        self.sync(t)
        return self._to_servo(self.joint.state(t)[0])

    @property
    def torque(self) -> bool:
        return self.joint.torque

    @property
    def hardware_error(self) -> int:
        return self.mem[self._r[Reg.HARDWARE_ERROR_STATUS].address]

    @property
    @_locked
    def pushing_since(self) -> float | None:
        """Clock time at which the horn met the hard stop it is pushing against, if any."""
        self.sync(self.clock.now())
        return self.joint.push[0] if self.joint.push is not None else None

    @property
    def arrival_time(self) -> float:
        """Clock time at which the present profile ends (for checking predicted move times)."""
        return self.joint.arrival

    # ------------------------------------------------------------------ time
    def sync(self, t: float) -> None:
        """Bring hardware events (stops, overload, watchdog) up to time ``t``."""
        t = max(t, self._t)
        while True:
            te, kind = self._next_event()
            if te is None or te > t:
                break
            if kind == "stop":
                self.joint.advance(te)
            elif kind == "overload":
                self._latch(HW_OVERLOAD, te)
            else:
                self._wd_expired = True
                self._set(Reg.BUS_WATCHDOG, -1)
                self.joint.hold(te)
        self._t = t

    def _next_event(self) -> tuple[float | None, str]:
        best: tuple[float | None, str] = (self.joint.next_event(), "stop")
        if self.joint.push is not None and self._get(Reg.SHUTDOWN) & HW_OVERLOAD:
            te = self.joint.push[0] + self.overload_time
            if best[0] is None or te < best[0]:
                best = (te, "overload")
        wd = self._get(Reg.BUS_WATCHDOG)
        if self.joint.torque and wd > 0 and not self._wd_expired:
            te = self._last_comm + wd * 0.020
            if best[0] is None or te < best[0]:
                best = (te, "watchdog")
        return best

    def _latch(self, flags: int, t: float) -> None:
        a = self._r[Reg.HARDWARE_ERROR_STATUS].address
        self.mem[a] |= flags
        self.joint.release(t)
        self._set(Reg.TORQUE_ENABLE, 0)

    def _refresh(self, t: float) -> None:
        """Write the live registers (position, velocity, load, ...) for a read at ``t``."""
        j = self.joint
        x, v = j.state(t)
        tx, tv = j.traj.at(t)
        vel = int(round(v / VELOCITY_UNIT))
        push = j.push_direction()
        if push:
            load = 1000 * push
        elif j.profile_ongoing(t):
            load = 30 if v >= 0 else -30
        else:
            load = 0
        self._set(Reg.PRESENT_POSITION, int(round(x)) + self._offset())
        self._set(Reg.PRESENT_VELOCITY, vel)
        self._set(Reg.POSITION_TRAJECTORY, int(round(tx)) + self._offset())
        self._set(Reg.VELOCITY_TRAJECTORY, int(round(tv / VELOCITY_UNIT)))
        self._set(Reg.PRESENT_PWM, int(load * 0.885))
        if Reg.PRESENT_LOAD in self._r:
            self._set(Reg.PRESENT_LOAD, load)
        if Reg.PRESENT_CURRENT in self._r:
            self._set(Reg.PRESENT_CURRENT, load * self._get(Reg.CURRENT_LIMIT) // 1000)
        self._set(Reg.MOVING, int(abs(vel) > self._get(Reg.MOVING_THRESHOLD)))
        ongoing = j.profile_ongoing(t)
        status = (j.traj.kind << MS_PROFILE_SHIFT) if j.torque else 0
        if ongoing:
            status |= MS_PROFILE_ONGOING
        elif j.torque and not push:
            status |= MS_IN_POSITION
        if push:
            status |= MS_FOLLOWING_ERROR
        self._set(Reg.MOVING_STATUS, status)
        self._set(Reg.REALTIME_TICK, int(t * 1000) % 32768)
        self._set(Reg.PRESENT_INPUT_VOLTAGE, self.voltage)
        self._set(Reg.PRESENT_TEMPERATURE, self.temperature)

    # ------------------------------------------------------------------ reads/writes
    def read_block(self, address: int, length: int, t: float) -> tuple[int, bytes | None]:
        """(error number, data) for a read of ``length`` bytes at ``address``."""
        end = address + length
        if length == 0 or end > self._end:
            return p.ERR_ACCESS, None
        if end > _LIVE_FROM:
            self._refresh(t)
        return 0, bytes(self.mem[address:end])

    def check_write(self, address: int, data: bytes) -> tuple[int, list[tuple[Register, int]]]:
        """Validate a write; (error number, [(register, value)]) -- nothing is applied."""
        end = address + len(data)
        if not data:
            return p.ERR_DATA_LENGTH, []
        if end > self._end:
            return p.ERR_ACCESS, []
        owner = self._owner
        torque = self.joint.torque
        out: list[tuple[Register, int]] = []
        a = address
        while a < end:
            r = owner[a]
            if r is None or not r.writable or (torque and r.address < EEPROM_END):
                return p.ERR_ACCESS, []
            if r.address < address or r.end > end:
                return p.ERR_DATA_LENGTH, []
            raw = data[r.address - address:r.end - address]
            value = int.from_bytes(raw, "little", signed=r.signed)
            err = self._check_value(r, value)
            if err:
                return err, []
            out.append((r, value))
            a = r.end
        return 0, out

    def _check_value(self, r: Register, value: int) -> int:
        reg = r.reg
        if reg is Reg.GOAL_POSITION:
            if self._wd_expired:
                return p.ERR_DATA_RANGE
            mode = self._get(Reg.OPERATING_MODE)
            if mode == MODE_POSITION:
                lo, hi = self._get(Reg.MIN_POSITION_LIMIT), self._get(Reg.MAX_POSITION_LIMIT)
                if not lo <= value <= hi:
                    return p.ERR_DATA_LIMIT
            elif abs(value) > _EXTENDED_RANGE:
                return p.ERR_DATA_RANGE
            return 0
        if not r.minimum <= value <= r.maximum:
            return p.ERR_DATA_RANGE
        if reg in _PROFILE and value > _TIME_PROFILE_MAX \
                and self._get(Reg.DRIVE_MODE) & DRIVE_TIME_BASED:
            return p.ERR_DATA_RANGE  # as times (ms) the range is 0 ~ 32737 (e-manual)
        if reg in _LIMIT_OF:
            if self._wd_expired:
                return p.ERR_DATA_RANGE
            limit = _LIMIT_OF[reg]
            if limit in self._r and abs(value) > self._get(limit):
                return p.ERR_DATA_LIMIT
        if reg is Reg.OPERATING_MODE and value not in self.model.operating_modes:
            return p.ERR_DATA_RANGE
        if reg is Reg.PROTOCOL_TYPE and value != 2:
            return p.ERR_DATA_RANGE  # Protocol 1.0 is not emulated
        return 0

    def write_block(self, address: int, data: bytes, t: float) -> int:
        """Validate and apply a write at time ``t``; the error number (0 = applied)."""
        err, items = self.check_write(address, data)
        if err:
            return err
        for r, value in items:
            self._apply(r.reg, value, t)
        return 0

    def _apply(self, reg: Reg, value: int, t: float) -> None:
        if reg is Reg.TORQUE_ENABLE:
            if value and not self.joint.torque:
                if self.hardware_error:
                    return
                self.joint.hold(t)
                self._set(Reg.GOAL_POSITION, self._present_ticks(t))
                self._last_comm = t
            elif not value and self.joint.torque:
                self.joint.release(t)
            self._set(reg, value)
            return
        if reg is Reg.ID:
            self._pending_id = value  # takes effect after the status reply
        elif reg is Reg.BAUD_RATE:
            self._pending_baud = value
        elif reg is Reg.BUS_WATCHDOG:
            if value == 0:
                self._wd_expired = False
            self._last_comm = t
        elif reg is Reg.DRIVE_MODE:
            physical = self._rest_physical()  # EEPROM: torque is off, the horn rests
            self._set(reg, value)
            self._place(physical)
            return
        self._set(reg, value)
        if reg is Reg.GOAL_POSITION:
            if self.on_goal is not None:
                self.on_goal(t, self.id, value)
            self._goal_moved(value, t)
        elif reg in (Reg.STATUS_RETURN_LEVEL, Reg.RETURN_DELAY_TIME, Reg.SECONDARY_ID):
            self._sync_cache()

    def _goal_moved(self, goal: int, t: float) -> None:
        if not self.joint.torque and self._get(Reg.DRIVE_MODE) & DRIVE_TORQUE_ON_GOAL \
                and not self.hardware_error:
            self.joint.hold(t)
            self._set(Reg.TORQUE_ENABLE, 1)
            self._last_comm = t
        if not self.joint.torque or self._get(Reg.OPERATING_MODE) not in _POSITION_MODES:
            return  # stored; a real servo moves only with torque on in a position mode
        v, a = self._get(Reg.PROFILE_VELOCITY), self._get(Reg.PROFILE_ACCELERATION)
        limit = self._get(Reg.VELOCITY_LIMIT)
        if self._get(Reg.DRIVE_MODE) & DRIVE_TIME_BASED:
            profile = time_profile(v, a, limit)
        else:
            profile = velocity_profile(v, a, limit)
        self.joint.move_to(t, goal - self._offset(), profile)

    def touch(self, t: float) -> None:
        """A packet for this servo arrived at ``t`` (what the Bus Watchdog watches)."""
        self._last_comm = t

    def commit(self) -> None:
        """Let ID and Baud Rate changes take effect (called after the status reply)."""
        if self._pending_id is not None or self._pending_baud is not None:
            self._pending_id = self._pending_baud = None
            self._sync_cache()

    # ------------------------------------------------------------------ test hooks
    @_locked
    def move_by_hand(self, ticks: float = 0.0, *, to: float | None = None) -> int:
        """Turn the horn by hand (torque off only): by ``ticks`` physical ticks (positive is
        the servo's normal positive direction), or ``to`` a physical tick. Hard stops bound
        it. Returns the Present Position the servo now reports."""
        t = self.clock.now()
        self.sync(t)
        if self.joint.torque:
            raise ServoFault(f"servo {self.id}: torque is on; the horn cannot be moved by hand")
        x_phys = self._to_servo(self.joint.state(t)[0])
        target = x_phys + ticks if to is None else float(to)
        delta = self._to_servo(target) - self._to_servo(x_phys)
        self.joint.nudge(delta)
        return self._present_ticks(t)

    @_locked
    def set_temperature(self, celsius: int) -> None:
        """Set Present Temperature; above Temperature Limit it trips overheating if enabled."""
        t = self.clock.now()
        self.sync(t)
        self.temperature = int(celsius)
        if celsius > self._get(Reg.TEMPERATURE_LIMIT) and self._get(Reg.SHUTDOWN) & HW_OVERHEATING:
            self._latch(HW_OVERHEATING, t)

    @_locked
    def set_voltage(self, volts: float) -> None:
        """Set Present Input Voltage; outside the voltage limits it trips if enabled."""
        t = self.clock.now()
        self.sync(t)
        self.voltage = int(round(volts * 10))
        lo, hi = self._get(Reg.MIN_VOLTAGE_LIMIT), self._get(Reg.MAX_VOLTAGE_LIMIT)
        if not lo <= self.voltage <= hi and self._get(Reg.SHUTDOWN) & HW_INPUT_VOLTAGE:
            self._latch(HW_INPUT_VOLTAGE, t)

    @_locked
    def trip_alert(self, flags: int = HW_OVERLOAD) -> None:
        """Latch Hardware Error Status ``flags`` now (whatever Shutdown says): torque off."""
        t = self.clock.now()
        self.sync(t)
        self._latch(flags, t)

    def __repr__(self) -> str:
        return f"EmulatedServo({self.id}, {self.model.name!r}, baud={self.baud})"
