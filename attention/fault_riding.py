"""How the attention server meets faults: seen on state reads, ridden out or ended by the policy.

Owns :class:`StateCheck`, the fault checks of every state read (a latched hardware alert
raises :class:`neck_driver.errors.HardwareAlert` on the read that carries it; an input
voltage out of the joint's window is a warning), and :class:`FaultRiding`, the part of
:class:`attention.server.AttentionServer` that applies the
:class:`attention.faults.FaultPolicy` (that module's docstring is the policy) to an error
that ended a cycle:

* transient communication failures are counted and ridden out at the loop's rate: it keeps
  ticking (hooks, queued points, a state read each tick; the configuration re-applied after
  a long silence) until a read succeeds, and the head is held still before the loop goes on;
* a hardware alert is recovered (the joint rebooted, retried through damaged replies within
  the grace period of a silent servo) or stops the run with the torque off;
* after an overload recovery the targets of the latest move, and the points beyond where
  the overloaded joint stopped, are blocked for ``blocked_s`` (:mod:`attention.reach`
  reports them unreachable, reason ``"blocked: overload"``) and then tried again;
* a lost servo or adapter ends the run with an :class:`attention.faults.FaultStop`.

It does not decide what a fault means or how long to wait for a servo (the policy and its
bookkeeping, :class:`attention.faults.FaultMonitor`), retry transactions (the bus does) or
run the cycles. A mixin rather than a collaborator: riding out a fault drives the loop's
own state (its waits, state reads, queued points and latest move), which the server owns.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

from neck_driver.control_table import MODEL_BY_NAME
from neck_driver.errors import CorruptPacket, HardwareAlert, NeckError, ServoTimeout

from .faults import AdapterLost, FaultMonitor, FaultStop, classify
from .reach import BLOCKED, Reach
from .store import PointStore
from .waiting import Deadline, Ticker

__all__ = ["FaultRiding", "StateCheck"]

# The server's logger: its records keep the name they had before this module was split off.
logger = logging.getLogger("attention.server")


class StateCheck:
    """The fault checks of a state read, for the joints of ``config``; ``emit(name,
    *args)`` reaches the listeners."""

    def __init__(self, config: Any, faults: FaultMonitor, emit: Callable[..., None]):
        self.config = config
        self.faults = faults
        self._emit = emit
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

    def check(self, s: Any) -> None:
        """Raise the alert a read carries; warn (through the monitor and the listeners)
        of an input voltage out of its window."""
        # An alert shows on the first read that carries it (the bus decodes the status's
        # alert bit): report it now, not at the next move.
        if s.pan.hardware_error or s.tilt.hardware_error:
            name = "pan" if s.pan.hardware_error else "tilt"
            j = s.joint(name)
            raise HardwareAlert(f"the {name} servo reports {', '.join(j.alerts)}",
                                servo_id=self.config.joint(name).id, flags=j.hardware_error,
                                joint=name)
        # A bad supply the servo is not set to shut down for raises no alert: watch it.
        for name, window in self.voltage_window.items():
            volts = getattr(getattr(s, name), "voltage", None)
            if volts is None:
                continue
            warning = self.faults.voltage(name, self.config.joint(name).id, float(volts),
                                          window, s.timestamp)
            if warning is not None:
                self._emit("on_fault", "voltage", dict(warning), s.timestamp)


class FaultRiding:
    """Fault handling; mixed into :class:`attention.server.AttentionServer`."""

    # Provided by the server: the head, the clock, the policy's state and the loop's state.
    neck: Any
    config: Any
    clock: Any
    tick: float
    arrive_tolerance: float
    faults: FaultMonitor
    store: PointStore
    listeners: list
    _state: Any                                                  # the latest state read
    _moved_for: tuple[tuple[str, ...], float, float] | None      # (targets, pan, tilt)
    _ticker: Ticker
    _reach: Reach
    _emit: Callable[..., None]
    _read_state: Callable[[], Any]
    _drain_inbox: Callable[[], None]
    _settle: Callable[[], None]
    positions: Callable[[], Any]

    def ride_out(self, exc: Exception,
                 on_error: Callable[[Exception], None] | None = None) -> bool:
        """:meth:`handle_fault` for ``exc`` and for every fault met while handling it (an
        alert on the first good read after an outage), in turn. False if the end time or
        a stop request came first (the run is over); a ``FaultStop`` propagates."""
        while True:
            if on_error is not None:
                on_error(exc)
            try:
                self.handle_fault(exc)
                return True
            except Deadline:
                return False
            except FaultStop:
                raise
            except Exception as again:
                if again is exc:
                    raise
                exc = again

    def handle_fault(self, exc: Exception) -> None:
        """Apply the fault policy to an error that ended a cycle (or the first sample).

        Returns when the loop may go on; raises :class:`attention.faults.FaultStop` when
        the run must end, and re-raises ``exc`` if it is not a fault of the head. (While it
        waits for the head, the end time or a stop request raises the server's internal
        deadline signal: call it through :meth:`ride_out` outside :meth:`run_until`.)
        """
        kind = classify(exc)
        now = self.clock.now()
        if kind == "alert":
            self._alert(exc, now)  # type: ignore[arg-type]
        elif kind == "comm":
            self.faults.comm_failed(exc, now)
            self._emit("on_fault", "comm", {"error": f"{type(exc).__name__}: {exc}"}, now)
            self._probe()
        elif kind == "adapter":
            port = getattr(exc, "port", None)
            raise AdapterLost(f"the serial port failed{f' ({port})' if port else ''}: {exc}; "
                              f"is the adapter unplugged?", port=port) from exc
        else:
            raise exc

    def _alert(self, exc: HardwareAlert, now: float) -> None:
        joint = exc.joint
        if joint is None:
            joint = next((n for n in ("pan", "tilt") if self.config.joint(n).id == exc.servo_id),
                         None)
        record = self.faults.alert(joint, exc.servo_id, exc.flags, now)
        self._emit("on_fault", "alert", record.to_dict(), now)
        seen = self._state       # the read that carried the alert: where the head stopped
        if record.action == "recover":
            give_up = now + self.faults.policy.lost_after_s
            again = False
            while True:
                try:
                    # Again, the joint is named: the reboot already done cleared its flags.
                    done = self.neck.recover(joint if again else None)
                    break
                except (ServoTimeout, CorruptPacket) as failed:
                    # A reply lost or damaged on the line, not a failed recovery: try again
                    # within the grace period of a silent servo.
                    if joint is None or self.clock.now() >= give_up:
                        self._torque_off()
                        raise self.faults.alert_stop(record, failed) from failed
                    again = True
                    self.clock.sleep(self.tick)
                except NeckError as failed:
                    self._torque_off()
                    raise self.faults.alert_stop(record, failed) from failed
            self.faults.recovered += 1
            self._emit("on_fault", "recovered", {"joints": sorted(done)}, self.clock.now())
            if "overload" in record.names:
                self._block(joint, seen, self.clock.now())
            self._settle()
            return
        self._torque_off()
        raise self.faults.alert_stop(record) from exc

    def _block(self, joint: str | None, seen: Any, now: float) -> None:
        """After an overload recovery: the targets of the move that pushed the head against
        a stop are unreachable (neither targeted nor credited) for the policy's cool-down;
        if the overloaded joint stopped short of the goal, so is every point beyond where
        it stopped (behind the same stop)."""
        moved, self._moved_for = self._moved_for, None
        cool = self.faults.policy.blocked_s
        if moved is None or not cool > 0:
            return
        targets, pan, tilt = moved
        ids = [pid for pid in targets if self.store.index(pid) is not None]
        side, position = 0.0, math.nan
        if joint in ("pan", "tilt") and seen is not None:
            position = getattr(seen, joint).position
            gap = (pan if joint == "pan" else tilt) - position
            if abs(gap) > self.arrive_tolerance:
                side = math.copysign(1.0, gap)
        if not ids and side == 0.0:
            return
        until = now + cool
        self._reach.block(until, ids, joint if side else None, side, position, now)
        self.faults.blocked += 1
        beyond = (f" and every point beyond {joint} {position:+.3f} rad" if side else "")
        logger.warning("overload on the way to %s: blocked%s for %g s (a hard stop?); the "
                       "loop goes on with the other points", ", ".join(ids) or "the goal",
                       beyond, cool)
        info = {"ids": ids, "until": until, "reason": BLOCKED, "joint": joint if side else None,
                "beyond": position if side else None, "side": side}
        self._emit("on_fault", "blocked", info, now)

    def _torque_off(self) -> None:
        try:
            self.neck.torque_off()
        except NeckError as exc:
            logger.error("could not turn the torque off: %s", exc)

    def _probe(self) -> None:
        """After a failed transaction: tick at the loop's rate (hooks, queued points, a
        state read each time) until a read succeeds; the fault policy bounds it."""
        clock, faults = self.clock, self.faults
        while True:
            now = self._ticker.bare_tick()
            self._drain_inbox()
            try:
                silent = now - (faults.streak_start if faults.streak_start is not None else now)
                if silent >= faults.policy.reconfigure_after_s:
                    # Silent this long, it may have lost power: torque off, RAM reset.
                    self.neck.apply_configuration()
                    self.neck.torque_on()
                    faults.reconfigured += 1
                state = self._read_state()
            except Exception as exc:
                if classify(exc) != "comm":
                    raise
                faults.comm_failed(exc, clock.now())
                continue
            faults.comm_ok(now)
            self._emit("on_fault", "restored", {"silent_s": silent}, now)
            if self.listeners:
                self._emit("on_sample", now, state, self.store.ids, self.positions())
            if state.moving:
                self._settle()
            return
