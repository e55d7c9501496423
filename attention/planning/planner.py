"""`CoveragePlanner`: the coverage policy's fixations, tour and cursor, kept across updates.

Each `update` of the point set gives a `Plan`: a full build the first time or when asked
(`rebuild=True`; the new tour is oriented like the old one), else an incremental repair
(`repair.py`: removed points leave, moved points re-centre or are placed again, new
points join a fixation that holds them or get one, near-redundant fixations dissolve,
a few Or-opt / 2-opt moves polish the tour without flipping it). `next_fixation` walks the
tour cyclically with the paper's fairness (`cursor.py`): no point is credited twice
before every other point was once, across repairs too; `mark_attended` reports extra
credits (the paper's rule 3). With velocities it aims ahead (`aim.py`). Pure and
deterministic: plain arrays and callables in, no neck, graph or server. docs/design.md
("The coverage planner") has the rules in full.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .aim import lead_aim
from .cursor import Cursor
from .extents import ExtentCache
from .fixations import plan_fixations
from .fovea import Covers, as_limits, pose_boxes
from .metric import move_time_matrix
from .plan import Fixation, Plan, Target
from .rebuild import follow_old_tour, point_changes
from .repair import (
    Fix,
    best_absorb,
    fixation_boxes,
    insertion_cost,
    neighbours,
    recentre,
    try_dissolve,
)
from .slide import slide_poses
from .tour import (
    cheapest_insertion,
    cycle_cost,
    improve,
    legs,
    orient_like,
    solve_tour,
)

__all__ = ["CoveragePlanner", "Fixation", "Plan", "Target"]


class CoveragePlanner:
    """Fixations + cyclic tour + cursor. See the module docstring.

    metric: a move-time metric (`ProfileMetric`, or a callable (a, b) -> s); dwell: seconds
    per fixation; fovea: a model with `bind(targets)` and `half_extents(targets)` (e.g.
    `BoxFovea`) used when an update brings no `covers` / `extents`; limits: ((pan_lo,
    pan_hi), (tilt_lo, tilt_hi)) or None; exact_tour: Held-Karp up to this many fixations
    on a full build; improve_moves: local-search moves per repair; lead_s: extra prediction
    time when aiming at moving points (e.g. dwell / 2 to centre them mid-dwell); slack: how
    far (0..1 of the free half-width) a fixation may slide off the centre of its points'
    common box towards its tour neighbours (`slide.py`): 0 keeps every point as central as
    possible, larger values trade that margin for shorter moves; alternatives: how many
    other covers (of the minimum size and one more) a full build tours before keeping the
    one with the shortest cycle."""

    def __init__(self, metric, dwell: float = 1.0, *, fovea=None, limits=None,
                 exact_tour: int = 9, improve_moves: int = 8, node_budget: int = 4000,
                 lead_s: float = 0.0, pose_tol: float = 1e-9, slack: float = 0.0,
                 alternatives: int = 12) -> None:
        if not dwell >= 0:
            raise ValueError("dwell must be >= 0")
        self.metric = metric
        self.dwell = float(dwell)
        self.fovea = fovea
        self.limits = as_limits(limits)
        self.exact_tour = exact_tour
        self.improve_moves = improve_moves
        self.node_budget = node_budget
        self.lead_s = float(lead_s)
        self.pose_tol = pose_tol
        if not 0.0 <= slack <= 1.0:
            raise ValueError("slack must be in [0, 1]")
        self.slack = float(slack)
        self.alternatives = int(alternatives)
        self.optimal = True            # the latest build's cover was proven minimum
        self._ids: list[str] = []
        self._index: dict[str, int] = {}
        self._targets = np.zeros((0, 2))
        self._vel: np.ndarray | None = None
        self._extents = np.zeros((0, 2))
        self._covers: Covers | None = None        # this update's, set by update()
        self._fixes: dict[int, Fix] = {}
        self._tour: list[int] = []
        self._unreachable: set = set()
        self._next_key = 0
        self._cursor = Cursor()
        self._plan: Plan | None = None
        self._extents_cache = ExtentCache(pose_tol)

    # ------------------------------------------------------------------ inputs
    def _mm(self, A, B) -> np.ndarray:
        return move_time_matrix(self.metric, A, B)

    # ------------------------------------------------------------------ update
    def update(self, point_ids: Sequence[str], poses, *, velocities=None, covers=None,
               extents=None, rebuild: bool = False) -> Plan:
        """Bring the plan up to date with the current points; returns the new `Plan`.

        poses (n, 2): target poses in the order of point_ids; velocities (n, 2) rad/s or
        None; covers: `covers(poses, idx)` over THIS call's arrays (default: the planner's
        fovea bound to `poses`); extents (n, 2): conservative region half-extents (default:
        the fovea's, else probed from `covers`)."""
        ids = [str(p) for p in point_ids]
        if len(set(ids)) != len(ids):
            raise ValueError("duplicate point ids")
        # Copies: the caller may reuse its arrays, and the next diff compares against these.
        targets = np.array(poses, dtype=float).reshape(-1, 2)
        if len(targets) != len(ids) or not np.all(np.isfinite(targets)):
            raise ValueError("poses must be a finite (n, 2) array, one row per id")
        vel = None
        if velocities is not None:
            vel = np.array(velocities, dtype=float).reshape(-1, 2)
            if len(vel) != len(ids):
                raise ValueError("velocities must have one row per point")
            if not np.any(vel):
                vel = None
        if covers is None:
            if self.fovea is None:
                raise ValueError("no covers given and the planner has no fovea model")
            covers = self.fovea.bind(targets)
        ext = self._extents_cache.extents(ids, targets, covers, extents, self.fovea)
        old_ids, old_targets, old_ext = self._ids, self._targets, self._extents
        self._ids, self._targets, self._vel, self._extents, self._covers = (
            ids, targets, vel, ext, covers)
        self._index = {pid: i for i, pid in enumerate(ids)}
        self._lo, self._hi, _ = pose_boxes(targets, ext, self.limits)
        if rebuild or self._plan is None:
            self._rebuild()
        else:
            removed, added, moved = point_changes(old_ids, old_targets, old_ext, ids, targets,
                                                  ext, self.pose_tol)
            if removed or added or moved:
                self._repair(removed, added, moved)
                self._plan = self._make_plan(rebuilt=False)
        assert self._plan is not None
        return self._plan

    @property
    def plan(self) -> Plan | None:
        return self._plan

    def common_box(self, point_ids: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi): the common box of these points' pose boxes (where a fixation holding
        them all may sit), from the latest update."""
        rows = [self._index[pid] for pid in point_ids]
        return self._lo[rows].max(axis=0), self._hi[rows].min(axis=0)

    @property
    def _cov(self) -> Covers:
        assert self._covers is not None, "update() sets the covers before anything plans"
        return self._covers

    # ------------------------------------------------------------------ build / repair
    def _new_key(self) -> int:
        self._next_key += 1
        return self._next_key - 1

    def _rebuild(self) -> None:
        old_tour, old_fixes, old_last = self._tour, self._fixes, self._cursor.last
        fs = plan_fixations(self._targets, self._cov, self._extents, self.limits,
                            node_budget=self.node_budget, alternatives=self.alternatives)
        self._unreachable = {self._ids[i] for i in fs.unreachable}
        self.optimal = fs.optimal
        # Cover and tour together: every cover offered is toured (and slid), the one with
        # the shortest cycle - legs plus a dwell per fixation - is kept.
        best: tuple[float, dict[int, Fix], list[int]] | None = None
        for option in (fs, *fs.alternatives):
            fixes, order = self._toured(option)
            P = np.array([fixes[k].pose for k in order]).reshape(-1, 2)
            cost = (cycle_cost(self._mm(P, P), np.arange(len(order))) if len(order) > 1
                    else 0.0) + len(order) * self.dwell
            if best is None or cost < best[0] - 1e-9:
                best = (cost, fixes, order)
        assert best is not None
        _, fixes, order = best
        self._fixes, self._tour = fixes, order
        self._cursor.keep_only(self._ids)
        if not old_tour or not order:
            self._cursor.last = None
            self._plan = self._make_plan(rebuilt=True)
            return
        self._tour, self._cursor.last = follow_old_tour(old_tour, old_fixes, old_last, fixes,
                                                        order, self._ids)
        self._plan = self._make_plan(rebuilt=True)

    def _toured(self, fs) -> tuple[dict[int, Fix], list[int]]:
        """Fixations of one cover with their tour (slid towards their neighbours)."""
        fixes = {}
        for pose, mem in zip(fs.poses, fs.members):
            fixes[self._new_key()] = Fix(np.array(pose, dtype=float), [int(i) for i in mem])
        keys = list(fixes)
        order = [keys[i] for i in solve_tour(self._mm(fs.poses, fs.poses),
                                             exact_limit=self.exact_tour)] if keys else []
        if self.slack > 0 and len(order) > 1:
            saved = self._fixes, self._tour
            self._fixes, self._tour = fixes, order
            self._slide(passes=3)
            P = self._tour_poses()
            t = improve(self._mm(P, P), np.arange(len(order)))
            order = [order[i] for i in t]
            self._fixes, self._tour = saved
        return fixes, order

    def _repair(self, removed: set, added: list[str], moved: set) -> None:
        idx = self._index
        covers, lo, hi, limits = self._cov, self._lo, self._hi, self.limits
        self._cursor.forget(removed)
        place: list[int] = [idx[p] for p in added]
        for pid in list(self._unreachable):
            if pid in removed:
                self._unreachable.discard(pid)
            elif pid in moved:
                self._unreachable.discard(pid)
                place.append(idx[pid])
        old_tour = list(self._tour)
        changed_shape = False
        touched_keys = set()
        for key in list(self._tour):
            fix = self._fixes[key]
            kept, touched = [], False
            for pid in fix.ids:
                if pid in removed:
                    touched = True
                    continue
                kept.append(pid)
                touched |= pid in moved
            fix.members = [idx[p] for p in kept]
            if touched and fix.members:
                touched_keys.add(key)
                held = np.asarray(covers(fix.pose[None], fix.members), dtype=np.bool_)[0]
                place.extend(m for m, h in zip(fix.members, held) if not h)
                fix.members = [m for m, h in zip(fix.members, held) if h]
                changed_shape |= recentre(fix, lo, hi, covers, limits)
            if not fix.members:
                self._cursor.spliced(self._tour, key)
                del self._fixes[key]
                touched_keys.discard(key)
                changed_shape = True
        touched_keys |= self._place(place)
        changed_shape |= self._dissolve(touched_keys)
        changed_shape |= self._tour != old_tour
        for fix in self._fixes.values():
            fix.ids = [self._ids[i] for i in fix.members]
        if changed_shape and self.slack > 0:
            self._slide(passes=1)
        if changed_shape and len(self._tour) > 3:
            P = self._tour_poses()
            t = improve(self._mm(P, P), np.arange(len(self._tour)), max_moves=self.improve_moves)
            t = orient_like(t, np.arange(len(self._tour)))
            self._tour = [self._tour[i] for i in t]

    def _slide(self, passes: int) -> None:
        clo, chi, _, _ = fixation_boxes(self._tour, self._fixes, self._lo, self._hi)
        P = slide_poses(self._tour_poses(), clo, chi,
                        [self._fixes[k].members for k in self._tour], self._cov, self._mm,
                        self.slack, passes=passes)
        for key, pose in zip(self._tour, P):
            self._fixes[key].pose = pose

    def _dissolve(self, touched: set) -> bool:
        """Try to dissolve the fixations near a change (smallest first); True if any went."""
        if not touched or len(self._tour) < 2:
            return False
        near = neighbours(sorted(touched), self._tour, self._fixes, self._lo, self._hi)
        near.sort(key=lambda k: len(self._fixes[k].members))
        gone = False
        for key in near:
            if key in self._fixes and try_dissolve(key, self._tour, self._fixes, self._lo,
                                                   self._hi, self._cov, self.limits,
                                                   self._mm, self.dwell):
                self._cursor.spliced(self._tour, key)
                del self._fixes[key]
                gone = True
        return gone

    def _place(self, place: list[int]) -> set:
        """Give every index in `place` a fixation, or mark it unreachable; returns the keys
        of the fixations that changed."""
        changed: set[int] = set()
        if not place:
            return changed
        place = sorted(set(place))
        covers, lo, hi, limits = self._cov, self._lo, self._hi, self.limits
        rest = list(place)
        if self._tour:
            P = self._tour_poses()
            held = np.asarray(covers(P, place), dtype=np.bool_).reshape(len(P), len(place))
            scale = np.maximum(self._extents[place], 1e-12)
            off = np.max(np.abs(P[:, None, :] - self._targets[place][None]) / scale[None], axis=2)
            off = np.where(held, off, np.inf)
            rest = []
            for j, i in enumerate(place):
                f = int(np.argmin(off[:, j]))
                if np.isfinite(off[f, j]):
                    self._fixes[self._tour[f]].members.append(i)
                else:
                    rest.append(i)
        if not rest:
            return changed
        fs = plan_fixations(self._targets, covers, self._extents, limits, idx=rest,
                            node_budget=self.node_budget)
        self._unreachable |= {self._ids[i] for i in fs.unreachable}
        for pose, group in zip(fs.poses, fs.members):
            mem = [int(i) for i in group]
            hit = best_absorb(mem, self._tour, self._fixes, lo, hi, covers, limits, self._mm)
            if hit is not None and hit[2] <= self.dwell + insertion_cost(self._mm, self._tour_poses(), pose):
                fix = self._fixes[hit[0]]
                fix.pose = hit[1]
                fix.members.extend(mem)
                changed.add(hit[0])
                continue
            key = self._new_key()
            self._fixes[key] = Fix(np.array(pose, dtype=float), mem)
            self._insert(key)
            changed.add(key)
        return changed

    def _insert(self, key: int) -> None:
        keys = self._tour + [key]
        P = np.array([self._fixes[k].pose for k in keys])
        t = cheapest_insertion(self._mm(P, P), np.arange(len(self._tour)), len(keys) - 1)
        self._tour = [keys[i] for i in t]

    def _tour_poses(self) -> np.ndarray:
        return np.array([self._fixes[k].pose for k in self._tour]).reshape(-1, 2)

    def _make_plan(self, rebuilt: bool) -> Plan:
        ids = self._ids
        for fix in self._fixes.values():
            fix.ids = [ids[i] for i in fix.members]
        P = self._tour_poses()
        reach = [i for i, pid in enumerate(ids) if pid not in self._unreachable]
        held = (np.asarray(self._cov(P, reach), dtype=np.bool_).reshape(len(P), len(reach))
                if len(P) and reach else np.zeros((len(P), 0), dtype=np.bool_))
        rows, cols = np.nonzero(held)
        holds: list[list[str]] = [[] for _ in range(len(P))]
        for r, c in zip(rows.tolist(), cols.tolist()):
            holds[r].append(ids[reach[c]])
        fixations = tuple(
            Fixation(k, (float(P[r, 0]), float(P[r, 1])), tuple(sorted(self._fixes[k].ids)),
                     tuple(sorted(holds[r])))
            for r, k in enumerate(self._tour))
        lg = legs(self._mm(P, P), np.arange(len(P))) if len(P) > 1 else np.zeros(len(P))
        return Plan(fixations, tuple(float(x) for x in lg), self.dwell,
                    float(lg.sum() + len(P) * self.dwell),
                    tuple(sorted(self._unreachable)), rebuilt)

    # ------------------------------------------------------------------ cursor
    def next_fixation(self, current_pose=None) -> Target | None:
        """The next fixation of the cyclic walk (see `cursor.py`), aimed, or None when there
        is nothing to look at. With no previous fixation the walk starts at the one nearest
        to `current_pose`."""
        if not self._tour:
            return None
        start = 0
        if self._cursor.last not in self._fixes and current_pose is not None:
            d = self._mm(np.asarray(current_pose, dtype=float)[None], self._tour_poses())[0]
            start = int(np.argmin(d))
        pick, credit = self._cursor.next(self._tour, lambda k: self._fixes[k].ids, start)
        aim, eta = self._aim(self._fixes[pick], current_pose)
        assert self._plan is not None           # a tour comes from a plan
        fx = next(f for f in self._plan.fixations if f.key == pick)
        return Target(fx, (float(aim[0]), float(aim[1])), eta, credit, self._cursor.cycle)

    def _aim(self, fix: Fix, current_pose) -> tuple[np.ndarray, float]:
        cur = None if current_pose is None else np.asarray(current_pose, dtype=float)
        v = (self._vel[fix.members].mean(axis=0)
             if self._vel is not None and fix.members else None)
        return lead_aim(fix.pose, v, cur, self._mm, self.lead_s, self.limits)

    def mark_attended(self, point_ids) -> None:
        """Count extra credits in the current cycle (e.g. points the server saw in the fovea)."""
        self._cursor.mark(pid for pid in point_ids if pid in self._index)

    def resume_after(self, key: int | None) -> None:
        """Continue the walk after fixation `key` (None: at the one nearest the head)."""
        if key is not None and key not in self._fixes:
            raise KeyError(f"no fixation {key}")
        self._cursor.last = key

    def reset_cycle(self) -> None:
        """Forget this cycle's credits (e.g. after the head was moved by hand)."""
        self._cursor.done = set()

    @property
    def cycle(self) -> int:
        return self._cursor.cycle
