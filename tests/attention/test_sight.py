"""Where the head looks for a point: its centring pose within the limits, else the nearest
in-limits pose that holds it in the fovea, checked against a brute-force grid; and the one
fovea test every user shares."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from attention.clients import TABLE_POINTS
from attention.kinematics import PAN_LIMIT, REACHABLE, HeadModel
from attention.sight import sight
from attention.trials.scenario_file import bundled_scenarios, load_scenario


def paper_head() -> HeadModel:
    return HeadModel.from_config(load_scenario(bundled_scenarios()["exp2_one_table"]).head_config())


def grid_nearest(head: HeadModel, xyz: np.ndarray, centre: np.ndarray, step: float,
                 window: float = 0.7):
    """Per point: the distance from its centring pose to the nearest pose of a grid (over
    the aim limits, within ``window`` of the centre clamped into them) that holds it in the
    planning fovea (inf if none)."""
    (plo, phi), (tlo, thi) = head.aim_limits
    out = np.full(len(xyz), np.inf)
    for i in range(len(xyz)):
        cp, ct = np.clip(centre[i, 0], plo, phi), np.clip(centre[i, 1], tlo, thi)
        pans = np.arange(max(plo, cp - window), min(phi, cp + window) + 1e-12, step)
        tilts = np.arange(max(tlo, ct - window), min(thi, ct + window) + 1e-12, step)
        P, T = (a.ravel() for a in np.meshgrid(np.append(pans, phi if cp == phi else pans[0]),
                                               np.append(tilts, thi if ct == thi else tilts[0])))
        held = head.fovea_mask(P, T, xyz[i], head.fovea_margin)
        if held.any():
            out[i] = np.hypot(P[held] - centre[i, 0], T[held] - centre[i, 1]).min()
    return out


def test_a_table_straddling_the_pan_limit_is_seen_from_the_limit():
    head = paper_head()
    base = np.array([1.6 * math.cos(1.9), 1.6 * math.sin(1.9), 0.0])
    xyz = np.array(TABLE_POINTS) + base
    s = sight(head, xyz)
    (plo, phi), (tlo, thi) = head.aim_limits
    # Centred past the pan limit, yet held by a pose at the limit.
    past = np.flatnonzero(s.centre_pan > head.pan_limits[1])
    seen = past[s.reachable[past]]
    assert len(seen) >= 2 and len(past) > len(seen)
    assert s.off_centre[seen].all()
    assert np.allclose(s.pan[seen], phi)
    for i in np.flatnonzero(s.reachable):
        assert plo <= s.pan[i] <= phi and tlo <= s.tilt[i] <= thi
        assert head.fovea_mask(s.pan[i], s.tilt[i], xyz[i], head.fovea_margin)
    # Those centred inside look at their centre.
    inside = np.flatnonzero(s.centre_pan < phi)
    assert np.array_equal(s.pan[inside], s.centre_pan[inside])
    # The rest: no pose within the limits holds them, and the reason says so.
    lost = np.flatnonzero(~s.reachable)
    assert len(lost) and (s.reason[lost] == PAN_LIMIT).all()
    assert np.isnan(s.pan[lost]).all()
    centre = np.column_stack([s.centre_pan, s.centre_tilt])
    best = grid_nearest(head, xyz, centre, 0.004)
    assert np.isinf(best[lost]).all()
    d = np.hypot(s.pan - s.centre_pan, s.tilt - s.centre_tilt)
    assert (d[seen] <= best[seen] + 1e-9).all() and (best[seen] <= d[seen] + 0.006).all()


@settings(max_examples=20, deadline=None)
@given(seed=st.integers(0, 10_000), off=st.tuples(st.floats(-0.08, 0.08), st.floats(-0.05, 0.05),
                                                  st.floats(0.0, 0.12)))
def test_sight_agrees_with_a_grid_search_near_every_limit(seed, off):
    base = paper_head()
    head = HeadModel(base.pan_axis, (0.0, off[1], off[2]), (off[0] + 0.05, 0.0, 0.05),
                     base.hfov, base.vfov, base.fovea, base.pan_limits, base.tilt_limits)
    rng = np.random.default_rng(seed)
    n = 8
    # Points around the head whose centring poses straddle the pan and the tilt limits.
    az = rng.choice([-1, 1], n) * rng.uniform(1.6, 2.4, n)
    r = rng.uniform(0.6, 3.0, n)
    z = rng.uniform(-0.5, 3.5, n)
    xyz = np.column_stack([0.18 + r * np.cos(az), r * np.sin(az), z])
    s = sight(head, xyz)
    centre = np.column_stack([s.centre_pan, s.centre_tilt])
    ok = np.isfinite(centre).all(axis=1)
    best = grid_nearest(head, xyz[ok], centre[ok], 0.005)
    reach = s.reachable[ok]
    assert not (np.isfinite(best) & ~reach).any()         # a held grid pose: reachable
    d = np.hypot(s.pan - s.centre_pan, s.tilt - s.centre_tilt)[ok]
    assert (d[reach] <= best[reach] + 1e-9).all()          # ... and nearest
    (plo, phi), (tlo, thi) = head.aim_limits
    for i in np.flatnonzero(s.reachable):
        assert plo <= s.pan[i] <= phi and tlo <= s.tilt[i] <= thi
        assert head.fovea_mask(s.pan[i], s.tilt[i], xyz[i], head.fovea_margin)


def test_one_fovea_test_for_planning_crediting_and_metrics():
    head = paper_head()
    rng = np.random.default_rng(2)
    xyz = np.column_stack([rng.uniform(0.3, 3, 50), rng.uniform(-2, 2, 50), rng.uniform(0, 2, 50)])
    poses = np.column_stack([rng.uniform(-1.9, 1.9, 70), rng.uniform(-1.3, 0.6, 70)])
    many = head.in_fovea_many(poses[:, 0], poses[:, 1], xyz)
    single = np.array([head.in_fovea(p, t, xyz) for p, t in poses])
    covers = head.covers(xyz)(poses, np.arange(50))
    assert many.any() and (many == single).all() and (covers == many).all()
    pairs = head.covers(xyz, head.fovea_margin).pairs(poses[:50], np.arange(50))
    assert (pairs == np.diagonal(head.in_fovea_many(poses[:50, 0], poses[:50, 1], xyz,
                                                    margin=head.fovea_margin))).all()
    slack = head.fovea_slack(poses[:, 0, None], poses[:, 1, None], xyz[None])
    assert ((slack >= 0) == many).all()
    # The planning margin holds less, never more.
    inner = head.in_fovea_many(poses[:, 0], poses[:, 1], xyz, margin=head.fovea_margin)
    assert not (inner & ~many).any()


def test_unresolved_and_too_close_points_keep_their_reasons():
    head = paper_head()
    s = sight(head, np.array([[np.nan, 0, 0], [0.18, 0.0, 1.15], [2.0, 0.0, 1.0]]))
    assert s.reason[0] != REACHABLE and s.reason[1] != REACHABLE and s.reason[2] == REACHABLE
    assert s.reason_name(2) == "reachable"
