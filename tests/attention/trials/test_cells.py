"""The cell model of the true fovea (supersets of what every pose holds, split until its
minimum cover is the true one) and part (d) of the bound it feeds: never above the largest
gap of the best periodic schedules an exhaustive search finds, on random scenes."""

from __future__ import annotations

import numpy as np
import pytest

from attention.kinematics import HeadModel
from attention.movetime import MoveTimeModel
from attention.planning import ProfileMetric, probe_extents
from attention.planning.candidates import held_matrix, maximal_rows, unique_rows
from attention.planning.fixations import _masks
from attention.planning.setcover import solve_set_cover
from attention.sight import sight
from attention.trials.bounds import phase_bound, scene_phases
from attention.trials.cells import PoseCells
from attention.trials.oracle import search_schedules
from attention.trials.random_scenes import random_scene

DWELL = 1.0


def largest_gap(D, held, dwell):
    """The largest gap of the periodic schedule dwelling at poses 0..m-1 in turn (moves
    ``D``, ``held`` (m, points)): end of a crediting dwell to the start of the next."""
    m = len(D)
    start = np.zeros(m)
    for i in range(1, m):
        start[i] = start[i - 1] + dwell + D[i - 1, i]
    period = start[-1] + dwell + D[m - 1, 0]
    worst = 0.0
    for x in range(held.shape[1]):
        at = np.flatnonzero(held[:, x])
        assert len(at), "a schedule of the search credits every point"
        nxt = np.append(start[at[1:]], start[at[0]] + period)
        worst = max(worst, float((nxt - start[at] - dwell).max()))
    return worst


def scene_points(seed, tables=(1, 3)):
    scene = random_scene(seed, tables=tables, duration=40.0)
    config = scene.head_config()
    head = HeadModel.from_config(config)
    phase = scene_phases(scene)[0]
    seen = sight(head, phase.xyz)
    rows = np.flatnonzero(seen.reachable)
    centre = np.column_stack([seen.centre_pan[rows], seen.centre_tilt[rows]])
    return config, head, phase, rows, centre


def min_cover(rows):
    sets = rows[rows.any(axis=1)]
    sets = sets[unique_rows(sets)]
    sets = sets[maximal_rows(sets)]
    return solve_set_cover(_masks(sets), rows.shape[1], node_budget=10**6)


@pytest.fixture(scope="module")
def seed0_cells():
    config, head, phase, rows, centre = scene_points(0)
    xyz = phase.xyz[rows]
    ext = probe_extents(head.covers(xyz), centre)
    return head, xyz, centre, ext, PoseCells(head, xyz, centre - ext, centre + ext)


def test_every_pose_holds_no_more_than_the_row_of_its_cell(seed0_cells):
    head, xyz, centre, ext, cells = seed0_cells
    rng = np.random.default_rng(5)
    (plo, phi), (tlo, thi) = head.pan_limits, head.tilt_limits
    lo = np.maximum((centre - ext).min(axis=0), (plo, tlo))
    hi = np.minimum((centre + ext).max(axis=0), (phi, thi))
    poses = rng.uniform(lo, hi, (3000, 2))
    held = head.fovea_mask(poses[:, 0, None], poses[:, 1, None], xyz[None])
    assert held.any(axis=1).sum() > 1000           # most samples hold something
    for p, h in zip(poses, held):
        inside = np.all(np.abs(cells.centres - p) <= cells.half + 1e-12, axis=1)
        assert inside.any()
        assert (cells.may[inside] | ~h).all(axis=1).all()
    # Every pose holding a group lies in the group's box.
    group = np.flatnonzero(held[np.argmax(held.sum(axis=1))])
    glo, ghi = cells.group_box(group)
    holders = poses[held[:, group].all(axis=1)]
    assert np.all(holders >= glo - 1e-12) and np.all(holders <= ghi + 1e-12)


def test_split_cells_reach_the_minimum_cover_a_grid_of_true_poses_finds(seed0_cells):
    head, xyz, centre, ext, cells = seed0_cells
    coarse = PoseCells(head, xyz, centre - ext, centre + ext, refine=0)
    assert len(cells.centres) > len(coarse.centres)
    lower = min_cover(cells.may)
    # Poses on a grid are real poses: their minimum cover is >= the true one.
    axes = [np.arange(lo, hi, 0.005) for lo, hi in
            zip(np.maximum((centre - ext).min(axis=0), (-1.9, -1.3)),
                np.minimum((centre + ext).max(axis=0), (1.9, 0.6)))]
    g = np.meshgrid(*axes)
    grid = np.column_stack([g[0].ravel(), g[1].ravel()])
    upper = min_cover(held_matrix(head.covers(xyz), grid, np.arange(len(xyz))))
    assert lower.optimal and upper.optimal
    assert len(lower.chosen) == len(upper.chosen) == 5
    assert min_cover(coarse.may).lower < 5            # the unsplit widened fovea: fewer


@pytest.mark.parametrize("seed", [0, 2, 6, 7, 8, 9])
def test_bound_never_exceeds_the_largest_gap_of_the_best_periodic_schedules(seed):
    tables = (1, 3) if seed in (0, 2) else (1, 2)
    config, head, phase, rows, centre = scene_points(seed, tables)
    model = MoveTimeModel.from_config(config)
    bound = phase_bound(config, phase.xyz, DWELL)
    ranked, _, _ = search_schedules(head, model, list(phase.ids), phase.xyz, DWELL)
    xyz = phase.xyz[rows]
    metric = ProfileMetric.from_model(model)
    best = np.inf
    for sched in ranked:
        P = np.array(sched.poses)
        held = head.fovea_mask(P[:, 0, None], P[:, 1, None], xyz[None])   # the true fovea
        best = min(best, largest_gap(metric.matrix(P, P), held, DWELL))
    assert bound["bound_s"] <= best + 1e-9
    if seed in (0, 2):          # part (d) gives these scenes' bound
        assert bound["argument"] == "cover-walk"
        assert bound["bound_s"] >= 0.85 * best
