"""Bus Watchdog (98): with torque on, host silence longer than its period stops the servo.

The servo touches it on every packet addressed to it; after expiry it stays expired (goal
writes refused, the register reads -1) until 0 is written to the register.
"""

from __future__ import annotations


class BusWatchdog:
    """When the host was last heard, and whether the watchdog has expired."""

    def __init__(self) -> None:
        self.last_comm = 0.0
        self.expired = False

    def deadline(self, units: int, torque: bool) -> float | None:
        """When it expires (``units`` of 20 ms after the last packet), if it is armed."""
        if not torque or units <= 0 or self.expired:
            return None
        return self.last_comm + units * 0.020

    def touch(self, t: float) -> None:
        self.last_comm = t
