"""Faults while the attention loop runs: the policy, its bookkeeping, and the errors that end a run.

:class:`FaultPolicy` is the policy as data, :class:`FaultMonitor` its state during one run
(counters, the failure streak, the recovery budget, the alert log), :class:`FaultStop` and
its subclasses the errors that end a run. The server applies it, so simulated and real
runs share it. The policy in full (defaults in brackets; docs/design.md, "Faults", has
the reasons):

* a state read that fails after the bus's retries, inside a cycle, is a missing sample:
  the move goes on, the dwell counts what it saw; a dwell is credited when its readings
  showed the head in place for ``dwell_seen`` [0.5] of it and at its end, else it is
  extended by the time still missing (by at most one more dwell);
* a silence of ``reconfigure_after_s`` [0.5 s] is an outage: the cycle ends (so does one
  that any other transaction failed), the loop keeps its rate, reading the head every
  tick, and resumes the decision it was carrying out with the first good read;
* a servo silent for ``lost_after_s`` [2.0 s] *and* ``lost_after_failures`` [3] failed
  transactions is lost (:class:`ServoLost`); a damaged reply is an answer, not silence;
  one that answers within the grace period resumes, reconfigured if it was silent for
  ``reconfigure_after_s``;
* a failing port ends the run at once (:class:`AdapterLost`);
* a hardware alert whose flags are all in ``recover_alerts`` [overload] is recovered at
  most ``max_recoveries`` [3] times in ``recovery_window_s`` [60 s]; any other, or one past
  the budget, turns the torque off and stops (:class:`AlertStop`);
* a joint seen stalled short of its goal under load (still, ``|load|`` >= ``stall_load``
  [0.2]) is pushing against a stop: after an overload recovery that followed such a
  stall, or after ``stall_arrivals`` [2] moves that ended stalled against the same stop
  (watchdog), the move's targets and the points beyond where the joint stopped are
  unreachable (``"blocked: overload"``, ``"blocked: stalled"``) for ``blocked_s`` [30 s;
  0: off];
* an input voltage outside ``voltage_window`` [the model's range] for ``voltage_reads``
  [2] reads in a row is a warning; the run goes on;
* a client whose graph callback raises is disabled alone, and its points leave.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from neck_driver.errors import (
    HARDWARE_ERROR_BITS,
    CorruptPacket,
    HardwareAlert,
    NeckError,
    PortError,
    ServoError,
    ServoTimeout,
    decode_hardware_error,
)

__all__ = ["FaultPolicy", "FaultMonitor", "FaultStop", "ServoLost", "AdapterLost", "AlertStop",
           "GraphLost", "AlertRecord", "classify", "graph_health_hook"]

logger = logging.getLogger("attention.faults")

ALERT_NAMES = frozenset(HARDWARE_ERROR_BITS.values())


class FaultStop(NeckError):
    """A fault the policy does not ride out: the run ends (``kind`` says which)."""

    kind = "fault"


class ServoLost(FaultStop):
    """A servo stopped answering for longer than the grace period."""

    kind = "servo_lost"

    def __init__(self, message: str = "", *, servo_id: int | None = None, silent_s: float = 0.0,
                 failures: int = 0, last_error: BaseException | None = None):
        super().__init__(message, servo_id=servo_id)
        self.silent_s = silent_s
        self.failures = failures
        self.last_error = last_error


class AdapterLost(FaultStop):
    """The serial port failed while in use (the adapter was unplugged)."""

    kind = "adapter_lost"

    def __init__(self, message: str = "", *, port: str | None = None):
        super().__init__(message)
        self.port = port


class GraphLost(FaultStop):
    """The knowledge graph no longer follows its peers (a replica whose merging failed): the
    head would go on attending to a stale picture, so the run ends."""

    kind = "kg_replica"


def graph_health_hook(graph: Any) -> Callable[[float], None] | None:
    """A tick hook that ends the run with :class:`GraphLost` once ``graph.check_health()``
    raises; ``None`` for a graph without that check (an in-process graph cannot fail so)."""
    check = getattr(graph, "check_health", None)
    if not callable(check):
        return None

    def hook(now: float) -> None:
        try:
            check()
        except Exception as exc:
            raise GraphLost(str(exc)) from exc

    return hook


class AlertStop(FaultStop):
    """A hardware alert the policy does not recover from; torque was turned off."""

    kind = "alert"

    def __init__(self, message: str = "", *, servo_id: int | None = None, joint: str | None = None,
                 flags: int = 0, recoveries: int = 0):
        super().__init__(message, servo_id=servo_id)
        self.joint = joint
        self.flags = flags
        self.recoveries = recoveries

    @property
    def names(self) -> tuple[str, ...]:
        return decode_hardware_error(self.flags)


@dataclass(frozen=True)
class FaultPolicy:
    """What the loop does about each kind of fault (see the module docstring)."""

    lost_after_s: float = 2.0
    lost_after_failures: int = 3
    reconfigure_after_s: float = 0.5
    recover_alerts: frozenset[str] = frozenset({"overload"})
    max_recoveries: int = 3
    recovery_window_s: float = 60.0
    blocked_s: float = 30.0
    voltage_window: tuple[float, float] | None = None   # volts; None: the model's range
    voltage_reads: int = 2
    dwell_seen: float = 0.5
    stall_load: float = 0.2
    stall_arrivals: int = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "recover_alerts", frozenset(self.recover_alerts))
        if not 0.0 <= self.dwell_seen <= 1.0:
            raise ValueError(f"dwell_seen must be a fraction in [0, 1], got {self.dwell_seen!r}")
        if not 0.0 <= self.stall_load <= 1.0:
            raise ValueError(f"stall_load must be a fraction of full scale in [0, 1], "
                             f"got {self.stall_load!r}")
        if not (isinstance(self.stall_arrivals, int) and self.stall_arrivals >= 1):
            raise ValueError(f"stall_arrivals must be an integer >= 1, "
                             f"got {self.stall_arrivals!r}")
        if not self.blocked_s >= 0:
            raise ValueError(f"blocked_s must be >= 0 s, got {self.blocked_s}")
        if self.voltage_window is not None:
            try:
                lo, hi = (float(v) for v in self.voltage_window)
            except (TypeError, ValueError):
                raise ValueError(f"voltage_window must be (min, max) volts or None, "
                                 f"got {self.voltage_window!r}") from None
            if not 0 <= lo < hi:
                raise ValueError(f"voltage_window must be (min, max) volts with "
                                 f"0 <= min < max, got {self.voltage_window!r}")
            object.__setattr__(self, "voltage_window", (lo, hi))
        if not (isinstance(self.voltage_reads, int) and self.voltage_reads >= 1):
            raise ValueError(f"voltage_reads must be an integer >= 1, "
                             f"got {self.voltage_reads!r}")
        if not self.lost_after_s >= 0:
            raise ValueError(f"lost_after_s must be >= 0 s, got {self.lost_after_s}")
        if not (isinstance(self.lost_after_failures, int) and self.lost_after_failures >= 1):
            raise ValueError(f"lost_after_failures must be an integer >= 1, "
                             f"got {self.lost_after_failures!r}")
        if not self.reconfigure_after_s >= 0:
            raise ValueError(f"reconfigure_after_s must be >= 0 s, got {self.reconfigure_after_s}")
        unknown = self.recover_alerts - ALERT_NAMES
        if unknown:
            raise ValueError(f"recover_alerts: unknown alert(s) {sorted(unknown)}; "
                             f"known: {sorted(ALERT_NAMES)}")
        if not (isinstance(self.max_recoveries, int) and self.max_recoveries >= 0):
            raise ValueError(f"max_recoveries must be an integer >= 0, got {self.max_recoveries!r}")
        if not self.recovery_window_s > 0:
            raise ValueError(f"recovery_window_s must be > 0 s, got {self.recovery_window_s}")


@dataclass(frozen=True)
class AlertRecord:
    """One hardware alert as the loop saw it, and what the policy did about it."""

    time: float
    joint: str | None
    servo_id: int | None
    flags: int
    action: str                      # "recover" or "stop"
    names: tuple[str, ...] = field(default=())

    def to_dict(self) -> dict[str, Any]:
        return {"time": self.time, "joint": self.joint, "servo_id": self.servo_id,
                "flags": self.flags, "names": list(self.names), "action": self.action}


def classify(exc: BaseException) -> str | None:
    """``"alert"``, ``"adapter"``, ``"comm"`` or ``None`` (not a fault of the head: a bug)."""
    if isinstance(exc, HardwareAlert):
        return "alert"
    if isinstance(exc, (ServoTimeout, CorruptPacket, ServoError)):
        return "comm"
    if isinstance(exc, PortError) or (isinstance(exc, OSError)
                                      and not isinstance(exc, TimeoutError)):
        return "adapter"
    if isinstance(exc, NeckError) and not isinstance(exc, FaultStop):
        return "comm"
    return None


class FaultMonitor:
    """The policy's state during one run. Driven by the server's thread only."""

    def __init__(self, policy: FaultPolicy | None = None):
        self.policy = policy if policy is not None else FaultPolicy()
        self.failed_cycles = 0            # transactions that failed after the bus's retries
        self.missed_samples = 0           # of those, reads a cycle rode out as missing samples
        self.cycles_ended = 0             # cycles a communication fault ended
        self.resumed = 0                  # decisions carried out again after a failed cycle
        self.extended_dwells = 0          # dwells that saw too little and were extended
        self.stalls = 0                   # moves that ended stalled short of the goal
        self.streak = 0                   # failures since the last good read
        self.streak_start: float | None = None
        self._silent_since: dict[int | None, float] = {}  # servo -> start of its silence
        self.last_error: BaseException | None = None
        self.outages = 0                  # streaks that ended with the head answering again
        self.longest_outage_s = 0.0
        self.reconfigured = 0
        self.recovered = 0
        self.alerts: list[AlertRecord] = []
        self.client_errors: list[dict[str, str]] = []
        self._recoveries: deque[float] = deque()
        self.blocked = 0                  # blocks after an overload or a stall
        self.voltage_warnings: list[dict[str, Any]] = []
        self._volt_out: dict[str | None, int] = {}   # joint -> reads in a row out of range

    # -- communication ---------------------------------------------------------------

    def silence(self, now: float) -> float:
        """How long the current failure streak has lasted at ``now`` (0: none)."""
        start = self.streak_start
        return 0.0 if self.streak == 0 or start is None else now - start

    def comm_failed(self, exc: BaseException, now: float) -> None:
        """Count a failed transaction; :class:`ServoLost` once the grace period is over."""
        self.failed_cycles += 1
        if self.streak == 0:
            self.streak_start = now
            self._silent_since = {}
        self.streak += 1
        self.last_error = exc
        sid = getattr(exc, "servo_id", None)
        if isinstance(exc, (CorruptPacket, ServoError)):
            self._silent_since.pop(sid, None)   # it answered, if damaged: not silent
            silent = 0.0
        else:
            silent = now - self._silent_since.setdefault(sid, now)
        p = self.policy
        if self.streak >= p.lost_after_failures and silent >= p.lost_after_s:
            who = f"servo {sid}" if sid is not None else "the head"
            raise ServoLost(f"{who} has not answered for {silent:.1f} s ({self.streak} failed "
                            f"transactions; grace {p.lost_after_s:g} s): {exc}",
                            servo_id=sid, silent_s=silent, failures=self.streak,
                            last_error=exc) from exc
        if self.streak == 1:
            logger.warning("transaction failed, the loop goes on: %s", exc)
        else:
            logger.debug("transaction failed again (%d in a row): %s", self.streak, exc)

    def comm_ok(self, now: float) -> float:
        """A good read: ends a streak. Returns how long the head was silent (0 if it was not)."""
        if self.streak == 0:
            return 0.0
        silent = now - (self.streak_start if self.streak_start is not None else now)
        logger.warning("the head answers again after %.2f s (%d failed transactions)",
                       silent, self.streak)
        self.outages += 1
        self.longest_outage_s = max(self.longest_outage_s, silent)
        self.streak, self.streak_start = 0, None
        return silent

    # -- hardware alerts ----------------------------------------------------------------

    def alert(self, joint: str | None, servo_id: int | None, flags: int, now: float) -> AlertRecord:
        """Record an alert and decide: ``record.action`` is ``"recover"`` or ``"stop"``."""
        names = decode_hardware_error(flags)
        p = self.policy
        window = self._recoveries
        while window and window[0] <= now - p.recovery_window_s:
            window.popleft()
        curable = bool(names) and set(names) <= p.recover_alerts
        action = "recover" if curable and len(window) < p.max_recoveries else "stop"
        if action == "recover":
            window.append(now)
        record = AlertRecord(now, joint, servo_id, flags, action, names)
        self.alerts.append(record)
        what = ", ".join(names) or f"flags 0x{flags:02x}"
        if action == "recover":
            logger.warning("hardware alert on the %s servo (ID %s): %s; recovering (%d of %d "
                           "in %g s)", joint, servo_id, what, len(window), p.max_recoveries,
                           p.recovery_window_s)
        elif curable:
            logger.error("hardware alert on the %s servo (ID %s): %s; %d recoveries in %g s "
                         "already: stopping", joint, servo_id, what, len(window),
                         p.recovery_window_s)
        else:
            logger.error("hardware alert on the %s servo (ID %s): %s; the policy does not "
                         "recover from it: stopping", joint, servo_id, what)
        return record

    def alert_stop(self, record: AlertRecord, cause: BaseException | None = None) -> AlertStop:
        what = ", ".join(record.names) or f"flags 0x{record.flags:02x}"
        p = self.policy
        if cause is not None:
            why = f"recovery failed: {cause}"
        elif set(record.names) <= p.recover_alerts:
            why = f"more than {p.max_recoveries} recoveries in {p.recovery_window_s:g} s"
        else:
            curable = ", ".join(sorted(p.recover_alerts)) or "nothing"
            why = f"the policy recovers only from {curable}"
        return AlertStop(f"hardware alert on the {record.joint} servo (ID {record.servo_id}): "
                         f"{what} ({why}); torque is off", servo_id=record.servo_id,
                         joint=record.joint, flags=record.flags, recoveries=self.recovered)

    # -- input voltage -------------------------------------------------------------------

    def voltage(self, joint: str | None, servo_id: int | None, volts: float,
                window: tuple[float, float], now: float) -> dict[str, Any] | None:
        """One read's Present Input Voltage of ``joint``: the warning (a dict) on the
        ``voltage_reads``-th read in a row outside ``window``, else ``None``."""
        lo, hi = window
        if lo <= volts <= hi:
            if self._volt_out.pop(joint, 0) >= self.policy.voltage_reads:
                logger.warning("the %s servo (ID %s) input voltage is back in range: %.1f V",
                               joint, servo_id, volts)
            return None
        n = self._volt_out[joint] = self._volt_out.get(joint, 0) + 1
        if n != self.policy.voltage_reads:
            return None
        warning = {"time": now, "joint": joint, "servo_id": servo_id, "flags": 0,
                   "names": ["input voltage"], "action": "warn", "voltage": volts,
                   "window": [lo, hi]}
        self.voltage_warnings.append(warning)
        logger.warning("the %s servo (ID %s) input voltage is %.1f V, outside %.1f..%.1f V "
                       "(%d reads); no alert is raised (Shutdown setting), the run goes on",
                       joint, servo_id, volts, lo, hi, n)
        return warning

    # -- clients -------------------------------------------------------------------------

    def client_failed(self, client: str, exc: BaseException) -> None:
        # Called on whichever thread delivered the graph event; list.append is atomic.
        self.client_errors.append({"client": client, "error": f"{type(exc).__name__}: {exc}"})

    # -- reporting -------------------------------------------------------------------------

    def counters(self) -> dict[str, Any]:
        return {"failed_cycles": self.failed_cycles, "missed_samples": self.missed_samples,
                "cycles_ended": self.cycles_ended, "resumed": self.resumed,
                "extended_dwells": self.extended_dwells, "stalls": self.stalls,
                "outages": self.outages,
                "longest_outage_s": self.longest_outage_s, "reconfigured": self.reconfigured,
                "alerts": len(self.alerts), "recoveries": self.recovered,
                "client_errors": len(self.client_errors), "blocked": self.blocked,
                "voltage_warnings": len(self.voltage_warnings)}
