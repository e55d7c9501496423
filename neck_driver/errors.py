"""The one exception tree of the neck stack.

Each class also inherits the nearest builtin, so generic handlers keep working::

    NeckError
    +-- PortError(OSError)            the serial port cannot be opened / used
    +-- ServoTimeout(TimeoutError)    no (complete) status packet in time
    +-- CorruptPacket(NeckError)      a reply arrived but is malformed (CRC, length, header)
    +-- ServoError(NeckError)         the servo answered with an error number (status byte)
    |   +-- EepromNotKept             an EEPROM value read back is not the one written
    +-- HardwareAlert(NeckError)      Hardware Error Status flags are set (alert bit)
    +-- TorqueOff(NeckError)          a move asked of a joint whose torque is off
    +-- LimitError(ValueError)        a target or setting outside what is allowed
    |   +-- OutsideLimits             a joint with torque on lies outside its (new) limits
    +-- ModelMismatch(NeckError)      the servo at an ID is not the model the config names
    +-- ConfigError(ValueError)       a configuration / scenario file or value is invalid

Every error carries ``servo_id`` where it applies, and ``exit_code``, the status a command
ends with for it (1 a runtime failure, 2 bad input). Tests assert on types and attributes,
never on message text.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .control_table import Reg

# Status packet error numbers (e-manual, Protocol 2.0, "Error" field, bits 6..0).
ERROR_NAMES = {
    1: "Result Fail",
    2: "Instruction Error",
    3: "CRC Error",
    4: "Data Range Error",
    5: "Data Length Error",
    6: "Data Limit Error",
    7: "Access Error",
}

# Hardware Error Status (address 70) bits.
HARDWARE_ERROR_BITS = {
    0: "input voltage",
    2: "overheating",
    3: "motor encoder",
    4: "electrical shock",
    5: "overload",
}


def decode_hardware_error(flags: int) -> tuple[str, ...]:
    """Names of the Hardware Error Status bits set in ``flags``, lowest bit first."""
    return tuple(name for bit, name in sorted(HARDWARE_ERROR_BITS.items()) if flags & (1 << bit))


class NeckError(Exception):
    """Base of every error raised by the neck stack."""

    exit_code = 1  # the ``neck`` command's exit status for it: a runtime failure

    def __init__(self, message: str = "", *, servo_id: int | None = None):
        super().__init__(message)
        self.servo_id = servo_id


class PortError(NeckError, OSError):
    """The serial port is missing, busy, not permitted, or failed while in use."""

    def __init__(self, message: str = "", *, port: str | None = None, reason: str | None = None,
                 servo_id: int | None = None):
        super().__init__(message, servo_id=servo_id)
        self.port = port
        self.reason = reason


class ServoTimeout(NeckError, TimeoutError):
    """No complete status packet arrived within the computed timeout."""


class CorruptPacket(NeckError):
    """A reply arrived but could not be decoded (bad CRC, truncated, impossible length)."""


class ServoError(NeckError):
    """The servo answered with a non-zero error number in its status packet."""

    def __init__(self, message: str = "", *, servo_id: int | None = None, error: int = 0):
        super().__init__(message, servo_id=servo_id)
        self.error = error  # the error number, 1..7

    @property
    def error_name(self) -> str:
        return ERROR_NAMES.get(self.error, f"error {self.error}")


class EepromNotKept(ServoError):
    """An EEPROM value read back differs from the one written; ``differences`` maps each
    register to (read back, written)."""

    def __init__(self, message: str = "", *, servo_id: int | None = None,
                 differences: Mapping[Reg, tuple[int, int]] | None = None):
        super().__init__(message, servo_id=servo_id, error=1)  # 1: Result Fail
        self.differences = dict(differences or {})


class HardwareAlert(NeckError):
    """A servo reports Hardware Error Status flags; torque is off until reboot."""

    def __init__(self, message: str = "", *, servo_id: int | None = None, flags: int = 0,
                 joint: str | None = None):
        super().__init__(message, servo_id=servo_id)
        self.flags = flags
        self.joint = joint

    @property
    def names(self) -> tuple[str, ...]:
        return decode_hardware_error(self.flags)


class TorqueOff(NeckError):
    """A move was asked of a joint whose torque is off; nothing was sent."""

    def __init__(self, message: str = "", *, servo_id: int | None = None,
                 joint: str | None = None):
        super().__init__(message, servo_id=servo_id)
        self.joint = joint


class LimitError(NeckError, ValueError):
    """A target or a setting lies outside the allowed range; nothing was sent."""

    exit_code = 2  # bad input

    def __init__(self, message: str = "", *, servo_id: int | None = None, joint: str | None = None,
                 value: float | None = None, allowed: tuple[float, float] | None = None):
        super().__init__(message, servo_id=servo_id)
        self.joint = joint
        self.value = value
        self.allowed = allowed


class OutsideLimits(LimitError):
    """A joint lies outside the range it may hold and would be left holding there:
    refused before anything was written, or (``written``) left limp with its settings
    written; ``value`` is its angle (rad), ``allowed`` the range, ``ticks`` its Present
    Position. The head's state, not the caller's input (``docs/design.md``, Driver:
    applying a configuration)."""

    exit_code = 1  # the head's state, not the caller's input

    def __init__(self, message: str = "", *, servo_id: int | None = None, joint: str | None = None,
                 value: float | None = None, allowed: tuple[float, float] | None = None,
                 ticks: int | None = None, written: bool = False):
        super().__init__(message, servo_id=servo_id, joint=joint, value=value, allowed=allowed)
        self.ticks = ticks
        self.written = written


class ModelMismatch(NeckError):
    """The servo at an ID answers with another model number than the configuration names."""

    def __init__(self, message: str = "", *, servo_id: int | None = None,
                 expected: int | None = None, found: int | None = None):
        super().__init__(message, servo_id=servo_id)
        self.expected = expected
        self.found = found


class ConfigError(NeckError, ValueError):
    """A configuration, calibration or scenario file (or value) is invalid.

    ``key`` is the dotted path of the offending entry, e.g. ``pan.max_velocity`` or
    ``events[3].at``; ``path`` the file, when there is one.
    """

    exit_code = 2  # bad input

    def __init__(self, message: str = "", *, key: str | None = None, path: str | None = None):
        super().__init__(message)
        self.key = key
        self.path = path
