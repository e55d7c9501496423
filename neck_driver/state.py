"""What a state read returns (``JointState``, ``NeckState``: SI units plus the raw ticks and
Moving Status) and the layout of the block 122..146 one Sync Read fetches.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from .errors import decode_hardware_error

# Layout of the state block 122..146 (e-manual control table; same on XL430 and XM430):
# Moving u8, Moving Status u8, Present PWM i16, Present Load/Current i16, Present Velocity
# i32, Present Position i32 | (Velocity/Position Trajectory 136..143) | Present Input
# Voltage u16 at 144, Present Temperature u8 at 146.
STATE_ADDRESS = 122
STATE_LENGTH = 25
STATE_HEAD = struct.Struct("<BBhhii")
STATE_TAIL = struct.Struct("<HB")
STATE_TAIL_OFFSET = 22                # 144 - 122


@dataclass(frozen=True)
class JointState:
    position: float          # rad
    velocity: float          # rad/s
    moving: bool
    load: float              # signed fraction of full scale (XL430 load, XM430 current)
    hardware_error: int      # Hardware Error Status flags, 0 when healthy
    temperature: float       # deg C
    voltage: float           # V
    ticks: int = 0           # raw Present Position
    moving_status: int = 0   # raw Moving Status (123)

    @property
    def alerts(self) -> tuple[str, ...]:
        return decode_hardware_error(self.hardware_error)


@dataclass(frozen=True)
class NeckState:
    pan: JointState
    tilt: JointState
    timestamp: float

    def joint(self, name: str) -> JointState:
        return self.pan if name == "pan" else self.tilt

    @property
    def position(self) -> tuple[float, float]:
        return (self.pan.position, self.tilt.position)

    @property
    def moving(self) -> bool:
        return self.pan.moving or self.tilt.moving
