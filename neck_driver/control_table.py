"""Control tables as data: every register of the supported servos, per model number.

Addresses and sizes come from the control-table files shipped in the dynamixel-sdk wheel,
read as data and never imported as code, so the emulator stays independent of the SDK;
access, EEPROM flag, ranges, defaults and sign come from the ROBOTIS e-manual. Without the
files the built-in addresses are used; a test checks both agree. Behaviour (what a servo
refuses at run time) is the emulator's, not this module's.
"""

from __future__ import annotations

import enum
import importlib.util
from dataclasses import dataclass
from functools import cache
from pathlib import Path


class Reg(str, enum.Enum):
    """Register names, spelled as in the e-manual and the SDK's model files."""

    MODEL_NUMBER = "Model Number"
    MODEL_INFORMATION = "Model Information"
    FIRMWARE_VERSION = "Firmware Version"
    ID = "ID"
    BAUD_RATE = "Baud Rate"
    RETURN_DELAY_TIME = "Return Delay Time"
    DRIVE_MODE = "Drive Mode"
    OPERATING_MODE = "Operating Mode"
    SECONDARY_ID = "Secondary(Shadow) ID"
    PROTOCOL_TYPE = "Protocol Type"
    HOMING_OFFSET = "Homing Offset"
    MOVING_THRESHOLD = "Moving Threshold"
    TEMPERATURE_LIMIT = "Temperature Limit"
    MAX_VOLTAGE_LIMIT = "Max Voltage Limit"
    MIN_VOLTAGE_LIMIT = "Min Voltage Limit"
    PWM_LIMIT = "PWM Limit"
    CURRENT_LIMIT = "Current Limit"
    VELOCITY_LIMIT = "Velocity Limit"
    MAX_POSITION_LIMIT = "Max Position Limit"
    MIN_POSITION_LIMIT = "Min Position Limit"
    SHUTDOWN = "Shutdown"
    TORQUE_ENABLE = "Torque Enable"
    LED = "LED"
    STATUS_RETURN_LEVEL = "Status Return Level"
    REGISTERED_INSTRUCTION = "Registered Instruction"
    HARDWARE_ERROR_STATUS = "Hardware Error Status"
    VELOCITY_I_GAIN = "Velocity I Gain"
    VELOCITY_P_GAIN = "Velocity P Gain"
    POSITION_D_GAIN = "Position D Gain"
    POSITION_I_GAIN = "Position I Gain"
    POSITION_P_GAIN = "Position P Gain"
    FEEDFORWARD_2ND_GAIN = "Feedforward 2nd Gain"
    FEEDFORWARD_1ST_GAIN = "Feedforward 1st Gain"
    BUS_WATCHDOG = "Bus Watchdog"
    GOAL_PWM = "Goal PWM"
    GOAL_CURRENT = "Goal Current"
    GOAL_VELOCITY = "Goal Velocity"
    PROFILE_ACCELERATION = "Profile Acceleration"
    PROFILE_VELOCITY = "Profile Velocity"
    GOAL_POSITION = "Goal Position"
    REALTIME_TICK = "Realtime Tick"
    MOVING = "Moving"
    MOVING_STATUS = "Moving Status"
    PRESENT_PWM = "Present PWM"
    PRESENT_LOAD = "Present Load"
    PRESENT_CURRENT = "Present Current"
    PRESENT_VELOCITY = "Present Velocity"
    PRESENT_POSITION = "Present Position"
    VELOCITY_TRAJECTORY = "Velocity Trajectory"
    POSITION_TRAJECTORY = "Position Trajectory"
    PRESENT_INPUT_VOLTAGE = "Present Input Voltage"
    PRESENT_TEMPERATURE = "Present Temperature"

    def __str__(self) -> str:
        return self.value


@dataclass(frozen=True)
class Register:
    """One control-table entry. ``minimum``/``maximum`` are the static write range."""

    reg: Reg
    address: int
    size: int
    signed: bool = False
    writable: bool = True
    eeprom: bool = False
    minimum: int = 0
    maximum: int = 0
    default: int = 0

    @property
    def name(self) -> str:
        return self.reg.value

    @property
    def end(self) -> int:
        return self.address + self.size

    def in_range(self, value: int) -> bool:
        return self.minimum <= value <= self.maximum


# Attributes the SDK's files lack: (signed, writable, eeprom, min, max, default), from the
# e-manual pages of the XL430-W250 and XM430-W350. ``None`` default means "model specific".
R, RW = False, True
_I32 = (-(1 << 31), (1 << 31) - 1)
_COMMON: dict[Reg, tuple] = {
    Reg.MODEL_NUMBER: (False, R, True, 0, 0xFFFF, None),
    Reg.MODEL_INFORMATION: (False, R, True, 0, 0xFFFFFFFF, 0),
    Reg.FIRMWARE_VERSION: (False, R, True, 0, 255, 48),
    Reg.ID: (False, RW, True, 0, 252, 1),
    Reg.BAUD_RATE: (False, RW, True, 0, 7, 1),
    Reg.RETURN_DELAY_TIME: (False, RW, True, 0, 254, 250),
    Reg.DRIVE_MODE: (False, RW, True, 0, 13, 0),
    Reg.OPERATING_MODE: (False, RW, True, 0, 16, 3),
    Reg.SECONDARY_ID: (False, RW, True, 0, 255, 255),
    Reg.PROTOCOL_TYPE: (False, RW, True, 1, 2, 2),
    Reg.HOMING_OFFSET: (True, RW, True, -1044479, 1044479, 0),
    Reg.MOVING_THRESHOLD: (False, RW, True, 0, 1023, 10),
    Reg.TEMPERATURE_LIMIT: (False, RW, True, 0, 100, None),
    Reg.MAX_VOLTAGE_LIMIT: (False, RW, True, None, None, None),
    Reg.MIN_VOLTAGE_LIMIT: (False, RW, True, None, None, None),
    Reg.PWM_LIMIT: (False, RW, True, 0, 885, 885),
    Reg.CURRENT_LIMIT: (False, RW, True, 0, 1193, 1193),
    Reg.VELOCITY_LIMIT: (False, RW, True, 0, 1023, None),
    Reg.MAX_POSITION_LIMIT: (False, RW, True, 0, 4095, 4095),
    Reg.MIN_POSITION_LIMIT: (False, RW, True, 0, 4095, 0),
    Reg.SHUTDOWN: (False, RW, True, 0, 255, 0x34),
    Reg.TORQUE_ENABLE: (False, RW, False, 0, 1, 0),
    Reg.LED: (False, RW, False, 0, 1, 0),
    Reg.STATUS_RETURN_LEVEL: (False, RW, False, 0, 2, 2),
    Reg.REGISTERED_INSTRUCTION: (False, R, False, 0, 1, 0),
    Reg.HARDWARE_ERROR_STATUS: (False, R, False, 0, 255, 0),
    Reg.VELOCITY_I_GAIN: (False, RW, False, 0, 16383, None),
    Reg.VELOCITY_P_GAIN: (False, RW, False, 0, 16383, 100),
    Reg.POSITION_D_GAIN: (False, RW, False, 0, 16383, None),
    Reg.POSITION_I_GAIN: (False, RW, False, 0, 16383, 0),
    Reg.POSITION_P_GAIN: (False, RW, False, 0, 16383, None),
    Reg.FEEDFORWARD_2ND_GAIN: (False, RW, False, 0, 16383, 0),
    Reg.FEEDFORWARD_1ST_GAIN: (False, RW, False, 0, 16383, 0),
    # 1..127 arm the watchdog (20 ms units), 0 disarms; the servo shows -1 after expiry.
    Reg.BUS_WATCHDOG: (True, RW, False, 0, 127, 0),
    Reg.GOAL_PWM: (True, RW, False, -885, 885, 0),
    Reg.GOAL_CURRENT: (True, RW, False, -1193, 1193, 0),
    Reg.GOAL_VELOCITY: (True, RW, False, -1023, 1023, 0),
    Reg.PROFILE_ACCELERATION: (False, RW, False, 0, 32767, 0),
    Reg.PROFILE_VELOCITY: (False, RW, False, 0, 32767, 0),
    Reg.GOAL_POSITION: (True, RW, False, *_I32, 0),
    Reg.REALTIME_TICK: (False, R, False, 0, 32767, 0),
    Reg.MOVING: (False, R, False, 0, 1, 0),
    Reg.MOVING_STATUS: (False, R, False, 0, 255, 0),
    Reg.PRESENT_PWM: (True, R, False, -885, 885, 0),
    Reg.PRESENT_LOAD: (True, R, False, -1000, 1000, 0),
    Reg.PRESENT_CURRENT: (True, R, False, -32768, 32767, 0),
    Reg.PRESENT_VELOCITY: (True, R, False, *_I32, 0),
    Reg.PRESENT_POSITION: (True, R, False, *_I32, 0),
    Reg.VELOCITY_TRAJECTORY: (True, R, False, *_I32, 0),
    Reg.POSITION_TRAJECTORY: (True, R, False, *_I32, 0),
    Reg.PRESENT_INPUT_VOLTAGE: (False, R, False, 0, 0xFFFF, None),
    Reg.PRESENT_TEMPERATURE: (False, R, False, 0, 255, 0),
}

# Built-in addresses and sizes (e-manual), used only when the SDK's files are absent.
_BUILTIN_LAYOUT: dict[Reg, tuple[int, int]] = {
    Reg.MODEL_NUMBER: (0, 2), Reg.MODEL_INFORMATION: (2, 4), Reg.FIRMWARE_VERSION: (6, 1),
    Reg.ID: (7, 1), Reg.BAUD_RATE: (8, 1), Reg.RETURN_DELAY_TIME: (9, 1),
    Reg.DRIVE_MODE: (10, 1), Reg.OPERATING_MODE: (11, 1), Reg.SECONDARY_ID: (12, 1),
    Reg.PROTOCOL_TYPE: (13, 1), Reg.HOMING_OFFSET: (20, 4), Reg.MOVING_THRESHOLD: (24, 4),
    Reg.TEMPERATURE_LIMIT: (31, 1), Reg.MAX_VOLTAGE_LIMIT: (32, 2),
    Reg.MIN_VOLTAGE_LIMIT: (34, 2), Reg.PWM_LIMIT: (36, 2), Reg.CURRENT_LIMIT: (38, 2),
    Reg.VELOCITY_LIMIT: (44, 4), Reg.MAX_POSITION_LIMIT: (48, 4),
    Reg.MIN_POSITION_LIMIT: (52, 4), Reg.SHUTDOWN: (63, 1), Reg.TORQUE_ENABLE: (64, 1),
    Reg.LED: (65, 1), Reg.STATUS_RETURN_LEVEL: (68, 1), Reg.REGISTERED_INSTRUCTION: (69, 1),
    Reg.HARDWARE_ERROR_STATUS: (70, 1), Reg.VELOCITY_I_GAIN: (76, 2),
    Reg.VELOCITY_P_GAIN: (78, 2), Reg.POSITION_D_GAIN: (80, 2), Reg.POSITION_I_GAIN: (82, 2),
    Reg.POSITION_P_GAIN: (84, 2), Reg.FEEDFORWARD_2ND_GAIN: (88, 2),
    Reg.FEEDFORWARD_1ST_GAIN: (90, 2), Reg.BUS_WATCHDOG: (98, 1), Reg.GOAL_PWM: (100, 2),
    Reg.GOAL_CURRENT: (102, 2), Reg.GOAL_VELOCITY: (104, 4),
    Reg.PROFILE_ACCELERATION: (108, 4), Reg.PROFILE_VELOCITY: (112, 4),
    Reg.GOAL_POSITION: (116, 4), Reg.REALTIME_TICK: (120, 2), Reg.MOVING: (122, 1),
    Reg.MOVING_STATUS: (123, 1), Reg.PRESENT_PWM: (124, 2), Reg.PRESENT_LOAD: (126, 2),
    Reg.PRESENT_CURRENT: (126, 2), Reg.PRESENT_VELOCITY: (128, 4),
    Reg.PRESENT_POSITION: (132, 4), Reg.VELOCITY_TRAJECTORY: (136, 4),
    Reg.POSITION_TRAJECTORY: (140, 4), Reg.PRESENT_INPUT_VOLTAGE: (144, 2),
    Reg.PRESENT_TEMPERATURE: (146, 1),
}


@dataclass(frozen=True)
class ModelInfo:
    """What differs between models: identity, defaults and the allowed operating modes."""

    number: int
    name: str            # the CLI / config spelling, e.g. "xl430-w250"
    sdk_file: str        # the SDK's model file
    operating_modes: tuple[int, ...]
    velocity_limit: int
    temperature_limit: int
    voltage_range: tuple[int, int]  # Min/Max Voltage Limit range, 0.1 V
    velocity_i_gain: int
    position_d_gain: int
    position_p_gain: int
    nominal_voltage: int  # Present Input Voltage the emulator reports, 0.1 V
    has_current: bool     # current sensing (Current Limit, Goal/Present Current)
    stall_torque_nm: float


MODELS: dict[int, ModelInfo] = {
    1060: ModelInfo(1060, "xl430-w250", "xl430_w250.model", (1, 3, 4, 16), 265, 72,
                    (60, 140), 1000, 4000, 640, 120, False, 1.4),
    1020: ModelInfo(1020, "xm430-w350", "xm430_w350.model", (0, 1, 3, 4, 5, 16), 200, 80,
                    (95, 160), 1920, 0, 800, 120, True, 4.1),
    1030: ModelInfo(1030, "xm430-w210", "xm430_w210.model", (0, 1, 3, 4, 5, 16), 330, 80,
                    (95, 160), 1920, 0, 800, 120, True, 3.0),
}

MODEL_BY_NAME: dict[str, ModelInfo] = {m.name: m for m in MODELS.values()}


def model_by_name(name: str) -> ModelInfo:
    try:
        return MODEL_BY_NAME[name.lower()]
    except KeyError:
        raise ValueError(f"unknown servo model {name!r}; supported: "
                         f"{', '.join(sorted(MODEL_BY_NAME))}") from None


def _sdk_control_table_dir() -> Path | None:
    # find_spec on a top-level package locates it without executing its code.
    spec = importlib.util.find_spec("dynamixel_easy_sdk")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(list(spec.submodule_search_locations)[0]) / "control_table"
    return path if path.is_dir() else None


def read_sdk_model_file(path: Path) -> dict[str, tuple[int, int]]:
    """Parse the ``[control table]`` section of an SDK ``.model`` file: name -> (addr, size).

    The first entry of a name wins (the files list indirect-data aliases twice).
    """
    layout: dict[str, tuple[int, int]] = {}
    section = None
    for line in path.read_text().splitlines():
        line = line.strip()
        if line.startswith("["):
            section = line
            continue
        if section != "[control table]" or not line or line.startswith("Address"):
            continue
        parts = line.split("\t")
        if len(parts) >= 3 and parts[0].isdigit():
            layout.setdefault(parts[2].strip(), (int(parts[0]), int(parts[1])))
    return layout


class ControlTable:
    """The registers of one model, by ``Reg`` and by address."""

    def __init__(self, model: ModelInfo, registers: dict[Reg, Register], source: str):
        self.model = model
        self.registers = registers
        self.source = source  # "sdk" or "builtin": where addresses and sizes came from
        self._by_address = {r.address: r for r in sorted(registers.values(),
                                                          key=lambda r: r.address)}

    def __getitem__(self, reg: Reg) -> Register:
        try:
            return self.registers[reg]
        except KeyError:
            raise KeyError(f"{self.model.name} has no register {reg.value!r}") from None

    def __contains__(self, reg: Reg) -> bool:
        return reg in self.registers

    def __iter__(self):
        return iter(sorted(self.registers.values(), key=lambda r: r.address))

    def at(self, address: int) -> Register | None:
        """The register starting at ``address``, if any."""
        return self._by_address.get(address)

    def covering(self, address: int, length: int) -> list[Register]:
        """Registers overlapping the byte range [address, address + length)."""
        end = address + length
        return [r for r in self if r.address < end and r.end > address]


def _model_default(model: ModelInfo, reg: Reg, default):
    if default is not None:
        return default
    return {
        Reg.MODEL_NUMBER: model.number,
        Reg.TEMPERATURE_LIMIT: model.temperature_limit,
        Reg.MAX_VOLTAGE_LIMIT: model.voltage_range[1],
        Reg.MIN_VOLTAGE_LIMIT: model.voltage_range[0],
        Reg.VELOCITY_LIMIT: model.velocity_limit,
        Reg.VELOCITY_I_GAIN: model.velocity_i_gain,
        Reg.POSITION_D_GAIN: model.position_d_gain,
        Reg.POSITION_P_GAIN: model.position_p_gain,
        Reg.PRESENT_INPUT_VOLTAGE: model.nominal_voltage,
    }[reg]


@cache
def control_table(model_number: int) -> ControlTable:
    """The control table of a supported model number (``ValueError`` otherwise)."""
    try:
        model = MODELS[model_number]
    except KeyError:
        raise ValueError(f"unsupported model number {model_number}; supported: "
                         + ", ".join(f"{n} ({m.name})" for n, m in sorted(MODELS.items()))
                         ) from None
    sdk_dir = _sdk_control_table_dir()
    layout_by_name: dict[str, tuple[int, int]] | None = None
    if sdk_dir is not None and (sdk_dir / model.sdk_file).is_file():
        layout_by_name = read_sdk_model_file(sdk_dir / model.sdk_file)
    registers: dict[Reg, Register] = {}
    for reg, (signed, writable, eeprom, lo, hi, default) in _COMMON.items():
        if layout_by_name is not None:
            if reg.value not in layout_by_name:
                continue  # this model lacks the register (e.g. no current sensing)
            address, size = layout_by_name[reg.value]
        else:
            if reg in (Reg.CURRENT_LIMIT, Reg.GOAL_CURRENT, Reg.PRESENT_CURRENT) and \
                    not model.has_current:
                continue
            if reg is Reg.PRESENT_LOAD and model.has_current:
                continue
            address, size = _BUILTIN_LAYOUT[reg]
        if reg in (Reg.MIN_VOLTAGE_LIMIT, Reg.MAX_VOLTAGE_LIMIT):
            lo, hi = model.voltage_range
        if reg is Reg.VELOCITY_LIMIT:
            lo, hi = 0, 1023
        registers[reg] = Register(reg, address, size, signed, writable, eeprom, lo, hi,
                                  _model_default(model, reg, default))
    return ControlTable(model, registers, "sdk" if layout_by_name is not None else "builtin")


def builtin_layout() -> dict[Reg, tuple[int, int]]:
    """The built-in (address, size) of every register, for cross-checking the SDK's files."""
    return dict(_BUILTIN_LAYOUT)


EEPROM_END = 64  # addresses below this are EEPROM, locked while Torque Enable = 1

# Operating modes and Drive Mode bits (e-manual).
MODE_CURRENT = 0
MODE_VELOCITY = 1
MODE_POSITION = 3
MODE_EXTENDED_POSITION = 4
MODE_CURRENT_POSITION = 5
MODE_PWM = 16
DRIVE_REVERSE = 0x01
DRIVE_TIME_BASED = 0x04
DRIVE_TORQUE_ON_GOAL = 0x08

# Baud Rate register values -> bits per second.
BAUD_RATES = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000,
              6: 4_000_000, 7: 4_500_000}
BAUD_CODES = {bps: code for code, bps in BAUD_RATES.items()}

# Hardware Error Status bits / Shutdown bits.
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20

# Moving Status bits.
MS_IN_POSITION = 0x01
MS_PROFILE_ONGOING = 0x02
MS_FOLLOWING_ERROR = 0x08
MS_PROFILE_SHIFT = 4  # bits 5..4: 0 none, 1 rectangular, 2 triangular, 3 trapezoidal
