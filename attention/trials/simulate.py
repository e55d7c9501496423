"""Simulated trials of the whole stack: scenario -> graph -> clients -> server -> Neck -> fake bus.

:func:`simulate` runs one trial (:class:`Simulation` is the assembled stack) and returns
its :class:`attention.summary.RunResult`. Nothing is short-circuited: the clock is a
``SimClock``, the head a real ``neck_driver.neck.Neck`` on ``fake://NAME``, a ``FakeBus``
of two emulated servos registered for this run only and moving on the same clock; so the
server's waits, the profile's move times and the measured states are the driver's. The
metrics' resolution is the server's tick: the state is sampled at least every tick, and
exactly at arrivals, dwell ends and scenario events.
"""

from __future__ import annotations

import itertools
import os
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from neck_driver.neck import Neck

from ..clients import CLIENTS, AttentionClient, make_clients
from ..ignored import IgnoredTargets
from ..kinematics import HeadModel
from ..metrics import Metrics, Report
from ..policies import Policy, make_policy
from ..scene import TickHook
from ..server import AttentionServer, ServerListener
from ..summary import MetricsRecorder, RunResult
from .scenario import Scenario
from .scenario_file import load_scenario

__all__ = ["Simulation", "build_fake_neck", "dynamics_options", "simulate"]

_RUNS = itertools.count(1)


def build_fake_neck(config: Any, clock: Any, *, seed: int = 0,
                    servo_options: dict[str, dict[str, Any]] | None = None) -> tuple[Neck, str]:
    """A real ``Neck`` on a fresh ``fake://`` bus of two emulated servos; returns
    (neck, bus name). Unregister the name with ``neck_driver.fake.unregister_bus``.

    ``servo_options`` maps ``"pan"``/``"tilt"`` to extra ``EmulatedServo`` arguments
    (e.g. ``stops`` for hard stops that block the head, in tests of the watchdog).
    """
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus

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


def dynamics_options(dynamics: str = "ideal", load: str | None = None
                     ) -> dict[str, dict[str, Any]]:
    """``servo_options`` that put both joints on an emulator model (``ideal``, ``motor``)
    carrying ``load`` (``horn``, ``camera``; the model's default when None). Both names
    are checked here, so a bad one is a ``ValueError`` naming the allowed ones before
    anything is built."""
    from neck_driver.fake.dynamics import check_name
    from neck_driver.fake.plant import load_by_name

    opts: dict[str, Any] = {"dynamics": check_name(dynamics)}
    if load is not None:
        load_by_name(load)
        opts["load"] = load
    return {"pan": dict(opts), "tilt": dict(opts)}


class Simulation:
    """The assembled stack of one trial (exposed so that tools can inspect it)."""

    def __init__(self, scenario: Scenario, policy: Policy | str = "paper", *, seed: int = 0,
                 dwell: float = 1.0, tick: float = 0.025, record_timeline: bool = False,
                 settle_velocity: float = 0.05,
                 servo_options: dict[str, dict[str, Any]] | None = None,
                 listeners: Sequence[ServerListener] = (), hooks: Sequence[TickHook] = (),
                 **server_options: Any):
        from neck_driver.clock import SimClock

        self.scenario = scenario
        self.config = scenario.head_config()
        self.clock = SimClock()
        self.graph = scenario.build_graph()
        self.policy = make_policy(policy) if isinstance(policy, str) else policy
        self.neck, self.bus_name = build_fake_neck(self.config, self.clock, seed=seed,
                                                   servo_options=servo_options)
        self.clients: list[AttentionClient] = []
        self.ignored: IgnoredTargets | None = None
        server: AttentionServer | None = None
        try:
            from neck_driver.fake import get_bus

            self.bus = get_bus(self.bus_name)
            self.head = HeadModel.from_config(self.config)
            self.metrics = Metrics(self.head, settle_velocity=settle_velocity,
                                   record_timeline=record_timeline)
            server = AttentionServer(
                self.graph, self.neck, config=self.config, policy=self.policy, clock=self.clock,
                robot=scenario.robot, dwell=dwell, tick=tick, seed=seed,
                settle_velocity=settle_velocity,
                listeners=[MetricsRecorder(self.metrics), *listeners],
                **server_options)
            self.t0 = self.clock.now()
            self.metrics.start(self.t0)
            self.pump = scenario.tick_hook(self.graph, self.t0)
            self.clients = make_clients(self.graph, server, clock=self.clock,
                                        points=scenario.client_points)
            self.ignored = IgnoredTargets(self.graph, list(CLIENTS),
                                          listeners=server.listeners, clock=self.clock)
            server.tick_hooks.append(self.pump)
            server.tick_hooks.extend(hooks)
        except BaseException:
            self._close(server)
            raise
        self.server = server
        self.seed, self.dwell, self.tick = seed, dwell, tick

    def run(self, duration: float) -> Report:
        self.server.start()
        self.server.run_until(self.t0 + duration)
        return self.metrics.report(self.t0 + duration,
                                   points_ever_unreachable=self.server.ever_unreachable)

    def close(self) -> None:
        self._close(self.server)

    def _close(self, server: AttentionServer | None) -> None:
        from neck_driver.fake import unregister_bus

        for c in self.clients:
            c.close(remove_points=False)
        if self.ignored is not None:
            self.ignored.close()
        if server is not None:
            server.close()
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
             listeners: Sequence[ServerListener] = (), hooks: Sequence[TickHook] = (),
             servo_options: dict[str, dict[str, Any]] | None = None,
             **server_options: Any) -> RunResult:
    """Run one trial in simulated time and return its metrics.

    ``scenario`` is a :class:`Scenario` or a path (loaded and validated first: a bad file
    raises :class:`attention.trials.scenario_file.ScenarioError` before anything is built).
    ``duration`` overrides the scenario's. Each of ``reporters`` is called with the
    finished :class:`Simulation` and its report, before the stack is closed; the keys it
    returns join the summary (e.g. a lower bound of the scene). ``listeners`` hear the
    server after the metrics do (other counts of the same run, a recording's feed), ``hooks``
    run at every tick after the scenario's events (a recorder, a live view, a pacer to wall
    time). ``servo_options`` go to :func:`build_fake_neck` (:func:`dynamics_options` for a
    model). ``server_options`` go to
    :class:`AttentionServer` (``arrive_tolerance``, ``watchdog_s``, ``rest``, ...).
    """
    if not isinstance(scenario, Scenario):
        scenario = load_scenario(scenario)
    duration = scenario.duration if duration is None else float(duration)
    if not duration > 0:
        raise ValueError(f"duration must be > 0 s, got {duration}")
    wall0 = time.perf_counter()
    with Simulation(scenario, policy, seed=seed, dwell=dwell, tick=tick,
                    record_timeline=record_timeline, listeners=listeners, hooks=hooks,
                    servo_options=servo_options,
                    **server_options) as sim:
        report = sim.run(duration)
        wall = time.perf_counter() - wall0
        name = sim.policy.name or type(sim.policy).__name__
        cycles = sim.server.cycles
        t0 = sim.t0
        extra: dict[str, Any] = {}
        for reporter in reporters:
            extra.update(reporter(sim, report))
        ignored = sim.ignored.ignored if sim.ignored is not None else []
    return RunResult(scenario.name, name, duration, report, wall, cycles, seed, tick, dwell,
                     scenario.moving, extra, ignored, t0=t0, t_end=t0 + duration)
