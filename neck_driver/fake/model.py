"""What the servo needs of a dynamics model: the horn's motion, its readings and its alarms.

A model lives in the servo's own frame of ticks and on the servo's clock; the servo maps
registers onto it (``configure`` after a write to a register the model reads, ``move_to``
for a goal) and writes a ``Reading`` into the live registers before a read. ``advance(t)``
brings the model to ``t`` and stops early at the first hardware alarm it raises, so the
servo can latch it at the right time. ``dynamics`` lists the models and builds one.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple, Protocol

from neck_driver.control_table import Reg
from neck_driver.fake.motion import Profile

if TYPE_CHECKING:
    from neck_driver.fake.memory import ControlMemory

# Registers a model reads in ``configure``: a write to one of them reconfigures it.
CONFIG_REGS = frozenset({
    Reg.SHUTDOWN, Reg.TEMPERATURE_LIMIT, Reg.MIN_VOLTAGE_LIMIT, Reg.MAX_VOLTAGE_LIMIT,
    Reg.PWM_LIMIT, Reg.CURRENT_LIMIT, Reg.MOVING_THRESHOLD, Reg.POSITION_P_GAIN,
    Reg.POSITION_I_GAIN, Reg.POSITION_D_GAIN, Reg.FEEDFORWARD_1ST_GAIN,
    Reg.FEEDFORWARD_2ND_GAIN, Reg.GOAL_PWM, Reg.GOAL_CURRENT})


class ServoFault(RuntimeError):
    """A test hook was used in a state where a real servo would not allow it."""


class Reading(NamedTuple):
    """The model's state at one time, in servo ticks and register units."""

    position: float          # tick
    velocity: float          # tick/s
    traj_position: float     # tick, the profile's desired position
    traj_velocity: float     # tick/s
    pwm: int                 # Present PWM
    load: int                # Present Load, 0.1 % of maximum output, signed
    current: int             # Present Current, register units
    ongoing: bool            # profile in progress (Moving Status bit 1)
    in_position: bool        # Moving Status bit 0
    following_error: bool    # Moving Status bit 3
    kind: int                # profile type, Moving Status bits 5..4
    voltage: int             # Present Input Voltage, 0.1 V
    temperature: int         # Present Temperature, degC


class Dynamics(Protocol):
    """The interface ``EmulatedServo`` drives; see the module docstring."""

    @property
    def torque(self) -> bool: ...

    @property
    def arrival(self) -> float: ...

    def configure(self, memory: ControlMemory) -> None: ...

    def advance(self, t: float) -> tuple[float, int] | None: ...

    def state(self, t: float) -> tuple[float, float]: ...

    def report(self, t: float) -> Reading: ...

    def profile_ongoing(self, t: float) -> bool: ...

    def pushing_since(self) -> float | None: ...

    def rest_position(self) -> float: ...

    def place(self, t: float, x: float, lo: float, hi: float) -> None: ...

    def release(self, t: float) -> None: ...

    def hold(self, t: float) -> None: ...

    def move_to(self, t: float, target: float, profile: Profile) -> None: ...

    def nudge(self, delta: float) -> None: ...

    def set_temperature(self, celsius: float) -> None: ...

    def set_supply(self, volts: float) -> None: ...

    def set_external_torque(self, newton_metres: float) -> None: ...
