"""Unit conversions between a servo's register units and SI, for one joint.

Ticks to radians with the joint's direction and zero (``JointUnits``), velocity units
(0.229 rev/min) and acceleration units (214.577 rev/min^2) to rad/s and rad/s^2, load,
voltage and temperature. The direction is applied here, in software, never with Drive Mode
bit 0 (``docs/design.md``, Driver: units and conventions).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

TICKS_PER_REV = 4096          # e-manual: 0.088 deg per pulse in Position mode
CENTER_TICK = 2048            # the servo's centre
MAX_TICK = TICKS_PER_REV - 1  # single-turn Position mode range is 0..4095
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV

# e-manual: Velocity Limit (44) / Profile Velocity (112) unit 0.229 rev/min.
VELOCITY_UNIT_RPM = 0.229
RAD_S_PER_VELOCITY_UNIT = VELOCITY_UNIT_RPM * 2.0 * math.pi / 60.0          # 0.0239808 rad/s
# e-manual: Profile Acceleration (108) unit 214.577 rev/min^2.
ACCELERATION_UNIT_RPM2 = 214.577
RAD_S2_PER_ACCELERATION_UNIT = ACCELERATION_UNIT_RPM2 * 2.0 * math.pi / 3600.0  # 0.374500

# e-manual: Present Load (126, XL430) is 0.1 % of the maximum output torque.
LOAD_UNIT = 0.001
# e-manual: Present Current (126, XM430) is 2.69 mA per unit; Current Limit max 1193.
CURRENT_UNIT_A = 0.00269
CURRENT_FULL_SCALE = 1193
# e-manual: Present Input Voltage (144) unit 0.1 V; Present Temperature (146) in deg C.
VOLTAGE_UNIT = 0.1


def ticks_to_rad(ticks: int, *, reverse: bool = False, zero_offset: int = 0) -> float:
    """Joint angle in radians of a Present/Goal Position value."""
    steps = ticks - CENTER_TICK - zero_offset
    return (-steps if reverse else steps) * RAD_PER_TICK


def rad_to_ticks(rad: float, *, reverse: bool = False, zero_offset: int = 0) -> int:
    """The Goal Position value for a joint angle, rounded to the nearest tick."""
    if not math.isfinite(rad):
        raise ValueError(f"angle must be finite, got {rad!r}")
    steps = rad / RAD_PER_TICK
    return CENTER_TICK + zero_offset + round(-steps if reverse else steps)


def velocity_to_rad_s(units: int, *, reverse: bool = False) -> float:
    """Present Velocity (signed units of 0.229 rpm) in rad/s, in the joint's direction."""
    v = units * RAD_S_PER_VELOCITY_UNIT
    return -v if reverse else v


def rad_s_to_velocity(rad_s: float, *, reverse: bool = False) -> int:
    """Signed velocity units nearest to ``rad_s`` (for Goal Velocity style registers)."""
    if not math.isfinite(rad_s):
        raise ValueError(f"velocity must be finite, got {rad_s!r}")
    u = round(rad_s / RAD_S_PER_VELOCITY_UNIT)
    return -u if reverse else u


def velocity_cap_units(rad_s: float) -> int:
    """Largest velocity unit count not above ``rad_s`` (but at least 1: 0 means unlimited)."""
    if not math.isfinite(rad_s) or rad_s <= 0:
        raise ValueError(f"velocity cap must be finite and positive, got {rad_s!r}")
    # The tiny epsilon keeps exact multiples (e.g. 83 * unit) from flooring to 82.
    return max(1, math.floor(rad_s / RAD_S_PER_VELOCITY_UNIT + 1e-9))


def acceleration_to_rad_s2(units: int) -> float:
    """Profile Acceleration units (214.577 rpm^2) in rad/s^2."""
    return units * RAD_S2_PER_ACCELERATION_UNIT


def rad_s2_to_acceleration(rad_s2: float) -> int:
    """Acceleration units nearest to ``rad_s2``."""
    if not math.isfinite(rad_s2):
        raise ValueError(f"acceleration must be finite, got {rad_s2!r}")
    return round(abs(rad_s2) / RAD_S2_PER_ACCELERATION_UNIT)


def acceleration_cap_units(rad_s2: float) -> int:
    """Largest acceleration unit count not above ``rad_s2`` (at least 1: 0 is unlimited)."""
    if not math.isfinite(rad_s2) or rad_s2 <= 0:
        raise ValueError(f"acceleration cap must be finite and positive, got {rad_s2!r}")
    return max(1, math.floor(rad_s2 / RAD_S2_PER_ACCELERATION_UNIT + 1e-9))


def load_fraction(raw: int, *, has_current: bool, reverse: bool = False) -> float:
    """Present Load (XL430) or Present Current (XM430) as a signed fraction of full scale.

    XL430: 0.1 % units of the maximum torque; XM430: current over the Current Limit range.
    The sign follows the joint's direction.
    """
    f = raw / CURRENT_FULL_SCALE if has_current else raw * LOAD_UNIT
    return -f if reverse else f


def voltage_volts(raw: int) -> float:
    return raw * VOLTAGE_UNIT


@dataclass(frozen=True)
class JointUnits:
    """A joint's direction and zero, with the conversions bound to them."""

    reverse: bool = False
    zero_offset: int = 0

    def to_rad(self, ticks: int) -> float:
        return ticks_to_rad(ticks, reverse=self.reverse, zero_offset=self.zero_offset)

    def to_ticks(self, rad: float) -> int:
        return rad_to_ticks(rad, reverse=self.reverse, zero_offset=self.zero_offset)

    def velocity(self, units: int) -> float:
        return velocity_to_rad_s(units, reverse=self.reverse)

    def tick_range(self, lo_rad: float, hi_rad: float) -> tuple[int, int]:
        """(Min, Max) Position Limit ticks of the joint range [lo, hi], ordered for reverse.

        The limit ticks are rounded *inwards* so the servo's own limits never admit a
        position outside the configured range.
        """
        a = (lo_rad if not self.reverse else hi_rad) / RAD_PER_TICK
        b = (hi_rad if not self.reverse else lo_rad) / RAD_PER_TICK
        if self.reverse:
            a, b = -a, -b
        base = CENTER_TICK + self.zero_offset
        return base + math.ceil(a - 1e-9), base + math.floor(b + 1e-9)
