"""How the attention server reads the head: every reading kept, and checked for faults.

:class:`HeadReader` is the one place the loop calls ``head.state()``. It keeps the latest
reading (the one every arrival check, fovea test and fault decision uses) and checks each
reading as it comes: a latched hardware alert raises
:class:`neck_driver.errors.HardwareAlert` on the read that carries it, not at the next
move; an input voltage out of the joint's window (which raises no alert with the factory
Shutdown setting) is a warning through the fault monitor and the listeners.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from neck_driver.control_table import MODEL_BY_NAME
from neck_driver.errors import HardwareAlert

from ..faults import FaultMonitor
from .head import Head, HeadReading

__all__ = ["HeadReader"]


class HeadReader:
    """Reads ``head``, whose joints ``config`` describes; ``emit(name, *args)`` reaches the
    listeners."""

    def __init__(self, head: Head, config: Any, faults: FaultMonitor,
                 emit: Callable[..., None]):
        self.head = head
        self.config = config
        self.faults = faults
        self._emit = emit
        self.latest: HeadReading | None = None
        window = faults.policy.voltage_window
        # The window of each joint: the policy's, else its model's Min/Max Voltage Limit
        # range (0.1 V units; the neck does not expose the servos' configured limits).
        self.voltage_window: dict[str, tuple[float, float]] = {}
        for name in ("pan", "tilt"):
            model = MODEL_BY_NAME.get(str(getattr(config.joint(name), "model", "")))
            if window is not None:
                self.voltage_window[name] = window
            elif model is not None:
                lo, hi = model.voltage_range
                self.voltage_window[name] = (0.1 * lo, 0.1 * hi)

    def read(self) -> HeadReading:
        """Read the head; the reading's faults raise (alerts) or warn (voltage) at once.
        The reading is kept as :attr:`latest` even when it raises."""
        self.latest = s = self.head.state()
        self.check(s)
        return s

    def check(self, s: HeadReading) -> None:
        """Raise the alert a reading carries; warn of an input voltage out of its window."""
        if s.pan.hardware_error or s.tilt.hardware_error:
            name = "pan" if s.pan.hardware_error else "tilt"
            j = s.joint(name)
            raise HardwareAlert(f"the {name} servo reports {', '.join(j.alerts)}",
                                servo_id=self.config.joint(name).id, flags=j.hardware_error,
                                joint=name)
        for name, window in self.voltage_window.items():
            volts = getattr(s.joint(name), "voltage", None)
            if volts is None:
                continue
            warning = self.faults.voltage(name, self.config.joint(name).id, float(volts),
                                          window, s.timestamp)
            if warning is not None:
                self._emit("on_fault", "voltage", dict(warning), s.timestamp)
