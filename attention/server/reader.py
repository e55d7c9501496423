"""How the attention server reads the head: every reading kept, and checked for faults.

:class:`HeadReader` is the one place the loop calls ``head.state()``. It keeps the latest
good reading (the one every arrival check, fovea test and fault decision uses), the one
before it, and whether the latest attempt succeeded (:attr:`HeadReader.fresh`), and checks
each reading as it comes: a latched hardware alert raises
:class:`neck_driver.errors.HardwareAlert` on the read that carries it, not at the next
move; an input voltage out of the joint's window (which raises no alert with the factory
Shutdown setting) is a warning through the fault monitor and the listeners.

:meth:`HeadReader.sample` is the read of a tick inside a cycle: a reply lost on the line
(after the bus's retries) is a missing sample, counted and reported, not an error - until
the silence lasts ``reconfigure_after_s``, when it is an outage and raises.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from neck_driver.control_table import MODEL_BY_NAME
from neck_driver.errors import HardwareAlert

from ..faults import FaultMonitor, classify
from .head import Head, HeadReading

__all__ = ["HeadReader"]


class HeadReader:
    """Reads ``head``, whose joints ``config`` describes, on ``clock``; ``emit(name,
    *args)`` reaches the listeners."""

    def __init__(self, head: Head, config: Any, clock: Any, faults: FaultMonitor,
                 emit: Callable[..., None]):
        self.head = head
        self.clock = clock
        self.config = config
        self.faults = faults
        self._emit = emit
        self.latest: HeadReading | None = None
        self.previous: HeadReading | None = None   # the good reading before ``latest``
        self.fresh = False       # the latest attempt succeeded: ``latest`` is from now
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
        The reading is kept as :attr:`latest` even when it raises; a failed read raises
        and leaves :attr:`latest` as it was (no longer :attr:`fresh`)."""
        self.fresh = False
        s = self.head.state()
        self.previous, self.latest, self.fresh = self.latest, s, True
        self.check(s)
        return s

    def sample(self) -> HeadReading | None:
        """:meth:`read`, with a lost reply ridden out: ``None`` (counted as a missing
        sample, reported as a ``"comm"`` fault) while there is a reading to go on from and
        the silence is shorter than the policy's ``reconfigure_after_s``; past that, or
        for any other fault, it raises (uncounted: the fault rider counts what it handles).
        The first good read after missing ones ends the streak (``"restored"``)."""
        faults = self.faults
        try:
            s = self.read()
        except Exception as exc:
            t = self.clock.now()       # the failed attempts took time
            if self.fresh:             # a reading came, carrying an alert: not silence
                self._restored()
                raise
            if (classify(exc) != "comm" or self.latest is None
                    or faults.silence(t) >= faults.policy.reconfigure_after_s):
                raise
            faults.comm_failed(exc, t)     # ServoLost past the grace period (not reached here)
            faults.missed_samples += 1
            self._emit("on_fault", "comm", {"error": f"{type(exc).__name__}: {exc}"}, t)
            return None
        self._restored()
        return s

    def _restored(self) -> None:
        s = self.latest
        if self.faults.streak and s is not None:
            silent = self.faults.comm_ok(s.timestamp)
            self._emit("on_fault", "restored", {"silent_s": silent}, s.timestamp)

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
