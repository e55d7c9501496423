"""Between the horn's physical ticks and the servo's own frame of ticks.

The dynamics live in the servo frame; Drive Mode reverse mirrors it about the centre tick
(2048 stays 2048), hard stops are physical (they do not turn with the direction), and
Present Position adds Homing Offset and drops the whole turns a Clear or a reboot removed.
The frame reads Drive Mode, Operating Mode and Homing Offset from the memory each time, so
a register poked by a test takes effect at once.
"""

from __future__ import annotations

import math

from neck_driver.control_table import DRIVE_REVERSE, MODE_POSITION, Reg
from neck_driver.fake.memory import ControlMemory
from neck_driver.fake.motion import TICKS_PER_REV, rad_to_ticks


class Frame:
    """Servo-frame conversions of one servo; ``stops`` are radians from the centre tick."""

    def __init__(self, memory: ControlMemory, stops: tuple[float, float] | None):
        self._memory = memory
        self._turns = 0   # whole turns dropped from the count (servo frame, ticks)
        if stops is None:
            self._stops = (-math.inf, math.inf)
        else:
            lo, hi = stops
            if not lo < hi:
                raise ValueError(f"hard stops need lo < hi, got {stops}")
            self._stops = (rad_to_ticks(lo), rad_to_ticks(hi))

    @property
    def reverse(self) -> bool:
        return bool(self._memory.get(Reg.DRIVE_MODE) & DRIVE_REVERSE)

    def to_servo(self, x: float) -> float:
        """Physical tick <-> servo-frame tick (the mirror is its own inverse)."""
        return TICKS_PER_REV - x if self.reverse else x

    def bounds(self) -> tuple[float, float]:
        """The hard stops in the servo frame, low first."""
        lo, hi = self._stops
        return (self.to_servo(hi), self.to_servo(lo)) if self.reverse else (lo, hi)

    def offset(self) -> int:
        """Present Position minus the servo-frame tick."""
        off = self._memory.get(Reg.HOMING_OFFSET)
        # In single-turn Position mode only offsets within +-1024 take effect (e-manual).
        if self._memory.get(Reg.OPERATING_MODE) == MODE_POSITION and abs(off) > 1024:
            off = 0
        return off - self._turns

    def present(self, x: float) -> int:
        """Present Position of servo-frame tick ``x``."""
        return int(round(x)) + self.offset()

    def drop_turns(self, x: float) -> None:
        """Keep only the angle within one turn in the count; the horn does not move."""
        self._turns = int(math.floor(x / TICKS_PER_REV)) * TICKS_PER_REV
