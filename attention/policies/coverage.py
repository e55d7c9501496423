"""The coverage policy: fixations by set cover, visited in a fixed cyclic tour.

:class:`CoveragePolicy` (registered as ``coverage``) feeds
:class:`attention.planning.CoveragePlanner` what the server knows - the reachable points'
poses, their rates, and :func:`camera_covers`, the camera's exact fovea test in the
planner's ``covers(poses, idx)`` form - and turns the planner's next fixation into a
:class:`Decision` with ``credit_fovea="dwell"``. The rules: a candidate pose holds what the
camera's test says, never the planner's box model; the walk keeps the paper's fairness
within a cycle; a point no pose within the limits holds is left out of the tour and listed
in :attr:`unreachable`, never a target; the fovea the planner sees is shrunk by an encoder
step plus the head's rest error (``Context.rest_error``), and a target that the head,
come to rest, does not hold in its fovea is due again, the plan rebuilt for the rest error
measured then. docs/design.md ("Policies") has the reasons for its options (``join``,
``margin``, ``slack``, the rate cut-off) and for the rest margin.
"""

from __future__ import annotations

import copy
import logging
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..kinematics import HeadModel
from ..planning import CoveragePlanner, ProfileMetric
from ..planning.slide import slide_poses
from .base import Context, Decision, HeadState, PointView, Policy, register

__all__ = ["CoveragePolicy", "camera_covers", "head_limits", "longest_wait"]

logger = logging.getLogger("attention.policies.coverage")


def head_limits(head: HeadModel) -> tuple[tuple[float, float], tuple[float, float]]:
    """((pan_lo, pan_hi), (tilt_lo, tilt_hi)) of a head model, the planner's limits form."""
    return (tuple(head.pan_limits), tuple(head.tilt_limits))  # type: ignore[return-value]


def camera_covers(head: HeadModel, xyz: np.ndarray, margin: float = 0.0) -> Any:
    """``covers(poses (m, 2), idx) -> (m, len(idx)) bool`` of the real camera: the head's
    one fovea test (:meth:`HeadModel.fovea_mask`), shrunk by ``margin`` radians on each
    side, with its ``slack`` and ``pairs`` (:class:`attention.kinematics.CameraCovers`)."""
    return head.covers(xyz, margin)


#: Samples of a leg at which :func:`longest_wait` looks for points passing the fovea.
PASS_SAMPLES = 8


def _tour_after(plan: Any, key: int) -> tuple[tuple[str, ...], ...]:
    """The plan's fixations after ``key`` once round the cycle, each its point ids."""
    if plan is None:
        return ()
    fixations = plan.fixations
    keys = [f.key for f in fixations]
    i = keys.index(key) + 1 if key in keys else 0
    return tuple(f.point_ids for f in fixations[i:] + fixations[:i])


def longest_wait(plan: Any, cursor: Any, pose: Sequence[float], now: float,
                 last: Mapping[str, float], metric: Any, loops: int = 2,
                 seen: Any = None) -> float:
    """The longest wait of the walk from here: simulate ``cursor`` (a copy: it is
    advanced) over ``plan`` from ``pose`` at time ``now``, every visit a move under
    ``metric`` and a dwell that credits every point its fixation holds (as the server's
    dwell does), until every planned point was visited or ``loops`` tours went by; return
    the largest (first visit - ``last[pid]``, default ``now``) over the planned points
    (``inf`` if one is not reached). With ``seen(poses (m, 2)) -> list of id sets`` a point
    also counts as visited when a leg passes it through the fovea (the *seen* metric: the
    head sees what it sweeps past, though only a dwell credits it), legs sampled at
    :data:`PASS_SAMPLES` points along their straight line in joint space."""
    fixations = plan.fixations
    if not fixations:
        return 0.0
    by_key = {f.key: f for f in fixations}
    order = [f.key for f in fixations]
    row = {k: i for i, k in enumerate(order)}
    P = np.array([f.pose for f in fixations], dtype=float)
    D = metric.matrix(P, P)
    here = metric.matrix(np.asarray(pose, dtype=float)[None], P)[0]
    start = int(np.argmin(here))
    planned = {pid for f in fixations for pid in f.point_ids}
    first: dict[str, float] = {}
    frac = np.arange(1, PASS_SAMPLES) / PASS_SAMPLES
    passes: dict[tuple[int | None, int], list[set[str]]] = {}
    t, cur = float(now), None
    for _ in range(loops * len(order) + 1):
        key, _credit = cursor.next(order, lambda k: by_key[k].point_ids, start)
        i = row[key]
        leg = here[i] if cur is None else D[cur, i]
        if seen is not None:
            if (cur, i) not in passes:
                a = np.asarray(pose, dtype=float) if cur is None else P[cur]
                passes[(cur, i)] = seen(a[None] + frac[:, None] * (P[i] - a)[None])
            for f, ids in zip(frac, passes[(cur, i)]):
                for pid in ids:
                    first.setdefault(pid, t + f * leg)
        t += leg
        for pid in by_key[key].holds:
            first.setdefault(pid, t)
        t += plan.dwell_s
        cursor.mark(by_key[key].holds)
        cur = i
        if planned.issubset(first):
            break
    return max((first.get(pid, math.inf) - last.get(pid, now) for pid in planned), default=0.0)


@register
class CoveragePolicy(Policy):
    """See the module docstring. Options: ``margin`` (rad, the fovea shrink the planner
    plans with; ``None``: one encoder step, the head's ``fovea_margin``, plus the head's
    rest error, raised when a target is missed at rest), ``slack`` (0..1,
    how far a fixation may slide off its points' most central pose towards its neighbours:
    in the planner's tour, and when it is aimed at, towards the measured head),
    ``exact_tour``, ``improve_moves`` and ``alternatives`` (the planner's), ``lead``
    (seconds of prediction added to the move time when aiming at moving points; ``None``:
    half the dwell), ``join`` (``"best"``, ``"current"`` or ``"next"``: which cycle points
    that arrive mid-cycle join)."""

    name = "coverage"

    def __init__(self, margin: float | None = None, slack: float = 1.0, exact_tour: int = 9,
                 improve_moves: int = 8, lead: float | None = None, join: str = "best",
                 alternatives: int = 12):
        if margin is not None and not margin >= 0:
            raise ValueError(f"margin must be >= 0 rad, got {margin!r}")
        if join not in ("best", "current", "next"):
            raise ValueError(f"join must be 'best', 'current' or 'next', got {join!r}")
        self.join = join
        self.margin = None if margin is None else float(margin)
        self.alternatives = int(alternatives)
        self.slack = float(slack)
        self.exact_tour = int(exact_tour)
        self.improve_moves = int(improve_moves)
        self.lead = lead
        self.reset()

    def reset(self) -> None:
        self.planner: CoveragePlanner | None = None
        self._built_for: tuple | None = None
        self.last_target: Any = None
        self._last: dict[str, float] = {}       # id -> time of its last credit (or arrival)
        self._credited: list[str] = []          # credited since the last selection
        self.joined_next = 0                    # arrivals that joined the next cycle
        self.rest_margin: float | None = None   # rad of rest error the plan allows for
        self.missed = 0                         # targets not in the fovea at rest
        self._aimed: tuple[tuple[float, float], tuple[str, ...]] | None = None

    # -- the planner ----------------------------------------------------------------

    def _margin(self, ctx: Context) -> float:
        if self.margin is not None:
            return self.margin
        if self.rest_margin is None:
            self.rest_margin = ctx.rest_error
        return ctx.head.fovea_margin + self.rest_margin

    def _check_rest(self, view: PointView, state: HeadState, ctx: Context) -> list[str]:
        """The last decision's targets the head, come to rest at its pose, does not hold in
        its fovea and the server did not credit; they are due again. The head counts as
        come to rest there when it is within the rest error the server measured."""
        aimed, self._aimed = self._aimed, None
        if aimed is None or self.planner is None:
            return []
        (pan, tilt), ids = aimed
        credited = set(self._credited)
        rows = [view.index(pid) for pid in ids if pid in view.ids and pid not in credited]
        off = max(abs(state.pan - pan), abs(state.tilt - tilt))
        if not rows or off > max(ctx.rest_error, ctx.head.fovea_margin) + 1e-9:
            return []
        held = ctx.head.fovea_mask(state.pan, state.tilt, view.xyz[rows])
        return [view.ids[r] for r, h in zip(rows, held) if not h]

    def _planner(self, ctx: Context) -> CoveragePlanner:
        key = (id(ctx.head), id(ctx.move_time), ctx.dwell)
        if self.planner is None or self._built_for != key:
            self.planner = CoveragePlanner(
                ProfileMetric.from_model(ctx.move_time), ctx.dwell,
                limits=ctx.head.aim_limits, exact_tour=self.exact_tour,
                improve_moves=self.improve_moves, slack=1.0 if self.slack > 0 else 0.0,
                alternatives=self.alternatives,
                lead_s=0.5 * ctx.dwell if self.lead is None else float(self.lead))
            self._built_for = key
        return self.planner

    def _velocities(self, view: PointView, ctx: Context) -> np.ndarray | None:
        if view.pan_rate is None or view.tilt_rate is None:
            return None
        rates = np.column_stack([view.pan_rate, view.tilt_rate])
        if not np.any(rates):
            return None
        mt = ctx.move_time
        cap = 0.5 * min(mt.pan_velocity, mt.tilt_velocity)
        rates[np.abs(rates).max(axis=1) > cap] = 0.0
        return rates if np.any(rates) else None

    @staticmethod
    def _moving(view: PointView, ids: Sequence[str]) -> bool:
        """Whether any of ``ids`` moves in ``view`` (its fixation is then not slid: the
        server follows the points from the pose that holds them)."""
        if view.pan_rate is None or view.tilt_rate is None:
            return False
        rows = [view.index(pid) for pid in ids if pid in view.ids]
        return bool(np.any(view.pan_rate[rows]) or np.any(view.tilt_rate[rows]))

    # -- the Policy interface -------------------------------------------------------

    def _stamp(self, view: PointView, now: float) -> list[str]:
        """Bring the last-credit times up to date; returns the ids new to the policy."""
        last = self._last
        for pid in self._credited:
            if pid in last:
                last[pid] = now   # the server credits at the end of the dwell: now
        self._credited = []
        new = [i for i, pid in enumerate(view.ids) if pid not in last]
        added = [view.ids[i] for i in new]
        if len(last) + len(added) != len(view.ids):
            keep = set(view.ids)
            self._last = last = {pid: t for pid, t in last.items() if pid in keep}
        # A newcomer has waited since it joined the server, not since this selection.
        for i in new:
            last[view.ids[i]] = (min(now, float(view.arrived[i])) if view.arrived is not None
                                 else now)
        return added

    def _place_arrivals(self, planner: CoveragePlanner, added: list[str], state: HeadState,
                        view: PointView, ctx: Context) -> None:
        """Which cycle the points that arrived mid-cycle join (see the module docstring)."""
        if self.join == "current":
            return
        if self.join == "best":
            # The planner's cursor is read, never changed: both walks run on copies.
            cursor = planner._cursor
            pose, plan, metric = (state.pan, state.tilt), planner.plan, planner.metric
            covers = camera_covers(ctx.head, view.xyz)      # what the metrics count as seen
            every = np.arange(len(view.ids))

            def seen(poses: np.ndarray) -> list[set[str]]:
                held = np.asarray(covers(poses, every), dtype=bool)
                return [{view.ids[j] for j in np.flatnonzero(h)} for h in held]

            now = longest_wait(plan, copy.deepcopy(cursor), pose, ctx.now, self._last, metric,
                               seen=seen)
            later = copy.deepcopy(cursor)
            later.mark(added)
            nxt = longest_wait(plan, later, pose, ctx.now, self._last, metric, seen=seen)
            if not nxt < now - 1e-9:
                return
        planner.mark_attended(added)
        self.joined_next += len(added)

    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        planner = self._planner(ctx)
        first = planner.plan is None
        missed = self._check_rest(view, state, ctx)
        rebuild = False
        if missed and self.margin is None:
            # The plan allowed for less rest error than the head shows: plan for what the
            # server measured, at least a step more than before (a joint's offset turns
            # the camera by a little more than itself off the image centre), and visit
            # the missed points again in this cycle.
            self.missed += len(missed)
            rest = max(ctx.rest_error, float(self.rest_margin or 0.0) + ctx.head.tick)
            logger.debug("%s not in the fovea at rest; planning for %.4f rad of rest error",
                         ", ".join(missed), rest)
            self.rest_margin, rebuild = rest, True
            planner._cursor.forget(missed)
        added = self._stamp(view, ctx.now)
        assert view.centre_pan is not None and view.centre_tilt is not None
        # The regions are centred on the centring poses, also those past a limit.
        targets = np.column_stack([view.centre_pan, view.centre_tilt])
        # A server that follows moving targets needs the fixation where they are now.
        velocities = None if ctx.pursuit else self._velocities(view, ctx)
        covers = camera_covers(ctx.head, view.xyz, self._margin(ctx))
        plan = planner.update(view.ids, targets, velocities=velocities, covers=covers,
                              rebuild=rebuild)
        if plan.unreachable:
            logger.debug("no fixation holds %s", ", ".join(plan.unreachable))
        if added and not first:
            self._place_arrivals(planner, added, state, view, ctx)
        if missed and plan.order:
            self._revisit(planner, missed)
        target = planner.next_fixation((state.pan, state.tilt))
        self.last_target = target
        if target is None:
            return Decision(note="no fixation holds any point")
        fx = target.fixation
        pose = target.pose
        if self.slack > 0 and velocities is None and not self._moving(view, fx.point_ids):
            pose = self._slide(planner, target, view, targets, covers, state, ctx)
        if velocities is None and not self._moving(view, fx.point_ids):
            self._aimed = ((float(pose[0]), float(pose[1])), tuple(target.credit or fx.point_ids))
        return Decision(pose[0], pose[1],
                        targets=target.credit or fx.point_ids, credit_fovea="dwell",
                        note=f"fixation {fx.key} ({len(fx.point_ids)} points), "
                             f"cycle {target.cycle}",
                        tour=_tour_after(planner.plan, fx.key))

    @staticmethod
    def _revisit(planner: CoveragePlanner, missed: list[str]) -> None:
        """Walk on from just before the fixation that now holds most of the ``missed``
        points: the head is next to them, so it goes back at once rather than a cycle on."""
        plan = planner.plan
        assert plan is not None
        gone = set(missed)
        holder = max(plan.fixations, key=lambda f: len(gone.intersection(f.point_ids)))
        if not gone.intersection(holder.point_ids):
            return
        order = list(plan.order)
        planner.resume_after(order[order.index(holder.key) - 1])

    def _slide(self, planner: CoveragePlanner, target: Any, view: PointView,
               targets: np.ndarray, covers: Any, state: HeadState, ctx: Context
               ) -> tuple[float, float]:
        """The target's pose slid inside its points' common box towards the measured head
        pose and the next fixation of the tour (``planning.slide``), still holding every
        one of its points by the camera's test."""
        plan = planner.plan
        assert plan is not None             # the target came from it
        order = plan.order
        nxt = np.asarray(plan.fixations[(order.index(target.fixation.key) + 1) % len(order)].pose)
        row = {pid: i for i, pid in enumerate(view.ids)}
        members = [row[pid] for pid in target.fixation.point_ids]
        lo, hi = planner.common_box(target.fixation.point_ids)
        here = np.array([state.pan, state.tilt])
        # A chain here -> target -> next in which only the target may move (the ends get
        # boxes of zero size), one pass of the planner's own coordinate descent.
        out = slide_poses(np.array([here, target.pose, nxt]), np.array([here, lo, nxt]),
                          np.array([here, hi, nxt]), [[], members, []], covers,
                          planner.metric.matrix, self.slack, passes=1)
        return (float(out[1, 0]), float(out[1, 1]))

    def attended(self, ids: Sequence[str]) -> None:
        self._credited.extend(ids)
        if self.planner is not None:
            self.planner.mark_attended(ids)

    # -- for reports and pictures ---------------------------------------------------

    @property
    def plan(self) -> Any:
        """The planner's current :class:`attention.planning.Plan` (``None`` before the
        first selection)."""
        return None if self.planner is None else self.planner.plan

    @property
    def unreachable(self) -> tuple[str, ...]:
        """Points the planner found no pose for (not the server's unreachable points)."""
        plan = self.plan
        return () if plan is None else tuple(plan.unreachable)
