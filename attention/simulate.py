"""Simulated trials of the whole stack: scenario -> graph -> clients -> server -> Neck -> fake bus.

Owns :func:`simulate` (and :class:`Simulation`, the assembled stack it runs),
:class:`ScenarioPump`, which applies a scenario's events at their times and moves frames
that were given a velocity, :class:`MetricsRecorder`, the server listener that feeds
:class:`attention.metrics.Metrics`, and :class:`SimulationResult` with the summary that
``neck simulate --json`` prints.

Nothing is short-circuited: the clock is a ``SimClock``; the neck is a real
``neck_driver.neck.Neck`` connected to ``fake://NAME`` where NAME is a ``FakeBus`` of two
emulated servos registered for this run only; the emulated servos move on the same clock,
so the server's waits, the profile's move times and the measured states are the driver's.
It does not own the server loop, the metrics' definitions or printing.

The metric resolution is the server's tick (default 25 ms): the state is sampled through
``neck.state()`` at least every tick during moves and dwells (and exactly at arrivals, dwell
ends and scenario events, which the server wakes up for).
"""

from __future__ import annotations

import itertools
import os
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .clients import AttentionClient, make_clients
from .kinematics import HeadModel
from .metrics import Metrics, Report
from .policies import Policy, make_policy
from .scenario import EdgeSpec, Scenario, apply_event, load_scenario
from .server import AttentionServer, ServerListener

__all__ = ["simulate", "Simulation", "SimulationResult", "ScenarioPump", "MetricsRecorder",
           "build_fake_neck"]

_RUNS = itertools.count(1)


class MetricsRecorder(ServerListener):
    """Forwards the server's hooks to a :class:`Metrics`."""

    def __init__(self, metrics: Metrics):
        self.metrics = metrics

    def on_points_added(self, ids: Sequence[str], t: float) -> None:
        self.metrics.add_points(ids, t)

    def on_points_removed(self, ids: Sequence[str], t: float) -> None:
        self.metrics.remove_points(ids, t)

    def on_sample(self, t: float, state: Any, ids: Sequence[str], xyz: np.ndarray) -> None:
        self.metrics.sample(t, state.pan.position, state.tilt.position, state.pan.velocity,
                            state.tilt.velocity, ids, xyz)

    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None:
        self.metrics.attend(ids, t)

    def on_unreachable(self, pid: str, reason: str, t: float) -> None:
        self.metrics.unreachable(pid, reason, t)

    def on_watchdog(self, goal: tuple[float, float], state: Any, t: float) -> None:
        self.metrics.watchdog(t)


class ScenarioPump:
    """A server tick hook: applies due events, then moves the frames that have a velocity.

    A ``set_transform`` with ``velocity`` makes its frame move from the event's pose at
    that speed (in the source frame) until the next event that sets, removes or replaces
    that transform (or removes one of its nodes).
    """

    def __init__(self, scenario: Scenario, graph: Any, t0: float = 0.0):
        self.graph = graph
        self.t0 = t0
        self.events = deque(scenario.events)
        self.moving: dict[tuple[str, str], tuple[float, np.ndarray, np.ndarray, tuple]] = {}
        self.applied = 0

    def __call__(self, now: float) -> None:
        events = self.events
        while events and self.t0 + events[0].at <= now + 1e-9:
            ev = events.popleft()
            self._stop_motion(ev)
            apply_event(self.graph, ev)
            self.applied += 1
            if ev.action == "set_transform" and ev.velocity is not None:
                e = ev.edge
                self.moving[(e.source, e.target)] = (self.t0 + ev.at, np.array(e.xyz),
                                                     np.array(ev.velocity), e.rotation)
        for (source, target), (ts, xyz0, v, rotation) in self.moving.items():
            xyz = xyz0 + v * (now - ts)
            self.graph.set_transform(source, target, xyz=tuple(xyz.tolist()), **rotation)

    def next_due(self) -> float:
        """When the next event falls due (the server wakes up exactly then)."""
        return self.t0 + self.events[0].at if self.events else float("inf")

    def _stop_motion(self, ev: Any) -> None:
        if ev.action == "remove_node":
            for key in [k for k in self.moving if ev.id in k]:
                del self.moving[key]
        elif isinstance(ev.edge, EdgeSpec) and ev.edge.is_transform:
            self.moving.pop((ev.edge.source, ev.edge.target), None)


@dataclass
class SimulationResult:
    scenario: str
    policy: str
    duration_s: float
    report: Report
    wall_s: float
    cycles: int
    seed: int
    tick_s: float
    dwell_s: float
    moving: bool
    extra: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """The ``neck simulate --json`` object."""
        r = self.report

        def stats(d: dict[str, float]) -> dict[str, float]:
            return {"max": d["max"], "mean": d["mean"], "median": d["median"]}

        out = {
            "scenario": self.scenario,
            "policy": self.policy,
            "duration_s": self.duration_s,
            "points": r.points,
            "attended": r.attended,
            "unattended_s": stats(r.unattended_s),
            "unattended_observed_s": stats(r.unattended_observed_s),
            "epoch_times_s": r.epoch_times_s,
            "epoch_rotation_rad": [e["rotation"] for e in r.epochs],
            "fovea_fraction": r.fovea_fraction,
            "observed_fraction": r.observed_fraction,
            "rotation_rad": r.rotation_rad,
            "unreachable": r.unreachable,
            "watchdog": r.watchdog,
            "per_point_max_s": r.per_point_max_s,
            "per_point_max_observed_s": r.per_point_max_observed_s,
            "cycles": self.cycles,
            "samples": r.samples,
            "tick_s": self.tick_s,
            "dwell_s": self.dwell_s,
            "seed": self.seed,
            "moving": self.moving,
            "wall_s": self.wall_s,
        }
        out.update(self.extra)
        return out


def build_fake_neck(config: Any, clock: Any, *, seed: int = 0,
                    servo_options: dict[str, dict[str, Any]] | None = None) -> tuple[Any, str]:
    """A real ``Neck`` on a fresh ``fake://`` bus of two emulated servos; returns
    (neck, bus name). Unregister the name with ``neck_driver.fake.unregister_bus``.

    ``servo_options`` maps ``"pan"``/``"tilt"`` to extra ``EmulatedServo`` arguments
    (e.g. ``stops`` for hard stops that block the head, in tests of the watchdog).
    """
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus
    from neck_driver.neck import Neck

    opts = servo_options or {}
    servos = [EmulatedServo(j.id, j.model, baud=config.bus.baud, **opts.get(name, {}))
              for name, j in (("pan", config.pan), ("tilt", config.tilt))]
    bus = FakeBus(servos, clock=clock, seed=seed)
    name = f"attention-sim-{os.getpid()}-{next(_RUNS)}"
    register_bus(name, bus)
    try:
        neck = Neck.connect(f"fake://{name}", config, clock=clock)
    except BaseException:
        from neck_driver.fake import unregister_bus

        unregister_bus(name)
        raise
    return neck, name


class Simulation:
    """The assembled stack of one trial (exposed so that tools can inspect it)."""

    def __init__(self, scenario: Scenario, policy: Policy | str = "paper", *, seed: int = 0,
                 dwell: float = 1.0, tick: float = 0.025, record_timeline: bool = False,
                 settle_velocity: float = 0.05,
                 servo_options: dict[str, dict[str, Any]] | None = None, **server_options: Any):
        from neck_driver.clock import SimClock

        self.scenario = scenario
        self.config = scenario.head_config()
        self.clock = SimClock()
        self.graph = scenario.build_graph()
        self.policy = make_policy(policy) if isinstance(policy, str) else policy
        self.neck, self.bus_name = build_fake_neck(self.config, self.clock, seed=seed,
                                                   servo_options=servo_options)
        self.clients: list[AttentionClient] = []
        self.server = None
        try:
            from neck_driver.fake import get_bus

            self.bus = get_bus(self.bus_name)
            self.head = HeadModel.from_config(self.config)
            self.metrics = Metrics(self.head, settle_velocity=settle_velocity,
                                   record_timeline=record_timeline)
            self.server = AttentionServer(
                self.graph, self.neck, config=self.config, policy=self.policy, clock=self.clock,
                robot=scenario.robot, dwell=dwell, tick=tick, seed=seed,
                settle_velocity=settle_velocity, listeners=[MetricsRecorder(self.metrics)],
                **server_options)
            self.t0 = self.clock.now()
            self.metrics.start(self.t0)
            self.pump = ScenarioPump(scenario, self.graph, self.t0)
            self.clients = make_clients(self.graph, self.server, clock=self.clock,
                                        points=scenario.client_points)
            self.server.tick_hooks.append(self.pump)
        except BaseException:
            self.close()
            raise
        self.seed, self.dwell, self.tick = seed, dwell, tick

    def run(self, duration: float) -> Report:
        self.server.start()
        self.server.run_until(self.t0 + duration)
        return self.metrics.report(self.t0 + duration,
                                   points_ever_unreachable=self.server.ever_unreachable)

    def close(self) -> None:
        from neck_driver.fake import unregister_bus

        for c in self.clients:
            c.close(remove_points=False)
        if self.server is not None:
            self.server.close()
        try:
            self.neck.close()
        finally:
            unregister_bus(self.bus_name)

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def simulate(scenario: Scenario | str | Path, policy: Policy | str = "paper", *,
             duration: float | None = None, seed: int = 0, dwell: float = 1.0,
             tick: float = 0.025, record_timeline: bool = False,
             reporters: Sequence[Callable[[Simulation, Report], dict[str, Any]]] = (),
             **server_options: Any) -> SimulationResult:
    """Run one trial in simulated time and return its metrics.

    ``scenario`` is a :class:`Scenario` or a path (loaded and validated first: a bad file
    raises :class:`attention.scenario.ScenarioError` before anything is built).
    ``duration`` overrides the scenario's. Each of ``reporters`` is called with the
    finished :class:`Simulation` and its report, before the stack is closed; the keys it
    returns join the summary (e.g. a lower bound of the scene). ``server_options`` go to
    :class:`AttentionServer` (``arrive_tolerance``, ``watchdog_s``, ``rest``, ...).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    duration = scenario.duration if duration is None else float(duration)
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    wall0 = time.perf_counter()
    with Simulation(scenario, policy, seed=seed, dwell=dwell, tick=tick,
                    record_timeline=record_timeline, **server_options) as sim:
        report = sim.run(duration)
        wall = time.perf_counter() - wall0
        name = sim.policy.name or type(sim.policy).__name__
        cycles = sim.server.cycles
        extra: dict[str, Any] = {}
        for reporter in reporters:
            extra.update(reporter(sim, report))
    return SimulationResult(scenario.name, name, duration, report, wall, cycles, seed, tick, dwell,
                            scenario.moving, extra)
