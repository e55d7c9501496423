"""The attention server: keeps the points, picks fixations with a policy, drives a head.

:class:`AttentionServer` is the loop of the paper's section 4 (Algorithm 1) over any
:class:`attention.server.head.Head`. One :meth:`AttentionServer.cycle` reads the head,
recomputes every point's robot-frame position and aim (unreachable points are hidden from
the policy and never credited), asks the policy for a decision, credits ``credit_now``
(the paper's rule 3), moves and checks arrival, dwells, then credits the targets and, if
the decision asks, the points seen in the fovea. A head that does not arrive, or a dwell
the readings did not show in place for long enough (:mod:`.dwell`), credits nothing; a
decision that asks for the fovea test has its targets credited only if seen. Targets that
move are followed while the head moves to them and dwells (:mod:`.pursuit`). Crediting
keeps the round rule: no point is attended twice before every other point was.

A reply lost on the line is a missing sample, not a failed cycle; a cycle that a fault
does end leaves its decision pending, and the next cycle carries it out again without
asking the policy (whose place - a coverage tour's fixation - is where it was), unless
one of its targets left or went out of reach meanwhile.

The rule for threads: :meth:`run_until` runs in the caller's thread, and everything the
loop owns - its parts and its listeners - is touched by that thread only; point changes
from other threads are queued for its next tick. docs/design.md ("Attention") draws the
parts and says why they are split this way.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..faults import FaultMonitor, FaultPolicy, FaultStop
from ..kinematics import HeadModel
from ..movetime import MoveTimeModel
from ..points import AttentionPoint, parse_selector
from ..policies import Context, Decision, HeadState, PointView, Policy, make_policy
from .blocker import Blocker
from .dwell import Dweller
from .fault_rider import FaultRider
from .head import Head, HeadReading
from .intake import PointIntake
from .listeners import ServerListener, emit
from .mover import Mover
from .positions import PointPositions
from .pursuit import Pursuit
from .reach import Reach
from .reader import HeadReader
from .seen import FoveaSeen
from .store import PointStore
from .ticker import Deadline, Ticker
from .view import ViewBuilder

__all__ = ["AttentionServer"]


class AttentionServer:
    """The attention loop over ``graph`` and ``neck`` (see the module docstring).

    ``dwell`` s per fixation, waits in ticks of ``tick`` s; a move has arrived when both
    joints are within ``arrive_tolerance`` rad and slower than ``settle_velocity`` rad/s,
    and is given up after ``watchdog_s`` (or ``watchdog_factor`` of its predicted time);
    with no points the head goes to ``rest`` (``"config"``: the head file's) and waits
    ``idle_s``. ``faults`` is the fault policy, ``listeners`` the first hooks; with
    ``pursuit`` the head follows moving targets (:mod:`.pursuit`); ``rest_error``: how far
    (rad) the head is known to rest off its goals (:class:`.dwell.Dweller`)."""

    def __init__(self, graph: Any, neck: Head, *, config: Any = None,
                 policy: Policy | str = "paper", clock: Any = None, robot: str = "robot",
                 dwell: float = 1.0, tick: float = 0.025, arrive_tolerance: float = 0.01,
                 settle_velocity: float = 0.05, watchdog_s: float = 0.5,
                 watchdog_factor: float = 0.5, idle_s: float = 0.1, rest: Any = "config",
                 seed: int = 0, listeners: Sequence[ServerListener] = (),
                 faults: FaultPolicy | None = None, pursuit: bool = True, rest_error: float = 0.0):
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
        self.idle_s = float(idle_s)
        self.rest = getattr(config, "rest", None) if rest == "config" else rest
        self.rng = np.random.default_rng(seed)
        self.listeners: list[ServerListener] = list(listeners)
        self.cycles = 0
        self.faults = FaultMonitor(faults)
        self.store = PointStore()
        self._pending: Decision | None = None      # the decision a fault interrupted
        self._ticker = Ticker(self.clock, self.tick, self._on_tick)
        self._reach = Reach(self.store, self._emit)
        self._intake = PointIntake(self.store, self._reach, self.clock, self._emit)
        self._reader = HeadReader(neck, config, self.clock, self.faults, self._emit)
        self._blocker = Blocker(self.store, self._reach, self.faults, self._emit,
                                self._ticker.run_time, arrive_tolerance=arrive_tolerance,
                                settle_velocity=settle_velocity)
        self._mover = Mover(neck, self._reader, self._ticker, self._blocker, self.clock,
                            self._emit, arrive_tolerance=arrive_tolerance,
                            settle_velocity=settle_velocity, watchdog_s=watchdog_s,
                            watchdog_factor=watchdog_factor)
        self._dweller = Dweller(self._ticker, self.clock, self.faults,
                                tolerance=arrive_tolerance, rest_error=rest_error)
        self._rider = FaultRider(neck, config, self.clock, self.faults, reader=self._reader,
                                 mover=self._mover, blocker=self._blocker,
                                 ticker=self._ticker, emit=self._emit,
                                 drain=self._intake.drain, sample=self._emit_sample)
        # Last: it subscribes to the graph's transform events (closed by close()).
        self._positions = PointPositions(graph, robot, self.store)
        self._views = ViewBuilder(self.store, self._positions, self.head, self._reach)
        self._seen = FoveaSeen(self.store, self._positions, self._reader, self.head)
        self._pursuit = Pursuit(neck, self.head, self.move_time, self._positions, self.store,
                                tick=self.tick, enabled=pursuit)

    # -- the PointSink face (clients call these, from any thread) -------------------------

    def add_points(self, points: Sequence[AttentionPoint]) -> None:
        """Add (or replace) points. From another thread: queued for the next tick."""
        self._intake.add_points(points)

    def remove_points(self, type: str, instance: str | None = None) -> list[str]:
        """Remove a type's (or one instance's) points; returns their ids. From another
        thread: queued for the next tick (returns ``[]``)."""
        return self._intake.remove_points(type, instance)

    def remove_selector(self, selector: str) -> list[str]:
        """``"table"`` or ``"table.t1"`` (whole components, never a string prefix)."""
        return self.remove_points(*parse_selector(selector))

    # -- what a caller reads ---------------------------------------------------------------

    @property
    def unreachable(self) -> dict[str, str]:
        """id -> reason of the points unreachable at the latest view (never credited)."""
        return self._reach.unreachable

    @property
    def ever_unreachable(self) -> dict[str, str]:
        """id -> first reason of every point that was ever unreachable."""
        return self._reach.ever_unreachable

    @property
    def state(self) -> HeadReading | None:
        """The latest reading of the head."""
        return self._reader.latest

    @property
    def watchdog_events(self) -> int:
        """Moves that never arrived."""
        return self._mover.watchdog_events

    def resolve(self) -> tuple[np.ndarray, np.ndarray]:
        """Robot-frame xyz of every point (NaN rows where the frame does not resolve),
        and a mask of the rows whose frame resolved (always recomputed)."""
        return self._positions.resolve()

    def positions(self) -> np.ndarray:
        """Robot-frame xyz of every point, cached until a transform or the set changes."""
        return self._positions.positions()

    @property
    def tick_hooks(self) -> list[Callable[[float], None]]:
        """Called with the time at every tick (a simulation applies scenario events there);
        a hook's optional ``next_due()`` names the time a wait wakes up for it."""
        return self._ticker.hooks

    @tick_hooks.setter
    def tick_hooks(self, hooks: list[Callable[[float], None]]) -> None:
        self._ticker.hooks = hooks

    # -- every tick --------------------------------------------------------------------------

    def _on_tick(self, now: float) -> None:
        """After the hooks: queued point changes, the goal of a pursuit, a reading
        (``None``: its reply was lost), what the dwell saw, a sample for the listeners, the
        fovea seen during a fixation."""
        self._intake.drain()
        self._pursuit.step(now, self._reader.latest)
        state = self._reader.sample()
        self._dweller.note(self.clock.now(), state)
        if state is None:
            return
        self._emit_sample(now, state)
        self._seen.note()

    def _emit_sample(self, now: float, state: HeadReading) -> None:
        if self.listeners:
            self._emit("on_sample", now, state, self.store.ids, self.positions())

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

    # -- the loop ----------------------------------------------------------------------------

    def start(self) -> None:
        """First sample at the current time, which starts the run's time (call once
        before the first cycle). A first read that fails is ridden out by the fault
        policy; a :class:`attention.faults.FaultStop` propagates."""
        self._ticker.t0 = now = self.clock.now()
        self._ticker.run_hooks(now)
        self._intake.drain()
        try:
            state = self._reader.read()
        except Exception as exc:
            self._rider.ride_out(exc)      # its first good read is the first sample
            return
        self._emit_sample(now, state)

    def view(self) -> tuple[PointView, HeadState] | None:
        """Recompute every point and build the policy's view (``None``: nothing reachable)."""
        now = self.clock.now()
        s = self._reader.latest
        if s is None:
            s = self._reader.read()
        return self._views.build(s, now)

    def decide(self) -> tuple[Decision | None, PointView | None, HeadState | None]:
        """Recompute every point and ask the policy (no motion, no waiting, no credit).

        Tells the policy first which points came and went since its last decision.
        Returns (decision, view, state), all ``None`` when nothing is reachable.
        """
        self._intake.drain()
        changes = self._intake.take_changes()
        if changes is not None:
            self.policy.points_changed(*changes)
        built = self.view()
        if built is None:
            return None, None, None
        view, state = built
        ctx = Context(self.head, self.move_time, self.dwell, state.time, self.rng,
                      pursuit=self._pursuit.enabled, rest_error=self._dweller.rest_error)
        return self.policy.select(view, state, ctx), view, state

    def cycle(self) -> Decision | None:
        """One selection, move, dwell and credit. Returns the decision (``None``: idle).

        A fault that ends the cycle leaves the decision pending for the next one (see the
        module docstring)."""
        self.cycles += 1
        start = self.clock.now()
        latest = self._reader.latest
        if latest is None or latest.timestamp < start:
            self._reader.sample()  # else the last tick's sample is from this very moment
        decision = self._resume()
        resumed = decision is not None
        if decision is None:
            decision, view, _ = self.decide()
        else:
            view = (self.view() or (None, None))[0]
        if decision is None:
            self._mover.idle(self.rest, self.idle_s)
            return None
        self._pending = decision
        self._emit("on_fixation", decision, start)
        if not resumed:
            self._credit(decision.credit_now, "fovea")
        mode = decision.credit_mode
        arrived = True
        try:
            if mode == "sweep":
                self._seen.begin()
            now = self.clock.now()
            if decision.pan is not None and decision.tilt is not None:   # it moves
                self._pursuit.follow(decision.targets, (decision.pan, decision.tilt), view, now)
                arrived = self._mover.move(decision.pan, decision.tilt, decision.velocity,
                                           tuple(decision.targets), follow=self._following())
            else:   # a hold on the points in the fovea: keep them there if they move
                self._pursuit.follow(decision.credit_now, None, view, now)
            if arrived:
                if mode == "dwell":
                    self._seen.begin()
                dwell = self.dwell if decision.dwell is None else decision.dwell
                self._emit("on_dwell", decision.targets or decision.credit_now,
                           self.clock.now())
                credited = self._dwell(dwell, decision)
                self._emit("on_dwell_end", self.clock.now(), credited)
                seen = self._seen.end()
                if credited:
                    self._credit_dwell(decision, mode, seen)
        finally:
            self._seen.end()
            self._pursuit.stop()
        self._pending = None
        if self.clock.now() <= start:
            self._ticker.wait_until(start + self.tick)  # never spin without time passing
        return decision

    def _resume(self) -> Decision | None:
        """The decision a fault interrupted, if it moves to targets that are all still
        there and in reach (then the policy is not asked: it never learns of the fault)."""
        d, self._pending = self._pending, None
        if d is None or not d.moves or not d.targets:
            return None
        _, _, reachable = self._views.aim(self.clock.now())
        ids = self.store.ids
        ok = {ids[i] for i in np.flatnonzero(reachable)}
        if not all(pid in ok for pid in d.targets):
            return None
        self.faults.resumed += 1
        return d

    def _dwell(self, length: float, decision: Decision) -> bool:
        """Dwell at the decision's pose (the present one if it holds still), or on the
        targets the pursuit follows."""
        s = self._reader.latest
        assert s is not None
        pose = ((decision.pan, decision.tilt) if decision.pan is not None
                and decision.tilt is not None else (s.pan.position, s.tilt.position))
        follow = self._following()
        in_place = (self._mover.on_target(follow) if follow is not None and follow.active
                    else self._reader.fresh)
        return self._dweller.dwell(length, pose, in_place=in_place, follow=follow)

    def _following(self) -> Pursuit | None:
        """The pursuit, when it watches the decision's targets (and may follow them)."""
        return self._pursuit if self._pursuit.watching else None

    def _credit_dwell(self, decision: Decision, mode: str | None, seen: set[str]) -> None:
        # With the fovea test asked for, targets too (an edge one may miss the rest pose).
        if decision.targets:
            self._credit([p for p in decision.targets if mode is None or p in seen], "target")
        if mode is not None:
            # In store order, so that credits are reproducible; once per fixation.
            targets = set(decision.targets)
            self._credit([pid for pid in self.store.ids
                          if pid in seen and pid not in targets], "fovea")

    def run_until(self, t_end: float, *,
                  on_error: Callable[[Exception], None] | None = None) -> None:
        """Run cycles until the clock reaches ``t_end`` (the last wait stops exactly there)
        or :meth:`request_stop` is called.

        An error that ends a cycle is passed to ``on_error`` and then to the fault policy
        (:meth:`ride_out`); a :class:`attention.faults.FaultStop` ends the run, and so does
        an error that is no fault of the head (a bug).
        """
        ticker = self._ticker
        ticker.deadline = float(t_end)
        self._intake.claim()
        try:
            while self.clock.now() < ticker.deadline - 1e-12 and not ticker.stop.is_set():
                try:
                    self.cycle()
                except (Deadline, FaultStop):
                    raise
                except Exception as exc:
                    self._rider.ride_out(exc, on_error)
        except Deadline:
            pass
        finally:
            ticker.deadline = math.inf

    def ride_out(self, exc: Exception,
                 on_error: Callable[[Exception], None] | None = None) -> bool:
        """Apply the fault policy to ``exc`` (and to every fault met meanwhile) outside
        :meth:`run_until`: True when the loop may go on, False if the end time or a stop
        request came first; a :class:`attention.faults.FaultStop` propagates."""
        return self._rider.ride_out(exc, on_error)

    def handle_fault(self, exc: Exception) -> None:
        """Apply the fault policy to one error (see :meth:`FaultRider.handle`)."""
        self._rider.handle(exc)

    def request_stop(self) -> None:
        """End :meth:`run_until` at its next tick (safe from any thread; stays set)."""
        self._ticker.stop.set()

    def claim(self) -> None:
        """The calling thread becomes the server's thread: point changes from any other
        thread are queued for its next tick from now on."""
        self._intake.claim()

    # -- lifecycle ---------------------------------------------------------------------------

    def _emit(self, name: str, *args: Any) -> None:
        emit(self.listeners, name, *args)

    def close(self) -> None:
        self._positions.close()

    def __enter__(self) -> AttentionServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
