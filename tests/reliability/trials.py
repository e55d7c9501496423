"""Attention trials under injected faults, checked as they run (tests and ``tools/soak.py``).

``run_trial(...)`` assembles the whole simulated stack (``attention.trials.simulate.Simulation``:
graph, clients, server with its fault policy, a real ``Neck`` on ``fake://``, emulated
servos, ``SimClock``), injects faults, runs it and returns a flat report. Three observers
run at every server sample:

* ``LineFaults``, the bus's ``reply_filter``: each byte of each reply is corrupted (one
  flipped bit) with probability ``byte_error`` and each reply dropped with probability
  ``drop``; optionally garbage before a reply and truncated replies. Counted by kind.
* ``Genuine``, a ``ServerListener``: every attend event is checked against the physical
  head - the emulated servos' own positions at that moment (not what the driver read over
  the faulty line), through the configuration's units and the head's kinematics: each
  credited point must be in the fovea of the physical pose at the attend time, or (points
  credited for being seen during a fixation) at a sample of that fixation.
* ``wire.WireChecker``, drained at every sample: the history never grows and every
  instruction is checked.

``events`` are ``(time, action)`` pairs run by a server tick hook at exactly that simulated
time; ``action(sim)`` may vanish a servo, trip an alert, heat one up.
"""

from __future__ import annotations

import math
import random
import resource
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from wire import WireChecker, check_history  # conftest

from attention.server import ServerListener
from attention.trials.scenario_file import bundled_scenarios, load_scenario
from attention.trials.simulate import Simulation
from neck_driver.control_table import Reg


class LineFaults:
    """A ``FakeBus.reply_filter`` that damages the servo side of the line, and counts."""

    def __init__(self, byte_error: float = 0.0, drop: float = 0.0, *, garbage: float = 0.0,
                 truncate: float = 0.0, seed: int = 0):
        self.byte_error, self.drop, self.garbage, self.truncate = byte_error, drop, garbage, \
            truncate
        self.rng = random.Random(seed)
        self._log1p = math.log1p(-byte_error) if byte_error else 0.0
        self.counts = {"replies": 0, "dropped_replies": 0, "corrupted_replies": 0,
                       "corrupted_bytes": 0, "garbage_replies": 0, "truncated_replies": 0}

    def _gap(self) -> int:
        # Bytes until the next corrupted one (geometric): one random number per hit.
        return int(math.log(1.0 - self.rng.random()) / self._log1p)

    def __call__(self, packet: bytes, ready: float) -> bytes | None:
        c, rng = self.counts, self.rng
        c["replies"] += 1
        if self.drop and rng.random() < self.drop:
            c["dropped_replies"] += 1
            return None
        if self.byte_error:
            i = self._gap()
            if i < len(packet):
                out = bytearray(packet)
                while i < len(out):
                    out[i] ^= 1 << rng.randrange(8)
                    c["corrupted_bytes"] += 1
                    i += 1 + self._gap()
                c["corrupted_replies"] += 1
                packet = bytes(out)
        if self.truncate and rng.random() < self.truncate:
            c["truncated_replies"] += 1
            packet = packet[:rng.randrange(1, len(packet))]
        if self.garbage and rng.random() < self.garbage:
            c["garbage_replies"] += 1
            packet = bytes(rng.randrange(256) for _ in range(rng.randint(1, 8))) + packet
        return packet


class Genuine(ServerListener):
    """Checks every attend event against the emulated servos' physical positions."""

    def __init__(self, sim: Simulation, wire: WireChecker | None = None):
        self.sim = sim
        self.t0 = sim.t0
        self.server = sim.server
        self.wire = wire
        self.units = {name: j.units for name, j in sim.config.joints.items()}
        self.servos = {name: sim.bus.servo(j.id) for name, j in sim.config.joints.items()}
        self.seen: set[str] = set()          # seen at the physical pose this fixation
        self.credits = {"at_attend": 0, "during_fixation": 0}
        self.false: list[tuple[float, str, str, tuple[float, float]]] = []
        self.events = 0
        self.times: list[float] = []          # attend event times (simulated)
        self.faults: list[tuple[float, str, dict]] = []

    def physical_pose(self) -> tuple[float, float]:
        return tuple(self.units[n].to_rad(self.servos[n].get(Reg.PRESENT_POSITION))
                     for n in ("pan", "tilt"))

    def _fovea(self, ids: Sequence[str]) -> np.ndarray:
        pan, tilt = self.physical_pose()
        store = self.server.store
        xyz = self.server.positions()
        rows = np.array([store.index(pid) for pid in ids], dtype=np.intp)
        return self.sim.head.in_fovea(pan, tilt, xyz[rows])

    def on_fixation(self, decision: Any, t: float) -> None:
        self.seen = set()

    def on_sample(self, t: float, state: Any, ids: Sequence[str], xyz: np.ndarray) -> None:
        if self.wire is not None:
            self.wire.drain(self.sim.bus)
        if len(ids):
            pan, tilt = self.physical_pose()
            inside = self.sim.head.in_fovea(pan, tilt, xyz)
            self.seen.update(ids[int(i)] for i in np.flatnonzero(inside))

    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None:
        self.events += len(ids)
        self.times.append(t)
        inside = self._fovea(ids)
        for pid, ok in zip(ids, inside):
            if ok:
                self.credits["at_attend"] += 1
            elif how == "fovea" and pid in self.seen:
                self.credits["during_fixation"] += 1
            else:
                self.false.append((t, pid, how, self.physical_pose()))

    def on_fault(self, kind: str, info: dict, t: float) -> None:
        self.faults.append((t, kind, dict(info)))
        if kind == "alert" and self.wire is not None and info.get("servo_id") is not None:
            self.wire.note_alert(info["servo_id"])


class Events:
    """A server tick hook that runs ``action(sim)`` at each (time, action), exactly then."""

    def __init__(self, sim: Simulation, events: Sequence[tuple[float, Callable]]):
        self.sim = sim
        self.todo = sorted(events, key=lambda e: e[0])
        self.done: list[tuple[float, float, str]] = []

    def next_due(self) -> float:
        return self.sim.t0 + self.todo[0][0] if self.todo else math.inf

    def __call__(self, now: float) -> None:
        while self.todo and self.sim.t0 + self.todo[0][0] <= now + 1e-9:
            at, action = self.todo.pop(0)
            action(self.sim)
            self.done.append((at, now - self.sim.t0, getattr(action, "__name__", "event")))


@dataclass
class TrialResult:
    report: dict[str, Any]
    genuine: Genuine
    wire: WireChecker
    line: LineFaults
    events: Events
    error: BaseException | None = None
    sim: Any = field(default=None, repr=False)


def scenario(name: str = "exp1"):
    return load_scenario(bundled_scenarios()[name])


def run_trial(duration: float, *, scene: str = "exp1", policy: str = "paper", seed: int = 0,
              byte_error: float = 0.0, drop: float = 0.0, garbage: float = 0.0,
              truncate: float = 0.0, events: Sequence[tuple[float, Callable]] = (),
              servo_options: dict | None = None, keep: bool = False,
              setup: Callable[[Simulation], None] | None = None) -> TrialResult:
    """Run one trial; faults that end the run are caught and returned in ``error``."""
    sc = scenario(scene)
    wall0 = time.perf_counter()
    sim = Simulation(sc, policy, seed=seed, servo_options=servo_options)
    try:
        wire = check_history(sim.bus, sim.config)   # what connect sent, from the factory
        sim.bus.history = type(sim.bus.history)(maxlen=10_000)  # then drained every sample
        line = LineFaults(byte_error, drop, garbage=garbage, truncate=truncate, seed=seed)
        sim.bus.reply_filter = line
        genuine = Genuine(sim, wire)
        sim.server.listeners.append(genuine)
        ev = Events(sim, events)
        sim.server.tick_hooks.append(ev)
        if setup is not None:
            setup(sim)
        error = None
        try:
            rep = sim.run(duration)
        except Exception as exc:  # a FaultStop ends the run: reported, not raised
            error = exc
            rep = sim.metrics.report(sim.clock.now(),
                                     points_ever_unreachable=sim.server.ever_unreachable)
        wire.drain(sim.bus)
        report = {
            "simulated_s": sim.clock.now() - sim.t0,
            "wall_s": time.perf_counter() - wall0,
            "attended": rep.attended,
            "attend_events_checked": genuine.events,
            "false_attends": len(genuine.false),
            "credits": dict(genuine.credits),
            "max_unattended_s": rep.unattended_s["max"],
            "mean_unattended_s": rep.unattended_s["mean"],
            "watchdog": rep.watchdog,
            "cycles": sim.server.cycles,
            "bus": dict(sim.neck.counters),
            "faults": sim.server.faults.counters(),
            "alerts": [a.to_dict() for a in sim.server.faults.alerts],
            "injected": dict(line.counts, events=[e[2] for e in ev.done]),
            "wire": wire.summary(),
            "error": None if error is None else f"{type(error).__name__}: {error}",
            "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        }
        return TrialResult(report, genuine, wire, line, ev, error, sim if keep else None)
    finally:
        sim.bus.reply_filter = None
        if not keep:
            sim.close()
