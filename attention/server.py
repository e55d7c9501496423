"""The attention server: keeps the points, picks fixations with a policy, drives the Neck.

Owns :class:`AttentionServer`, the loop of section 4 (Algorithm 1) over a real
``neck_driver.neck.Neck``: the point store and the clients' face to it, the policy's view,
the cycle, crediting, the rest pose and the run. One :meth:`AttentionServer.cycle`:

1. reads the measured head state (``neck.state()``);
2. recomputes every point's robot-frame position from the graph's current transforms
   (``graph.transform(frame, robot)``, once per frame, vectorised over its points) and the
   pan/tilt that centres it (:class:`attention.kinematics.HeadModel`); points that cannot be
   aimed at are reported as unreachable and hidden from the policy (never credited);
3. asks the policy for a :class:`attention.policies.Decision`;
4. credits ``credit_now`` (the paper's rule 3), commands ``neck.move_to``, waits until the
   arrival time it returns (the servo profile's prediction), checks arrival against the
   measured state, and keeps polling until a watchdog deadline; a head that does not
   arrive is reported and nothing is credited;
5. dwells (default 1.0 s), then credits the targets that still exist and, if the decision
   asks, every point seen in the fovea during the dwell (or during the move and the dwell).

Crediting increments a point's epoch; a new point joins the current round (it takes the
minimum epoch of the reachable points), and a point that becomes reachable again is lifted
to that round, so no point can be attended twice before every other point was.

All waiting goes through the clock in ticks of at most ``tick`` seconds; at every tick the
server runs its ``tick_hooks`` (a simulation applies scenario events there), reads the
state and hands a sample to the listeners. With no points it goes to the rest pose (if one is
configured) and holds still. It does not own the point geometry, the choice of fixation
(policies), the metrics or threads: :meth:`run_until` runs in the caller's thread, and
point changes that arrive on other threads are queued and applied at the next tick, so the
server's state and its listeners are only ever touched by that one thread
(:meth:`claim` makes another thread that one; :meth:`request_stop`, safe from any thread,
ends :meth:`run_until` at its next tick).

Faults: an error that ends a cycle goes to :meth:`handle_fault`, which applies the
:class:`attention.faults.FaultPolicy`: communication failures are ridden out at the loop's
rate, a hardware alert (seen on any state read) is recovered or stops the run, targets
behind a hard stop are blocked for a while after an overload, a lost servo or adapter ends
the run (:mod:`attention.fault_riding` says how).

The server's parts, one concept each: :mod:`attention.listeners` (:class:`ServerListener`,
re-exported here, and emitting events), :mod:`attention.positions` (robot-frame positions,
aim rates), :mod:`attention.reach` (unreachable points, overload blocks, the round a point
joins), :mod:`attention.view` (the policy's view), :mod:`attention.waiting` (ticks, hooks,
the run's end), and two mixins that act on the loop's state: :mod:`attention.moving` (a
move, its arrival check and watchdog) and :mod:`attention.fault_riding` (the fault checks
of each read, the fault policy applied).
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .fault_riding import FaultRiding, StateCheck
from .faults import FaultMonitor, FaultPolicy, FaultStop
from .kinematics import HeadModel
from .listeners import ServerListener, emit
from .movetime import MoveTimeModel
from .moving import Moving
from .points import AttentionPoint, parse_selector
from .policies import Context, Decision, HeadState, PointView, Policy, make_policy
from .positions import PointPositions
from .reach import BLOCKED, Reach  # noqa: F401 - BLOCKED: re-exported from its old home
from .store import PointStore
from .view import ViewBuilder
from .waiting import Deadline, Ticker

__all__ = ["AttentionServer", "ServerListener"]


class AttentionServer(Moving, FaultRiding):
    """The attention loop over ``graph`` and ``neck`` (see the module docstring)."""

    def __init__(self, graph: Any, neck: Any, *, config: Any = None, policy: Policy | str = "paper",
                 clock: Any = None, robot: str = "robot", dwell: float = 1.0, tick: float = 0.025,
                 arrive_tolerance: float = 0.01, settle_velocity: float = 0.05,
                 watchdog_s: float = 0.5, watchdog_factor: float = 0.5, idle_s: float = 0.1,
                 rest: Any = "config", seed: int = 0,
                 listeners: Sequence[ServerListener] = (), faults: FaultPolicy | None = None):
        config = config if config is not None else neck.config
        if not (dwell >= 0 and tick > 0 and idle_s > 0):
            raise ValueError("dwell must be >= 0, tick and idle_s > 0")
        self.graph = graph
        self.neck = neck
        self.config = config
        self.clock = clock if clock is not None else neck.clock
        self.robot = robot
        self.head = HeadModel.from_config(config)
        self.move_time = MoveTimeModel.from_config(config)
        self.policy = make_policy(policy) if isinstance(policy, str) else policy
        self.dwell = float(dwell)
        self.tick = float(tick)
        self.arrive_tolerance = float(arrive_tolerance)
        self.settle_velocity = float(settle_velocity)
        self.watchdog_s = float(watchdog_s)
        self.watchdog_factor = float(watchdog_factor)
        self.idle_s = float(idle_s)
        self.rest = getattr(config, "rest", None) if rest == "config" else rest
        self.rng = np.random.default_rng(seed)
        self.listeners: list[ServerListener] = list(listeners)
        self._ticker = Ticker(self.clock, self.tick, self._sample)
        self.store = PointStore()
        self._reach = Reach(self.store, self._emit)
        self.watchdog_events = 0
        self.cycles = 0
        self.faults = FaultMonitor(faults)
        # The latest move's (targets, pan, tilt): set by a move, taken by an overload block.
        self._moved_for: tuple[tuple[str, ...], float, float] | None = None
        self._check = StateCheck(config, self.faults, self._emit)
        self._pending_added: list[str] = []
        self._pending_removed: list[str] = []
        self._state: Any = None
        self._collect: set[str] | None = None     # points seen during a fixation
        # Point changes from other threads (graph events delivered elsewhere) wait in the
        # inbox and are applied by the server's own thread at its next tick.
        self._owner = threading.get_ident()
        self._inbox: deque[tuple[str, Any]] = deque()
        # Last: it subscribes to the graph's transform events (closed by close()).
        self._positions = PointPositions(graph, robot, self.store)
        self._views = ViewBuilder(self.store, self._positions, self.head, self._reach)

    # -- the PointSink face (clients call these) ----------------------------------

    def add_points(self, points: Sequence[AttentionPoint]) -> None:
        """Add (or replace) points. From another thread: queued for the next tick."""
        if threading.get_ident() != self._owner:
            self._inbox.append(("add", list(points)))
            return
        join = self._reach.join_epoch()
        new, _ = self.store.add(points, join)
        if new:
            self._pending_added.extend(new)
            self._emit("on_points_added", new, self.clock.now())

    def remove_points(self, type: str, instance: str | None = None) -> list[str]:
        """Remove a type's (or one instance's) points; returns their ids. From another
        thread: queued for the next tick (returns ``[]``)."""
        if threading.get_ident() != self._owner:
            self._inbox.append(("remove", (type, instance)))
            return []
        gone = self.store.remove(type, instance)
        self._reach.forget(gone)
        if gone:
            self._pending_removed.extend(gone)
            self._emit("on_points_removed", gone, self.clock.now())
        return gone

    def remove_selector(self, selector: str) -> list[str]:
        """``"table"`` or ``"table.t1"`` (whole components, never a string prefix)."""
        return self.remove_points(*parse_selector(selector))

    def _drain_inbox(self) -> None:
        inbox = self._inbox
        while inbox:
            op, arg = inbox.popleft()
            if op == "add":
                self.add_points(arg)
            else:
                self.remove_points(*arg)

    # -- where the points are, and which are in reach ------------------------------

    @property
    def unreachable(self) -> dict[str, str]:
        """id -> reason of the points unreachable at the latest view (never credited)."""
        return self._reach.unreachable

    @property
    def ever_unreachable(self) -> dict[str, str]:
        """id -> first reason of every point that was ever unreachable."""
        return self._reach.ever_unreachable

    def resolve(self) -> tuple[np.ndarray, np.ndarray]:
        """Robot-frame xyz of every point (NaN rows where the frame does not resolve),
        and a mask of the rows whose frame resolved (always recomputed)."""
        return self._positions.resolve()

    def positions(self) -> np.ndarray:
        """Robot-frame xyz of every point, cached until a transform or the set changes."""
        return self._positions.positions()

    # -- waiting and sampling -------------------------------------------------------

    def _read_state(self) -> Any:
        """Read the head; the read's faults raise (alerts) or warn (voltage) at once."""
        self._state = s = self.neck.state()
        self._check.check(s)
        return s

    @property
    def tick_hooks(self) -> list[Callable[[float], None]]:
        """Called with the time at every tick (a simulation applies scenario events there);
        a hook's optional ``next_due()`` names the time a wait wakes up for it."""
        return self._ticker.hooks

    @tick_hooks.setter
    def tick_hooks(self, hooks: list[Callable[[float], None]]) -> None:
        self._ticker.hooks = hooks

    def _sample(self, now: float) -> None:
        """The per-tick step, after the hooks: queued point changes, a state read, a
        sample for the listeners, the fovea seen during a fixation."""
        self._drain_inbox()
        state = self._read_state()
        if self.listeners:
            self._emit("on_sample", now, state, self.store.ids, self.positions())
        if self._collect is not None:
            self._collect_fovea()

    def _collect_fovea(self) -> None:
        ids = self.store.ids
        if ids:
            s = self._state
            seen = self.head.in_fovea(s.pan.position, s.tilt.position, self.positions())
            self._collect.update(ids[i] for i in np.flatnonzero(seen))

    def _wait_until(self, t_end: float, until: Callable[[], bool] | None = None) -> bool:
        """Sleep in ticks until ``t_end`` (or until ``until()`` holds after a tick)."""
        return self._ticker.wait_until(t_end, until)

    # -- crediting ------------------------------------------------------------------

    def _credit(self, ids: Sequence[str], how: str) -> list[str]:
        """Increment the epochs of the points that still exist and are not unreachable."""
        if not ids:
            return []
        unreachable = self.unreachable
        done = self.store.credit([pid for pid in ids if pid not in unreachable])
        if done:
            self.policy.attended(done)
            self._emit("on_attend", done, self.clock.now(), how)
        return done

    # -- the loop -------------------------------------------------------------------

    def start(self) -> None:
        """First sample at the current time (call once before the first cycle)."""
        self._ticker.run_hooks(self.clock.now())
        self._drain_inbox()
        self._read_state()
        if self.listeners:
            self._emit("on_sample", self.clock.now(), self._state, self.store.ids, self.positions())

    def view(self) -> tuple[PointView, HeadState] | None:
        """Recompute every point and build the policy's view (``None``: nothing reachable)."""
        now = self.clock.now()
        s = self._state if self._state is not None else self._read_state()
        return self._views.build(s, now)

    def decide(self) -> tuple[Decision | None, PointView | None, HeadState | None]:
        """Recompute every point and ask the policy (no motion, no waiting, no credit).

        Tells the policy first which points came and went since its last decision.
        Returns (decision, view, state), all ``None`` when nothing is reachable.
        """
        self._drain_inbox()
        if self._pending_added or self._pending_removed:
            added, removed = self._pending_added, self._pending_removed
            self._pending_added, self._pending_removed = [], []
            self.policy.points_changed(added, removed)
        built = self.view()
        if built is None:
            return None, None, None
        view, state = built
        ctx = Context(self.head, self.move_time, self.dwell, state.time, self.rng)
        return self.policy.select(view, state, ctx), view, state

    def cycle(self) -> Decision | None:
        """One selection, move, dwell and credit. Returns the decision (``None``: idle)."""
        self.cycles += 1
        start = self.clock.now()
        if self._state is None or self._state.timestamp < start:
            self._read_state()   # else the last tick's sample is from this very moment
        decision, view, state = self.decide()
        if decision is None:
            self._idle()
            return None
        self._emit("on_fixation", decision, start)
        self._credit(decision.credit_now, "fovea")
        mode = decision.credit_mode
        arrived = True
        try:
            if mode == "sweep":
                self._collect = set()
                self._collect_fovea()
            if decision.moves:
                arrived = self._move(decision.pan, decision.tilt, decision.velocity,
                                     tuple(decision.targets))
            if arrived:
                if mode == "dwell":
                    self._collect = set()
                    self._collect_fovea()
                dwell = self.dwell if decision.dwell is None else decision.dwell
                self._wait_until(self.clock.now() + dwell)
                if decision.targets:
                    self._credit(decision.targets, "target")
                if mode is not None:
                    # In store order, so that credits are reproducible; once per fixation.
                    seen, targets = self._collect, set(decision.targets)
                    self._credit([pid for pid in self.store.ids
                                  if pid in seen and pid not in targets], "fovea")
        finally:
            self._collect = None
        if self.clock.now() <= start:
            self._wait_until(start + self.tick)  # never spin without time passing
        return decision

    def _idle(self) -> None:
        if self.rest is not None and self._state is not None:
            pan, tilt = self.rest
            s = self._state
            if abs(s.pan.position - pan) > self.arrive_tolerance or \
                    abs(s.tilt.position - tilt) > self.arrive_tolerance:
                self._move(pan, tilt)
                return
        self._wait_until(self.clock.now() + self.idle_s)

    def run_until(self, t_end: float, *, on_error: Callable[[Exception], None] | None = None) -> None:
        """Run cycles until the clock reaches ``t_end`` (the last wait stops exactly there)
        or :meth:`request_stop` is called.

        An error that ends a cycle is passed to ``on_error`` and then to
        :meth:`handle_fault` (the fault policy); a :class:`attention.faults.FaultStop`
        ends the run, and so does an error that is no fault of the head (a bug).
        """
        ticker = self._ticker
        ticker.deadline = float(t_end)
        self._owner = threading.get_ident()
        try:
            while self.clock.now() < ticker.deadline - 1e-12 and not ticker.stop.is_set():
                try:
                    self.cycle()
                except (Deadline, FaultStop):
                    raise
                except Exception as exc:
                    self.ride_out(exc, on_error)
        except Deadline:
            pass
        finally:
            ticker.deadline = math.inf

    def request_stop(self) -> None:
        """End :meth:`run_until` at its next tick (safe from any thread; stays set)."""
        self._ticker.stop.set()

    def claim(self) -> None:
        """The calling thread becomes the server's thread: point changes from any other
        thread are queued for its next tick from now on."""
        self._owner = threading.get_ident()

    # -- lifecycle ------------------------------------------------------------------

    def _emit(self, name: str, *args: Any) -> None:
        emit(self.listeners, name, *args)

    def close(self) -> None:
        self._positions.close()

    def __enter__(self) -> AttentionServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
