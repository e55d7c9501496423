"""The attention system as one object: what a program embeds to make a real head attend.

:class:`AttentionSystem` builds, for a kg graph and a connected head, the clients (one per
stimulus type), the :class:`attention.server.AttentionServer` with its policy and fault
policy, the metrics and the one thread the loop runs in; it starts and stops them
together, brings the head to rest at the end, and offers the live :class:`SystemStatus`
and the summary (the ``neck simulate --json`` object plus fault counters). The user's
code then only writes the graph, from any thread. The caller owns the head and the graph.
A scene to play and its summary's reporters come in as objects
(:class:`attention.scene.Scene`): the runtime never imports the experiment harness.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

from neck_driver.errors import NeckError

from .clients import make_clients
from .faults import AdapterLost, AlertStop, FaultPolicy, FaultStop, ServoLost, graph_health_hook
from .ignored import IgnoredTargets
from .kinematics import HeadModel
from .metrics import Metrics
from .policies import Policy, make_policy, policy_names
from .scene import Reporter, Scene, no_scene_reporter
from .server import AttentionServer, Head, ServerListener
from .status import StatusRecorder, SystemStatus
from .summary import RunResult

__all__ = ["AttentionSystem", "SystemStatus"]

logger = logging.getLogger("attention.system")

_GRAPH_METHODS = ("subscribe", "transform", "can_transform", "edges", "get_node", "has_node")


class _Run:
    """Everything of one start..stop."""

    def __init__(self, server: AttentionServer, metrics: Metrics, recorder: StatusRecorder,
                 duration: float | None, counters0: dict[str, int]):
        self.server, self.metrics, self.recorder = server, metrics, recorder
        self.duration = duration
        self.counters0 = counters0
        self.clients: list[Any] = []
        self.ignored: IgnoredTargets | None = None
        self.t0: float | None = None
        self.t_end: float | None = None
        self.wall0 = time.perf_counter()
        self.wall = 0.0
        self.ready = threading.Event()     # the first sample was taken (or the run ended)
        self.done = threading.Event()
        self.started = False
        self.stop_reason: str | None = None
        self.error: BaseException | None = None
        self.summary: dict[str, Any] | None = None


class AttentionSystem:
    """Clients + server + metrics + the loop's thread over ``graph`` and ``neck``.

    ``policy`` is a registered name (``neck simulate --help`` lists them) or a
    :class:`attention.policies.Policy`; ``faults`` a :class:`attention.faults.FaultPolicy`.
    ``scenario`` (an :class:`attention.scene.Scene`, such as a loaded scenario file) makes
    the loop apply its events at their times from the start (what ``neck run`` does) and
    names the summary. ``clients`` limits the stimulus types (default: every registered
    client), ``client_points`` gives per-type point lists. ``listeners`` are extra
    :class:`ServerListener` hooks and ``hooks`` callables ``hook(now)`` run at every tick
    (both on the loop's thread); ``server_options`` go to :class:`AttentionServer`.

    ``rest`` is where the head goes at the end: ``"config"`` the head file's ``rest`` pose
    (else it holds), ``None`` hold, ``(pan, tilt)`` there; a run that ended with the torque
    off, a servo lost or the port failed does not move.

    ``reporters`` add keys to the summary as they do for
    :func:`attention.trials.simulate.simulate`: each is called ``reporter(system, report)``
    with this system (its ``scenario``, ``config``, ``dwell``) and the metrics report. The
    default (``None``) is the scene's own - its lower bound: ``neck simulate --json``'s
    ``lower_bound_s``, ``lower_bound`` and ``bound_ratio`` - and without a scene those
    keys, null; ``()`` adds nothing.
    """

    def __init__(self, graph: Any, neck: Head, config: Any = None, policy: Policy | str = "paper",
                 clock: Any = None, *, robot: str | None = None, scenario: Scene | None = None,
                 clients: Sequence[str] | None = None, client_points: dict | None = None,
                 faults: FaultPolicy | None = None, rest: Any = "config", dwell: float = 1.0,
                 tick: float = 0.025, seed: int = 0, rest_timeout_s: float = 5.0,
                 listeners: Sequence[ServerListener] = (),
                 hooks: Sequence[Callable[[float], None]] = (), name: str | None = None,
                 reporters: Sequence[Reporter] | None = None,
                 **server_options: Any):
        missing = [m for m in _GRAPH_METHODS if not callable(getattr(graph, m, None))]
        if missing:
            raise TypeError(f"graph must be a kg graph (kg.Graph or a subclass); "
                            f"{type(graph).__name__} has no {', '.join(missing)}")
        if isinstance(policy, str) and policy not in policy_names():
            raise ValueError(f"unknown policy {policy!r}; known: {', '.join(policy_names())}")
        if faults is not None and not isinstance(faults, FaultPolicy):
            raise TypeError(f"faults must be a FaultPolicy, got {faults!r}")
        if rest not in ("config", None) and not (isinstance(rest, (tuple, list))
                                                 and len(rest) == 2):
            raise ValueError(f"rest must be 'config', None or (pan, tilt), got {rest!r}")
        self.graph = graph
        self.neck = neck
        self.config = config if config is not None else neck.config
        self.clock = clock if clock is not None else neck.clock
        self.policy = policy
        self.scenario = scenario
        self.robot = robot or (scenario.robot if scenario is not None else "robot")
        self.client_types = list(clients) if clients is not None else None
        self.client_points = dict(client_points if client_points is not None else
                                  (scenario.client_points if scenario is not None else {}))
        self.faults = faults if faults is not None else FaultPolicy()
        self.rest = rest
        self.dwell, self.tick, self.seed = float(dwell), float(tick), int(seed)
        self.rest_timeout_s = float(rest_timeout_s)
        self.listeners = list(listeners)
        self.hooks = list(hooks)
        if reporters is None:
            reporters = (scenario.summary_reporters() if scenario is not None
                         else (no_scene_reporter,))
        self.reporters = list(reporters)
        self.name = name or (scenario.name if scenario is not None else "embedded")
        self.server_options = server_options
        self.head = HeadModel.from_config(self.config)
        self._lock = threading.Lock()
        self._thread: threading.Thread | None = None
        self._run: _Run | None = None
        # A bad option fails here, in the caller's thread, before anything moves.
        self._build(None).server.close()

    # -- lifecycle ------------------------------------------------------------------

    def start(self, duration: float | None = None) -> AttentionSystem:
        """Start the loop in its thread; return after its first state read.

        ``duration`` (seconds of the clock) ends the run by itself; ``None`` runs until
        :meth:`stop`. Raises if the loop could not begin (e.g. the head does not answer
        within the grace period); later faults end the run and show in :attr:`error`.
        """
        if self.running:
            raise RuntimeError("the attention system is already running")
        if self._thread is not None:
            self._thread.join()  # a run that ended by itself and was never stopped
        run = self._build(duration)
        self._run = run
        self._thread = threading.Thread(target=self._body, args=(run,), name="attention-server",
                                        daemon=True)
        self._thread.start()
        run.ready.wait()
        if not run.started:
            self._thread.join()
            self._thread = None
            assert run.error is not None
            raise run.error
        return self

    def run(self, duration: float) -> dict[str, Any]:
        """Run for ``duration`` seconds of the clock in the calling thread; the summary."""
        if self.running:
            raise RuntimeError("the attention system is already running")
        run = self._build(duration)
        self._run = run
        self._body(run)
        return run.summary  # type: ignore[return-value]

    def stop(self, timeout: float | None = 30.0, *, reason: str = "stop") -> dict[str, Any] | None:
        """End the run (idempotent): the loop stops at its next tick, the head goes to rest,
        the thread is joined. Returns the summary (``None`` if never started)."""
        run = self._run
        if run is None:
            return None
        if not run.done.is_set():
            if run.stop_reason is None:
                run.stop_reason = reason
            run.server.request_stop()
        thread = self._thread
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout)
            if thread.is_alive():
                raise RuntimeError(f"the attention loop did not stop within {timeout} s")
            self._thread = None
        return run.summary

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the run ends by itself (duration or fault); True if it has."""
        run = self._run
        return True if run is None else run.done.wait(timeout)

    @property
    def running(self) -> bool:
        run = self._run
        return run is not None and run.started and not run.done.is_set()

    @property
    def times(self) -> tuple[float | None, float | None]:
        """The last run's start and end on the clock (``None`` until known): the metrics'
        interval, which a recording keeps to replay them."""
        run = self._run
        return (None, None) if run is None else (run.t0, run.t_end)

    @property
    def error(self) -> BaseException | None:
        """What ended the last run, if it was not a clean stop (a FaultStop, or a bug)."""
        return self._run.error if self._run is not None else None

    def __enter__(self) -> AttentionSystem:
        if not self.running:
            self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- what a user reads ------------------------------------------------------------

    def status(self) -> SystemStatus:
        """The live state (from any thread)."""
        run = self._run
        if run is None or run.t0 is None:
            return SystemStatus(running=False)
        rec = run.recorder
        now = run.t_end if run.t_end is not None else self.clock.now()
        with self._lock:
            report = run.metrics.report(now)
            points = run.metrics.live_points
        return SystemStatus(
            running=self.running, time_s=now - run.t0, target=rec.target,
            target_pose=rec.pose, head=rec.head, points=points, attended=report.attended,
            max_unattended_s=report.unattended_s["max"], cycles=run.server.cycles,
            alerts=tuple(rec.alerts), counters=self._counters(run),
            error=str(run.error) if run.error is not None else None)

    def summary(self) -> dict[str, Any] | None:
        """The final summary once stopped (``neck simulate --json``'s keys plus ``faults``,
        ``alerts``, ``client_errors``, ``stopped``, ``error``, ``clock``); mid-run, the
        summary so far."""
        run = self._run
        if run is None:
            return None
        if run.summary is not None:
            return run.summary
        if run.t0 is None:
            return None
        return self._summarize(run, self.clock.now())

    # -- internals ------------------------------------------------------------------

    def _build(self, duration: float | None) -> _Run:
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        policy = make_policy(self.policy) if isinstance(self.policy, str) else self.policy
        metrics = Metrics(self.head, settle_velocity=self.server_options.get("settle_velocity",
                                                                             0.05))
        recorder = StatusRecorder(metrics, self._lock)
        server = AttentionServer(self.graph, self.neck, config=self.config, policy=policy,
                                 clock=self.clock, robot=self.robot, dwell=self.dwell,
                                 tick=self.tick, seed=self.seed, rest=self.rest,
                                 faults=self.faults, listeners=[recorder, *self.listeners],
                                 **self.server_options)
        return _Run(server, metrics, recorder, duration, dict(self.neck.counters))

    def _body(self, run: _Run) -> None:
        server = run.server
        try:
            server.claim()
            run.t0 = run.recorder.t0 = self.clock.now()
            run.metrics.start(run.t0)
            if self.scenario is not None:
                server.tick_hooks.append(self.scenario.tick_hook(self.graph, run.t0))
            health = graph_health_hook(self.graph)
            if health is not None:     # a replica that stopped merging ends the run
                server.tick_hooks.append(health)
            server.tick_hooks.extend(self.hooks)
            run.clients = make_clients(self.graph, server, clock=self.clock,
                                       points=self.client_points, types=self.client_types,
                                       on_error=lambda c, e: server.faults.client_failed(
                                           c.type_name, e))
            run.ignored = IgnoredTargets(self.graph, [c.type_name for c in run.clients],
                                         listeners=server.listeners, clock=self.clock)
            try:
                server.start()
            except Exception as exc:
                server.ride_out(exc)
            run.started = True
            run.ready.set()
            t_end = math.inf if run.duration is None else run.t0 + run.duration
            server.run_until(t_end)
        except FaultStop as exc:
            run.error = exc
            logger.error("the attention run ends: %s", exc)
        except Exception as exc:
            run.error = exc
            logger.exception("the attention loop failed")
        finally:
            try:
                self._shutdown(run)
            finally:
                run.done.set()
                run.ready.set()

    def _shutdown(self, run: _Run) -> None:
        # The run ends when the loop does; resting the head is not part of the trial.
        t_end = self.clock.now()
        wall = time.perf_counter() - run.wall0
        for client in run.clients:
            client.close(remove_points=False)
        if run.ignored is not None:
            run.ignored.close()
        run.server.close()
        if run.started:
            self._rest(run.error)
        run.t_end, run.wall = t_end, wall
        if run.stop_reason is None:
            run.stop_reason = "fault" if run.error is not None else "duration"
        run.summary = self._summarize(run, run.t_end)

    def _rest(self, error: BaseException | None) -> None:
        if isinstance(error, (AlertStop, AdapterLost, ServoLost)):
            return  # torque is off, or there is nobody to talk to
        pose = getattr(self.config, "rest", None) if self.rest == "config" else self.rest
        try:
            self.neck.stop()
            if pose is None:
                return
            # Hold first: a goal sent mid-move is re-planned by the servo from its present
            # velocity with the new move's acceleration, which the two-joint plan may have
            # scaled far down for the shorter joint (seconds instead of a fraction of one).
            self.neck.wait(timeout=self.rest_timeout_s)
            arrival = self.neck.move_to(float(pose[0]), float(pose[1]))
            self.neck.wait(timeout=max(0.0, arrival - self.clock.now()) + self.rest_timeout_s)
        except NeckError as exc:
            logger.warning("could not bring the head to rest: %s", exc)

    def _counters(self, run: _Run) -> dict[str, Any]:
        bus = {k: v - run.counters0.get(k, 0) for k, v in self.neck.counters.items()
               if k != "alerts"}
        return {**bus, **run.server.faults.counters()}

    def _summarize(self, run: _Run, t_end: float) -> dict[str, Any]:
        server = run.server
        with self._lock:
            report = run.metrics.report(t_end, points_ever_unreachable=server.ever_unreachable)
        policy = server.policy
        error = run.error
        extra = {
            "clock": "simulated" if getattr(self.clock, "simulated", False) else "real",
            "stopped": run.stop_reason or "running",
            "error": None if error is None else {
                "type": type(error).__name__, "kind": getattr(error, "kind", None),
                "message": str(error)},
            "faults": self._counters(run),
            "alerts": [dict(a) for a in run.recorder.alerts],
            "client_errors": list(server.faults.client_errors),
        }
        for reporter in self.reporters:   # outside the lock: status() stays live meanwhile
            try:
                extra.update(reporter(self, report))
            except Exception:             # a report must not cost the run its summary
                logger.exception("summary reporter %r failed", reporter)
        wall = run.wall if run.t_end is not None else time.perf_counter() - run.wall0
        return RunResult(
            self.name, policy.name or type(policy).__name__,
            t_end - (run.t0 if run.t0 is not None else t_end), report,
            wall, server.cycles, self.seed, self.tick, self.dwell,
            self.scenario.moving if self.scenario is not None else None, extra,
            run.ignored.ignored if run.ignored is not None else []).summary()
