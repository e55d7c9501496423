"""One emulated X-series servo: its registers mapped onto a dynamics model, alarms, hooks.

``EmulatedServo`` composes the control-table memory and its write rules (``memory``), the
servo frame (``frame``), a dynamics model (``dynamics``: ideal or motor) and the Bus
Watchdog, and applies the side effects of accepted writes; ``instructions`` decodes the
packets, ``bus`` owns the line. Alarms latch (torque off, Hardware Error Status, the alert
bit) only when Shutdown enables them; ``trip_alert`` forces them. The rules chosen where
the e-manual is silent are listed in docs/design.md, "Emulator". No ``dynamixel_sdk``.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Callable
from typing import Concatenate, ParamSpec, TypeVar

from neck_driver import protocol as p
from neck_driver.clock import Clock, RealClock
from neck_driver.control_table import (
    BAUD_CODES,
    BAUD_RATES,
    DRIVE_TIME_BASED,
    DRIVE_TORQUE_ON_GOAL,
    HW_INPUT_VOLTAGE,
    HW_OVERHEATING,
    HW_OVERLOAD,
    MODE_CURRENT_POSITION,
    MODE_EXTENDED_POSITION,
    MODE_POSITION,
    MODELS,
    Reg,
    Register,
    model_by_name,
)
from neck_driver.fake.dynamics import check_name, make_dynamics
from neck_driver.fake.frame import Frame
from neck_driver.fake.instructions import answers
from neck_driver.fake.memory import LIVE_FROM, ControlMemory
from neck_driver.fake.model import CONFIG_REGS, Dynamics, ServoFault
from neck_driver.fake.motion import time_profile, velocity_profile
from neck_driver.fake.plant import Load, Supply
from neck_driver.fake.watchdog import BusWatchdog

_POSITION_MODES = (MODE_POSITION, MODE_EXTENDED_POSITION, MODE_CURRENT_POSITION)
P = ParamSpec("P")
R = TypeVar("R")


def _locked(method: Callable[Concatenate[EmulatedServo, P], R]
            ) -> Callable[Concatenate[EmulatedServo, P], R]:
    """Test hooks run under the bus lock: a serving thread may be inside the servo."""
    @functools.wraps(method)
    def wrapper(self: EmulatedServo, *args: P.args, **kwargs: P.kwargs) -> R:
        with self.lock:
            return method(self, *args, **kwargs)
    return wrapper


class EmulatedServo:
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
                 clock: Clock | None = None, dynamics: str = "ideal",
                 load: str | Load = "horn", supply: Supply | None = None):
        info = MODELS[model] if isinstance(model, int) else model_by_name(model)
        self.dynamics_name = check_name(dynamics)
        if not 0 <= servo_id <= p.MAX_ID:
            raise ValueError(f"servo id {servo_id} outside 0..{p.MAX_ID}")
        if baud not in BAUD_CODES:
            raise ValueError(f"baud {baud} is not a Dynamixel rate: {sorted(BAUD_CODES)}")
        self.model = info
        self.firmware = firmware
        self.memory = ControlMemory(info.number, firmware)
        self.table = self.memory.table
        self._hw_address = self.table[Reg.HARDWARE_ERROR_STATUS].address
        self.frame = Frame(self.memory, stops)
        self.watchdog = BusWatchdog()
        self.clock: Clock = clock if clock is not None else RealClock()
        self.lock: threading.RLock = threading.RLock()  # the bus's lock once attached
        self.on_goal: Callable[[float, int, int], None] | None = None  # set by the bus
        self._pending = False   # an ID or Baud Rate write awaiting its status reply
        self.registered: tuple[int, bytes] | None = None   # a Reg Write awaiting Action
        self._t = 0.0
        m = self.memory
        m.set(Reg.ID, servo_id)
        m.set(Reg.BAUD_RATE, BAUD_CODES[baud])
        if return_delay is not None:
            m.set(Reg.RETURN_DELAY_TIME, return_delay)
        for reg, value in (registers or {}).items():
            m.set(reg, value)
        self._sync_cache()
        lo, hi = self.frame.bounds()
        self.dynamics: Dynamics = make_dynamics(
            dynamics, info, self.frame.to_servo(position), lo, hi, overload_time=overload_time,
            temperature=temperature, load=load, supply=supply)
        self.dynamics.configure(m)
        m.set(Reg.GOAL_POSITION, self._present_ticks(self._t))

    def _sync_cache(self) -> None:
        """Cache what the hot path reads on every packet."""
        m = self.memory
        self.id = m.get(Reg.ID)
        self.secondary_id = m.get(Reg.SECONDARY_ID)
        self.baud = BAUD_RATES.get(m.get(Reg.BAUD_RATE), 0)
        self.return_delay = m.get(Reg.RETURN_DELAY_TIME) * 2e-6  # seconds
        self.status_level = m.get(Reg.STATUS_RETURN_LEVEL)

    # ------------------------------------------------------------------ state
    @property
    def torque(self) -> bool:
        return self.dynamics.torque

    @property
    def hardware_error(self) -> int:
        return self.memory.mem[self._hw_address]

    @property
    def arrival_time(self) -> float:
        """Clock time at which the present profile ends (for checking predicted move times)."""
        return self.dynamics.arrival

    def _present_ticks(self, t: float) -> int:
        return self.frame.present(self.dynamics.state(t)[0])

    def _rest_physical(self) -> float:
        return self.frame.to_servo(self.dynamics.rest_position())

    def _place(self, physical: float) -> None:
        """Re-express a resting horn in the (possibly new) servo frame and stops."""
        lo, hi = self.frame.bounds()
        self.dynamics.place(self._t, self.frame.to_servo(physical), lo, hi)

    # ------------------------------------------------------------------ time
    def sync(self, t: float) -> None:
        """Bring the model and its alarms (stops, overload, watchdog) up to time ``t``."""
        t = max(t, self._t)
        d = self.dynamics
        while True:
            deadline = self.watchdog.deadline(self.memory.get(Reg.BUS_WATCHDOG), d.torque)
            horizon = t if deadline is None or deadline > t else deadline
            alarm = d.advance(horizon)
            if alarm is not None:
                self._latch(alarm[1], alarm[0])
                continue
            if deadline is not None and deadline <= t:
                self.watchdog.expired = True
                self.memory.set(Reg.BUS_WATCHDOG, -1)
                d.hold(deadline)
                continue
            break
        self._t = t

    def _latch(self, flags: int, t: float) -> None:
        self.memory.set_bits(Reg.HARDWARE_ERROR_STATUS, flags)
        self.dynamics.release(t)
        self.memory.set(Reg.TORQUE_ENABLE, 0)

    def _refresh(self, t: float) -> None:
        """Write the live registers (position, velocity, load, ...) for a read at ``t``."""
        self.memory.write_live(self.dynamics.report(t), self.frame.offset(), t)

    # ------------------------------------------------------------------ the wire
    def error_byte(self, number: int = 0) -> int:
        return number | (p.ALERT_BIT if self.hardware_error else 0)

    def answers(self, instruction: int) -> bool:
        """Whether Status Return Level lets this servo answer ``instruction``."""
        return answers(self.status_level, instruction)

    def read_block(self, address: int, length: int, t: float) -> tuple[int, bytes | None]:
        """(error number, data) for a read of ``length`` bytes at ``address``."""
        if length and LIVE_FROM < address + length <= self.memory.end:
            self._refresh(t)
        return self.memory.read(address, length)

    def check_write(self, address: int, data: bytes) -> tuple[int, list[tuple[Register, int]]]:
        """Validate a write; (error number, [(register, value)]) -- nothing is applied."""
        return self.memory.check_write(address, data, torque=self.dynamics.torque,
                                       goals_locked=self.watchdog.expired)

    def write_block(self, address: int, data: bytes, t: float) -> int:
        """Validate and apply a write at time ``t``; the error number (0 = applied)."""
        err, items = self.check_write(address, data)
        if err:
            return err
        for r, value in items:
            self._apply(r.reg, value, t)
        return 0

    def register_write(self, address: int, data: bytes) -> int:
        """Reg Write: validate now, apply at Action; the error number."""
        err, _ = self.check_write(address, data)
        if err:
            return err
        self.registered = (address, bytes(data))
        self.memory.set(Reg.REGISTERED_INSTRUCTION, 1)
        return 0

    def action(self, t: float) -> int | None:
        """Apply the registered write (None: nothing was registered)."""
        if self.registered is None:
            return None
        address, data = self.registered
        self.registered = None
        self.memory.set(Reg.REGISTERED_INSTRUCTION, 0)
        return self.write_block(address, data, t)

    def _apply(self, reg: Reg, value: int, t: float) -> None:
        m, d = self.memory, self.dynamics
        if reg is Reg.TORQUE_ENABLE:
            if value and not d.torque:
                if self.hardware_error:
                    return
                d.hold(t)
                m.set(Reg.GOAL_POSITION, self._present_ticks(t))
                self.watchdog.touch(t)
            elif not value and d.torque:
                d.release(t)
            m.set(reg, value)
            return
        if reg in (Reg.ID, Reg.BAUD_RATE):
            self._pending = True   # takes effect after the status reply
        elif reg is Reg.BUS_WATCHDOG:
            if value == 0:
                self.watchdog.expired = False
            self.watchdog.touch(t)
        elif reg is Reg.DRIVE_MODE:
            physical = self._rest_physical()  # EEPROM: torque is off, the horn rests
            m.set(reg, value)
            self._place(physical)
            return
        m.set(reg, value)
        if reg is Reg.GOAL_POSITION:
            if self.on_goal is not None:
                self.on_goal(t, self.id, value)
            self._goal_moved(value, t)
        elif reg in (Reg.STATUS_RETURN_LEVEL, Reg.RETURN_DELAY_TIME, Reg.SECONDARY_ID):
            self._sync_cache()
        elif reg in CONFIG_REGS:
            d.configure(m)

    def _goal_moved(self, goal: int, t: float) -> None:
        m, d = self.memory, self.dynamics
        if not d.torque and m.get(Reg.DRIVE_MODE) & DRIVE_TORQUE_ON_GOAL \
                and not self.hardware_error:
            d.hold(t)
            m.set(Reg.TORQUE_ENABLE, 1)
            self.watchdog.touch(t)
        if not d.torque or m.get(Reg.OPERATING_MODE) not in _POSITION_MODES:
            return  # stored; a real servo moves only with torque on in a position mode
        make = time_profile if m.get(Reg.DRIVE_MODE) & DRIVE_TIME_BASED else velocity_profile
        profile = make(m.get(Reg.PROFILE_VELOCITY), m.get(Reg.PROFILE_ACCELERATION),
                       m.get(Reg.VELOCITY_LIMIT))
        d.move_to(t, goal - self.frame.offset(), profile)

    def touch(self, t: float) -> None:
        """A packet for this servo arrived at ``t`` (what the Bus Watchdog watches)."""
        self.watchdog.touch(t)

    def commit(self) -> None:
        """Let ID and Baud Rate changes take effect (called after the status reply)."""
        if self._pending:
            self._pending = False
            self._sync_cache()

    def profile_ongoing(self, t: float) -> bool:
        return self.dynamics.profile_ongoing(t)

    def drop_turns(self, t: float) -> None:
        """Clear: the count keeps only the angle within one turn; the horn does not move."""
        self.frame.drop_turns(self.dynamics.state(t)[0])

    def reboot(self, t: float) -> None:
        """Reboot: alerts cleared, torque off, RAM to defaults, EEPROM kept. The encoder is
        read afresh, so Present Position comes back within one turn."""
        self.sync(t)
        self.dynamics.release(t)
        self.memory.ram_defaults()
        self.registered = None
        self.watchdog.expired = False
        self.drop_turns(t)
        self.memory.set(Reg.GOAL_POSITION, self._present_ticks(t))
        self._sync_cache()
        self.dynamics.configure(self.memory)

    def factory_reset(self, option: int, t: float) -> None:
        """0xFF resets everything, 0x01 all but ID, 0x02 all but ID and Baud Rate."""
        keep = {0xFF: (), 0x01: (Reg.ID,), 0x02: (Reg.ID, Reg.BAUD_RATE)}[option]
        self.sync(t)
        self.dynamics.release(t)
        physical = self._rest_physical()
        self.memory.factory_eeprom(keep)
        self._place(physical)
        self.reboot(t)

    # ------------------------------------------------------------------ test hooks
    @_locked
    def get(self, reg: Reg) -> int:
        """The register's value as the servo would answer it now (test convenience)."""
        t = self.clock.now()
        self.sync(t)
        self._refresh(t)
        return self.memory.get(reg)

    @_locked
    def set(self, reg: Reg, value: int) -> None:
        """Poke a register without access rules (test setup; side effects are not run)."""
        self.memory.set(reg, value)
        self._sync_cache()
        self.dynamics.configure(self.memory)

    @property
    @_locked
    def physical_position(self) -> float:
        """Where the horn is now, in physical ticks (centre 2048), whatever Drive Mode says."""
        t = self.clock.now()
        self.sync(t)
        return self.frame.to_servo(self.dynamics.state(t)[0])

    @property
    @_locked
    def pushing_since(self) -> float | None:
        """Clock time at which the horn met the hard stop it is pushing against, if any."""
        self.sync(self.clock.now())
        return self.dynamics.pushing_since()

    @_locked
    def move_by_hand(self, ticks: float = 0.0, *, to: float | None = None) -> int:
        """Turn the horn by hand (torque off only): by ``ticks`` physical ticks (positive is
        the servo's normal positive direction), or ``to`` a physical tick. Hard stops bound
        it. Returns the Present Position the servo now reports."""
        t = self.clock.now()
        self.sync(t)
        if self.dynamics.torque:
            raise ServoFault(f"servo {self.id}: torque is on; the horn cannot be moved by hand")
        f = self.frame
        x_phys = f.to_servo(self.dynamics.state(t)[0])
        target = x_phys + ticks if to is None else float(to)
        self.dynamics.nudge(f.to_servo(target) - f.to_servo(x_phys))
        return self._present_ticks(t)

    def _trip_if(self, flag: int, condition: bool, t: float) -> None:
        if condition and self.memory.get(Reg.SHUTDOWN) & flag:
            self._latch(flag, t)

    @_locked
    def set_temperature(self, celsius: int) -> None:
        """Set Present Temperature (the motor model then cools from there); above
        Temperature Limit it trips overheating if Shutdown enables it."""
        t = self.clock.now()
        self.sync(t)
        self.dynamics.set_temperature(celsius)
        self._trip_if(HW_OVERHEATING, celsius > self.memory.get(Reg.TEMPERATURE_LIMIT), t)

    @_locked
    def set_voltage(self, volts: float) -> None:
        """Set the supply voltage; outside the voltage limits it trips if Shutdown enables it."""
        t = self.clock.now()
        self.sync(t)
        self.dynamics.set_supply(volts)
        lo, hi = self.memory.get(Reg.MIN_VOLTAGE_LIMIT), self.memory.get(Reg.MAX_VOLTAGE_LIMIT)
        self._trip_if(HW_INPUT_VOLTAGE, not lo <= round(volts * 10) <= hi, t)

    @_locked
    def set_external_torque(self, newton_metres: float) -> None:
        """A constant torque on the horn from outside (a hand, gravity, a dynamometer), N m,
        positive in the servo's positive direction; the motor model only (ServoFault)."""
        self.sync(self.clock.now())
        self.dynamics.set_external_torque(newton_metres)

    @_locked
    def trip_alert(self, flags: int = HW_OVERLOAD) -> None:
        """Latch Hardware Error Status ``flags`` now (whatever Shutdown says): torque off."""
        t = self.clock.now()
        self.sync(t)
        self._latch(flags, t)

    def __repr__(self) -> str:
        return f"EmulatedServo({self.id}, {self.model.name!r}, baud={self.baud})"
