"""The Bus Watchdog (98): the servos stop when the host falls silent for its period.

After it expires a servo refuses goals (Data Range Error) until 0 is written, and a Sync
Write gets no status to tell us. So the watchdog notes every exchange with the head, and
before a goal after a silence near the period it reads the register and re-arms it.
"""

from __future__ import annotations

from collections.abc import Sequence

from .bus import DynamixelBus
from .clock import Clock
from .control_table import Reg
from .errors import LimitError

WATCHDOG_UNIT_S = 0.020               # e-manual, Bus Watchdog (98): 20 ms per unit
WATCHDOG_MAX_UNITS = 127
SUSPECT_FRACTION = 0.5                # a silence this close to the period may have expired it


class Watchdog:
    """The Bus Watchdog of the servos ``ids`` on ``bus``: its period, the time of the latest
    exchange, and whether a silence since may have let it expire."""

    def __init__(self, bus: DynamixelBus, ids: Sequence[int], clock: Clock):
        self._bus = bus
        self._ids = tuple(ids)
        self._clock = clock
        self.seconds: float | None = None
        self._last_traffic = clock.now()
        self._suspect = False

    def arm(self, seconds: float | None) -> None:
        """Stop the servos after ``seconds`` of silence: 20 ms units, 1..127 (20 ms ..
        2.54 s); ``None`` or 0 disarms. Needs torque on."""
        units = 0 if not seconds else round(seconds / WATCHDOG_UNIT_S)
        if seconds and not 1 <= units <= WATCHDOG_MAX_UNITS:
            raise LimitError(f"watchdog {seconds!r} s must lie in [0.02, 2.54] s",
                             value=seconds, allowed=(0.02, 2.54))
        for sid in self._ids:
            self._bus.write(sid, Reg.BUS_WATCHDOG, 0)
            if units:
                self._bus.write(sid, Reg.BUS_WATCHDOG, units)
        self.seconds = units * WATCHDOG_UNIT_S if units else None
        self._last_traffic = self._clock.now()
        self._suspect = False

    def rearm(self) -> None:
        """Arm it again with its period (after a reboot reset it), if it is armed."""
        if self.seconds:
            self.arm(self.seconds)

    def note_traffic(self, now: float) -> None:
        """The head was talked to at ``now``. A poll that ends a silence near the period
        does not undo an expiry: it is remembered for the next goal."""
        if self.seconds and now - self._last_traffic >= SUSPECT_FRACTION * self.seconds:
            self._suspect = True
        self._last_traffic = now

    def before_goal(self, now: float) -> None:
        """Re-arm the servos whose watchdog expired, if a silence since the last check may
        have let it (``note_traffic``); call before writing a goal."""
        if not self.seconds:
            return
        if not self._suspect and now - self._last_traffic < SUSPECT_FRACTION * self.seconds:
            return
        self._suspect = False
        units = round(self.seconds / WATCHDOG_UNIT_S)
        for sid in self._ids:
            if self._bus.read(sid, Reg.BUS_WATCHDOG) < 0:
                self._bus.write(sid, Reg.BUS_WATCHDOG, 0)
                self._bus.write(sid, Reg.BUS_WATCHDOG, units)
        self._last_traffic = now   # the reads just made were traffic
