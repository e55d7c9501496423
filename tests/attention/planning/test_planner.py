"""CoveragePlanner: cyclic coverage with fairness, fixed direction, incremental repair,
unreachable points, aiming at moving points."""

import numpy as np
import pytest

from attention.planning import BoxFovea, CoveragePlanner, ProfileMetric
from attention.planning.tour import direction_vote

pytestmark = pytest.mark.ideal_only("builds no servo")

METRIC = ProfileMetric(2.0, 8.0, 2.0, 8.0)
FOVEA = BoxFovea.from_camera(58, 45, 0.5)
LIMITS = ((-1.6, 1.6), (-1.0, 0.3))


def scene(n, seed):
    rng = np.random.default_rng(seed)
    targets = np.column_stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-0.95, 0.25, n)])
    return [f"obj.o{seed}.{i}" for i in range(n)], targets


def check_plan(plan, ids, targets, fovea=FOVEA):
    assigned = [pid for f in plan.fixations for pid in f.point_ids]
    assert len(assigned) == len(set(assigned))
    assert set(assigned) | set(plan.unreachable) == set(ids)
    index = {pid: i for i, pid in enumerate(ids)}
    for f in plan.fixations:
        held = fovea.covers_targets(np.array([f.pose]), targets[[index[p] for p in f.point_ids]])
        assert held.all()
        assert set(f.point_ids) <= set(f.holds)
    P = np.array([f.pose for f in plan.fixations]).reshape(-1, 2)
    if len(P) > 1:
        legs = [METRIC(P[i], P[(i + 1) % len(P)]) for i in range(len(P))]
        assert np.allclose(plan.legs_s, legs)
    assert plan.cycle_time_s == pytest.approx(sum(plan.legs_s) + len(P) * plan.dwell_s)


def walk(planner, steps, pose=(0.0, 0.0)):
    out = []
    for _ in range(steps):
        t = planner.next_fixation(pose)
        out.append(t)
        pose = t.pose
    return out


def test_every_point_once_per_cycle_in_a_fixed_direction():
    ids, targets = scene(40, 1)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, limits=LIMITS)
    plan = planner.update(ids, targets)
    check_plan(plan, ids, targets)
    k = len(plan.fixations)
    visits = walk(planner, 5 * k)
    keys = [t.fixation.key for t in visits]
    # the same cyclic sequence every cycle
    for c in range(1, 5):
        assert keys[c * k:(c + 1) * k] == keys[:k]
    assert sorted(keys[:k]) == sorted(plan.order)
    # it is the plan's order, rotated
    start = plan.order.index(keys[0])
    assert tuple(keys[:k]) == plan.order[start:] + plan.order[:start]
    for c in range(5):
        credited = [pid for t in visits[c * k:(c + 1) * k] for pid in t.credit]
        assert sorted(credited) == sorted(ids)
        assert {t.cycle for t in visits[c * k:(c + 1) * k]} == {visits[c * k].cycle}


def test_first_fixation_is_the_nearest_one():
    ids, targets = scene(20, 2)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA)
    plan = planner.update(ids, targets)
    here = plan.fixations[3].pose
    assert planner.next_fixation(here).fixation.key == plan.fixations[3].key


def successor_pairs(order):
    return {(a, b) for a, b in zip(order, order[1:] + order[:1])}


def test_repair_after_add_and_remove_keeps_coverage_and_order():
    ids, targets = scene(60, 3)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, limits=LIMITS)
    base = planner.update(ids, targets)
    rng = np.random.default_rng(0)
    for step in range(30):
        old = list(planner.plan.order)
        if step % 2 == 0:
            new = np.array([[rng.uniform(-1.5, 1.5), rng.uniform(-0.95, 0.25)]])
            ids = ids + [f"new.n.{step}"]
            targets = np.vstack([targets, new])
        else:
            drop = int(rng.integers(len(ids)))
            ids = ids[:drop] + ids[drop + 1:]
            targets = np.delete(targets, drop, axis=0)
        plan = planner.update(ids, targets)
        assert not plan.rebuilt
        check_plan(plan, ids, targets)
        kept = [k for k in plan.order if k in old]
        old_kept = [k for k in old if k in plan.order]
        # the surviving fixations keep most of their cyclic successions, in the same direction
        broken = len(successor_pairs(old_kept) - successor_pairs(kept))
        assert broken <= 4
        rank = {k: i for i, k in enumerate(old_kept)}
        assert direction_vote([rank[k] for k in kept], len(old_kept)) > 0
    assert len(planner.plan.fixations) <= len(base.fixations) + 10


def test_a_new_table_is_grouped_not_one_fixation_per_point():
    ids, targets = scene(10, 4)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA)
    k0 = len(planner.update(ids, targets).fixations)
    cluster = np.array([[1.0, -0.3]]) + np.random.default_rng(1).uniform(-0.1, 0.1, (8, 2))
    ids2 = ids + [f"table.t9.{i}" for i in range(8)]
    plan = planner.update(ids2, np.vstack([targets, cluster]))
    check_plan(plan, ids2, np.vstack([targets, cluster]))
    assert len(plan.fixations) <= k0 + 2


def test_moving_points_stay_or_move_to_another_fixation():
    ids, targets = scene(30, 5)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, limits=LIMITS)
    plan = planner.update(ids, targets)
    who = {pid: f.key for f in plan.fixations for pid in f.point_ids}
    t2 = targets.copy()
    t2[0] += [0.01, 0.005]                     # a small move: same fixation
    plan = planner.update(ids, t2)
    check_plan(plan, ids, t2)
    assert {pid: f.key for f in plan.fixations for pid in f.point_ids}[ids[0]] == who[ids[0]]
    t3 = t2.copy()
    t3[1] = [-t3[1, 0], t3[1, 1]]             # far away: re-placed, still covered once
    plan = planner.update(ids, t3)
    check_plan(plan, ids, t3)
    for _step in range(40):                     # a point walking steadily across the scene
        t3[2] += [0.05, 0.0]
        t3[2, 0] = np.clip(t3[2, 0], -1.55, 1.55)
        plan = planner.update(ids, t3)
        check_plan(plan, ids, t3)


def test_unreachable_points_are_reported_and_recovered():
    ids, targets = scene(12, 6)
    ids = ids + ["far.f.0"]
    targets = np.vstack([targets, [[2.5, 0.0]]])
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, limits=LIMITS)
    plan = planner.update(ids, targets)
    check_plan(plan, ids, targets)
    assert plan.unreachable == ("far.f.0",)
    assert all("far.f.0" not in f.holds for f in plan.fixations)
    credited = [pid for t in walk(planner, 3 * len(plan.fixations)) for pid in t.credit]
    assert "far.f.0" not in credited
    targets[-1] = [1.4, 0.0]                   # it comes into reach
    plan = planner.update(ids, targets)
    check_plan(plan, ids, targets)
    assert plan.unreachable == ()


def test_fairness_holds_across_repairs():
    ids, targets = scene(25, 7)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, limits=LIMITS)
    planner.update(ids, targets)
    rng = np.random.default_rng(3)
    credited_in_cycle = {}
    pose = (0.0, 0.0)
    present = set(ids)
    cycle = None
    for step in range(200):
        if step % 7 == 3:
            if rng.random() < 0.5 and len(ids) > 3:
                drop = int(rng.integers(len(ids)))
                ids = ids[:drop] + ids[drop + 1:]
                targets = np.delete(targets, drop, axis=0)
            else:
                ids = ids + [f"n.x.{step}"]
                targets = np.vstack([targets, rng.uniform([-1.5, -0.9], [1.5, 0.2])])
            planner.update(ids, targets)
            present = set(ids)
        t = planner.next_fixation(pose)
        pose = t.pose
        if t.cycle != cycle:
            if cycle is not None:
                # a cycle ends only when every current point was credited in it
                assert present <= credited_in_cycle[cycle]
            cycle = t.cycle
            credited_in_cycle[cycle] = set()
        for pid in t.credit:
            assert pid not in credited_in_cycle[cycle]        # never twice in one cycle
            credited_in_cycle[cycle].add(pid)


def test_cursor_continues_after_removing_the_next_fixation():
    ids, targets = scene(30, 8)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA)
    plan = planner.update(ids, targets)
    first = planner.next_fixation((0, 0)).fixation.key
    order = list(plan.order)
    i = order.index(first)
    nxt, after = order[(i + 1) % len(order)], order[(i + 2) % len(order)]
    doomed = set(next(f for f in plan.fixations if f.key == nxt).point_ids)
    keep = [j for j, pid in enumerate(ids) if pid not in doomed]
    ids2 = [ids[j] for j in keep]
    plan = planner.update(ids2, targets[keep])
    assert nxt not in plan.order
    assert planner.next_fixation().fixation.key == after


def test_mark_attended_skips_a_fixation_already_done():
    ids, targets = scene(30, 9)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA)
    plan = planner.update(ids, targets)
    first = planner.next_fixation((0, 0)).fixation.key
    i = plan.order.index(first)
    skip = plan.fixations[(i + 1) % len(plan.order)]
    planner.mark_attended(skip.point_ids)
    assert planner.next_fixation().fixation.key == plan.order[(i + 2) % len(plan.order)]


def test_aiming_at_moving_points():
    ids = ["person.p.0", "table.t.0"]
    targets = np.array([[0.0, 0.0], [1.0, -0.4]])
    vel = np.array([[0.2, 0.0], [0.0, 0.0]])
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, lead_s=0.5)
    plan = planner.update(ids, targets, velocities=vel)
    person = next(f for f in plan.fixations if "person.p.0" in f.point_ids)
    here = (1.0, -0.4)
    planner.resume_after(next(f.key for f in plan.fixations if f.key != person.key))
    t = planner.next_fixation(here)
    assert t.fixation.key == person.key
    assert t.move_time_s == pytest.approx(METRIC(here, t.pose))
    expected = np.array(person.pose) + vel[0] * (t.move_time_s + 0.5)
    assert np.allclose(t.pose, expected, atol=1e-3)       # the fixed point
    still = planner.next_fixation(t.pose)
    assert still.pose == still.fixation.pose              # static points: no prediction


def test_rebuild_keeps_the_direction():
    ids, targets = scene(50, 10)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA)
    old = planner.update(ids, targets)
    old_rank = {pid: r for r, f in enumerate(old.fixations) for pid in f.point_ids}
    for flip in range(3):
        t2 = targets + np.random.default_rng(flip).normal(0, 0.01, targets.shape)
        plan = planner.update(ids, t2, rebuild=True)
        assert plan.rebuilt
        check_plan(plan, ids, t2)
        ranks = [int(np.median([old_rank[p] for p in f.point_ids])) for f in plan.fixations]
        assert direction_vote(ranks, len(old.fixations)) > 0


def test_black_box_covers_without_a_fovea_model():
    ids, targets = scene(20, 11)
    covers = FOVEA.bind(targets)
    planner = CoveragePlanner(METRIC, 1.0)
    plan = planner.update(ids, targets, covers=covers)       # extents probed
    check_plan(plan, ids, targets)
    plan = planner.update(ids[:-1], targets[:-1], covers=FOVEA.bind(targets[:-1]))
    check_plan(plan, ids[:-1], targets[:-1])


def test_bad_input():
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA)
    with pytest.raises(ValueError):
        planner.update(["a", "a"], np.zeros((2, 2)))
    with pytest.raises(ValueError):
        planner.update(["a"], np.zeros((2, 2)))
    with pytest.raises(ValueError):
        planner.update(["a"], np.array([[np.nan, 0.0]]))
    with pytest.raises(ValueError):
        CoveragePlanner(METRIC, 1.0).update(["a"], np.zeros((1, 2)))
    empty = planner.update([], np.zeros((0, 2)))
    assert empty.fixations == () and empty.cycle_time_s == 0.0
    assert planner.next_fixation((0, 0)) is None
    one = planner.update(["a"], np.array([[0.2, 0.1]]))
    assert one.max_gap_s == 0.0 and len(one.fixations) == 1


def test_slack_shortens_the_cycle_and_keeps_every_point_held():
    ids, targets = scene(40, 12)
    centred = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, limits=LIMITS).update(ids, targets)
    planner = CoveragePlanner(METRIC, 1.0, fovea=FOVEA, limits=LIMITS, slack=1.0)
    slid = planner.update(ids, targets)
    check_plan(slid, ids, targets)
    assert len(slid.fixations) == len(centred.fixations)
    assert slid.cycle_time_s <= centred.cycle_time_s + 1e-9
    rng = np.random.default_rng(5)
    for step in range(10):                      # repairs with slack stay valid
        ids = ids + [f"s.x.{step}"]
        targets = np.vstack([targets, rng.uniform([-1.5, -0.9], [1.5, 0.2])])
        check_plan(planner.update(ids, targets), ids, targets)
    with pytest.raises(ValueError):
        CoveragePlanner(METRIC, 1.0, fovea=FOVEA, slack=1.5)


def pinhole_covers(targets, th=0.2772, tv=0.2071):
    """A camera-like fovea without offsets: the point seen in direction (pan_i, tilt_i) is
    in the fovea of the head at (pan, tilt) when |y| <= th x and |z| <= tv x in the camera
    frame (Rz(pan) Ry(-tilt)), as the server's kinematics test it."""
    t = np.asarray(targets, dtype=float)
    d = np.column_stack([np.cos(t[:, 1]) * np.cos(t[:, 0]), np.cos(t[:, 1]) * np.sin(t[:, 0]),
                         np.sin(t[:, 1])])

    def covers(poses, idx):
        p = np.asarray(poses, dtype=float).reshape(-1, 2)
        cp, sp, ct, st = np.cos(p[:, 0]), np.sin(p[:, 0]), np.cos(p[:, 1]), np.sin(p[:, 1])
        ax = np.stack([cp * ct, sp * ct, st], axis=1)
        ay = np.stack([-sp, cp, np.zeros_like(cp)], axis=1)
        az = np.stack([-cp * st, -sp * st, ct], axis=1)
        v = d[np.asarray(idx, dtype=int)]
        x, y, z = ax @ v.T, ay @ v.T, az @ v.T
        return (x > 0) & (np.abs(y) <= th * x) & (np.abs(z) <= tv * x)

    return covers


def test_a_camera_like_black_box_fovea_end_to_end():
    from attention.planning import lower_bound, probe_extents

    ids, targets = scene(30, 13)
    covers = pinhole_covers(targets)
    planner = CoveragePlanner(METRIC, 1.0, limits=LIMITS)          # no fovea model at all
    plan = planner.update(ids, targets, covers=covers)
    index = {pid: i for i, pid in enumerate(ids)}
    assert sorted(p for f in plan.fixations for p in f.point_ids) == sorted(ids)
    for f in plan.fixations:
        assert covers(np.array([f.pose]), [index[p] for p in f.point_ids]).all()
    ext = probe_extents(covers, targets)
    lb = lower_bound(targets, ext, METRIC, 1.0, limits=planner.limits)
    assert 0 < lb.seconds <= plan.max_gap_s
    # the camera's pan extent does widen with |tilt|, as BoxFovea models it
    low, high = np.argmin(np.abs(targets[:, 1])), np.argmax(np.abs(targets[:, 1]))
    assert ext[high, 0] / ext[low, 0] > 1.0
    for step in range(5):                                         # repairs with probing
        targets = targets.copy()
        targets[step] += [0.2, 0.05]
        plan = planner.update(ids, targets, covers=pinhole_covers(targets))
        assert sorted(p for f in plan.fixations for p in f.point_ids) == sorted(ids)
