"""How the attention server meets an error that ended a cycle: ride it out, or end the run.

:class:`FaultRider` applies the :class:`attention.faults.FaultPolicy` (docs/design.md,
"Faults", has the reasons) to an error that ended a cycle; a reply lost inside a cycle
never gets here (the reader rides it out as a missing sample). A communication failure
(an outage, a failed write) is counted and ridden out at the loop's rate until a read
succeeds; a hardware alert is recovered or stops the run with the torque off; after an
overload recovery the :class:`attention.server.blocker.Blocker` decides what to block; a
lost servo or adapter ends the run with an :class:`attention.faults.FaultStop`. What a
fault means and how long a servo may stay silent are the monitor's
(:class:`attention.faults.FaultMonitor`).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any

from neck_driver.errors import CorruptPacket, HardwareAlert, NeckError, ServoTimeout

from ..faults import AdapterLost, FaultMonitor, FaultStop, classify
from .blocker import Blocker
from .head import Head, HeadReading
from .mover import Mover
from .reader import HeadReader
from .ticker import Deadline, Ticker

__all__ = ["FaultRider"]

# One logger for the loop and its parts.
logger = logging.getLogger("attention.server")


class FaultRider:
    """The fault policy of ``faults`` applied to the loop's parts.

    ``drain()`` applies the point changes queued between ticks and ``sample(now, reading)``
    hands a good reading to the listeners; ``emit(name, *args)`` reaches them.
    """

    def __init__(self, head: Head, config: Any, clock: Any, faults: FaultMonitor, *,
                 reader: HeadReader, mover: Mover, blocker: Blocker, ticker: Ticker,
                 emit: Callable[..., None], drain: Callable[[], None],
                 sample: Callable[[float, HeadReading], None]):
        self.head = head
        self.config = config
        self.clock = clock
        self.faults = faults
        self.reader = reader
        self.mover = mover
        self.blocker = blocker
        self.ticker = ticker
        self._emit = emit
        self._drain = drain
        self._sample = sample

    def ride_out(self, exc: Exception,
                 on_error: Callable[[Exception], None] | None = None) -> bool:
        """:meth:`handle` for ``exc`` and for every fault met while handling it (an alert
        on the first good read after an outage), in turn. False if the end time or a stop
        request came first (the run is over); a ``FaultStop`` propagates."""
        while True:
            if on_error is not None:
                on_error(exc)
            try:
                self.handle(exc)
                return True
            except Deadline:
                return False
            except FaultStop:
                raise
            except Exception as again:
                if again is exc:
                    raise
                exc = again

    def handle(self, exc: Exception) -> None:
        """Apply the fault policy to an error that ended a cycle (or the first sample).

        Returns when the loop may go on; raises :class:`attention.faults.FaultStop` when
        the run must end, and re-raises ``exc`` if it is not a fault of the head. While it
        waits for the head, the end time or a stop request raises the ticker's
        :class:`Deadline` (:meth:`ride_out` turns that into False).
        """
        kind = classify(exc)
        now = self.clock.now()
        if kind == "alert":
            assert isinstance(exc, HardwareAlert)
            self._alert(exc, now)
        elif kind == "comm":
            self.faults.comm_failed(exc, now)
            self.faults.cycles_ended += 1
            self._emit("on_fault", "comm", {"error": f"{type(exc).__name__}: {exc}"}, now)
            self._probe()
        elif kind == "adapter":
            port = getattr(exc, "port", None)
            if getattr(exc, "reason", None) == "disconnected":
                text = str(exc)   # the port's own words name it and ask about the adapter
            else:
                text = (f"the serial port failed{f' ({port})' if port else ''}: {exc}; is the "
                        "adapter unplugged?")
            raise AdapterLost(text, port=port) from exc
        else:
            raise exc

    def _alert(self, exc: HardwareAlert, now: float) -> None:
        joint = exc.joint
        if joint is None:
            joint = next((n for n in ("pan", "tilt") if self.config.joint(n).id == exc.servo_id),
                         None)
        record = self.faults.alert(joint, exc.servo_id, exc.flags, now)
        self._emit("on_fault", "alert", record.to_dict(), now)
        # The reading before the alert: what the joint did until it tripped (the one that
        # carried it shows the torque already cut).
        seen = self.reader.latest
        flagged = seen is not None and bool(seen.pan.hardware_error or seen.tilt.hardware_error)
        before = self.reader.previous if flagged else seen
        if record.action == "recover":
            give_up = now + self.faults.policy.lost_after_s
            again = False
            while True:
                try:
                    # Again, the joint is named: the reboot already done cleared its flags.
                    done = self.head.recover(joint if again else None)
                    break
                except (ServoTimeout, CorruptPacket) as failed:
                    # A reply lost or damaged on the line, not a failed recovery: try again
                    # within the grace period of a silent servo.
                    if joint is None or self.clock.now() >= give_up:
                        self._torque_off()
                        raise self.faults.alert_stop(record, failed) from failed
                    again = True
                    self.clock.sleep(self.ticker.tick)
                except NeckError as failed:
                    self._torque_off()
                    raise self.faults.alert_stop(record, failed) from failed
            self.faults.recovered += 1
            self._emit("on_fault", "recovered", {"joints": sorted(done)}, self.clock.now())
            if "overload" in record.names:
                self.blocker.after_overload(joint, before, self.mover.take_last_move(),
                                            self.clock.now())
            self.mover.settle()
            return
        self._torque_off()
        raise self.faults.alert_stop(record) from exc

    def _torque_off(self) -> None:
        try:
            self.head.torque_off()
        except NeckError as exc:
            logger.error("could not turn the torque off: %s", exc)

    def _probe(self) -> None:
        """After a failed transaction: tick at the loop's rate (hooks, queued points, a
        read each time) until a read succeeds; the fault policy bounds it."""
        clock, faults = self.clock, self.faults
        while True:
            now = self.ticker.bare_tick()
            self._drain()
            try:
                silent = faults.silence(now)
                if silent >= faults.policy.reconfigure_after_s:
                    # Silent this long, it may have lost power: torque off, RAM reset.
                    self.head.apply_configuration()
                    self.head.torque_on()
                    faults.reconfigured += 1
                state = self.reader.read()
            except Exception as exc:
                if classify(exc) != "comm":
                    raise
                faults.comm_failed(exc, clock.now())
                continue
            faults.comm_ok(now)
            self._emit("on_fault", "restored", {"silent_s": silent}, now)
            self._sample(now, state)
            if state.moving:
                self.mover.settle()
            return
