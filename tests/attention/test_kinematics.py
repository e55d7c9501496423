"""Kinematics against hand-computed cases (with offsets), the forward model, the fovea."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from attention.kinematics import NOT_FINITE, PAN_LIMIT, REACHABLE, TILT_LIMIT, TOO_CLOSE, HeadModel
from attention.movetime import MoveTimeModel, joint_time
from neck_driver import profile
from neck_driver.config import default_config

pytestmark = pytest.mark.ideal_only("builds no servo")

DEG = math.pi / 180


def test_zero_offsets_elevation_uses_horizontal_range():
    h = HeadModel()
    pan, tilt, why = h.aim_one((1.0, 1.0, 1.0))
    assert why == REACHABLE
    assert pan == pytest.approx(45 * DEG, abs=1e-12)
    # atan2(z, x) would say 45 deg; the elevation over the horizontal range sqrt(2) is 35.26.
    assert tilt == pytest.approx(math.atan(1 / math.sqrt(2)), abs=1e-12)


def test_lateral_offset_pan():
    # Camera 0.5 m to the left of the pan axis; a point 1 m to the left of the axis.
    # The lens must swing so its line passes the point: pan = 90 - asin(0.5 / 1) = 60 deg.
    h = HeadModel(camera_offset=(0.0, 0.5, 0.0))
    pan, tilt, why = h.aim_one((0.0, 1.0, 0.0))
    assert why == REACHABLE
    assert pan == pytest.approx(60 * DEG, abs=1e-12)
    assert tilt == pytest.approx(0.0, abs=1e-12)
    # Camera at (-0.433, 0.25) looking along (0.5, 0.866): 0.866 m on, it reaches (0, 1).
    c = h.camera_position(pan, tilt)
    d = h.optical_axis(pan, tilt)
    assert c + math.sqrt(0.75) * d == pytest.approx([0.0, 1.0, 0.0], abs=1e-12)


def test_camera_above_tilt_axis_tilts_down():
    # Lens 0.5 m above the tilt axis, point level with the axis 1 m ahead: tilt = -asin(0.5).
    h = HeadModel(camera_offset=(0.0, 0.0, 0.5))
    pan, tilt, why = h.aim_one((1.0, 0.0, 0.0))
    assert (pan, why) == (pytest.approx(0.0), REACHABLE)
    assert tilt == pytest.approx(-30 * DEG, abs=1e-12)
    # Camera at (0.5 sin 30, 0, 0.5 cos 30) looking along (cos 30, 0, -sin 30).
    assert h.camera_position(pan, tilt) == pytest.approx([0.25, 0.0, math.sqrt(3) / 4], abs=1e-12)


def test_paper_head_offsets():
    # The demo head: pan axis (0.18, 0, 1.1), tilt axis 0.05 above it, lens 0.05 ahead of and
    # 0.05 above the tilt axis. A point 1 m ahead of the tilt axis at its height needs the
    # head tilted down by asin(0.05 / 1) so the optical axis (0.05 above) passes through it.
    h = HeadModel.from_config(default_config())
    pan, tilt, why = h.aim_one((1.18, 0.0, 1.15))
    assert why == REACHABLE
    assert pan == pytest.approx(0.0, abs=1e-12)
    assert tilt == pytest.approx(-math.asin(0.05), abs=1e-12)
    # A table-surface point to the left and below: relative to the pan axis (0.82, 1.5, -0.35);
    # horizontal range h = |(0.82, 1.5)|; the tilt axis at +0.05, so u = (h, -0.40).
    pan, tilt, why = h.aim_one((1.0, 1.5, 0.75))
    hr = math.hypot(0.82, 1.5)
    assert pan == pytest.approx(math.atan2(1.5, 0.82), abs=1e-12)
    r = math.hypot(hr, -0.40)
    assert tilt == pytest.approx(math.atan2(-0.40, hr) - math.asin(0.05 / r), abs=1e-12)


def test_all_offsets_closed_form():
    # Lateral e = t_y + c_y = 0.1, tilt axis (0.03, 0.04, 0.1), lens (0.06, 0.06, 0.09).
    h = HeadModel(pan_axis=(0.2, -0.1, 1.0), tilt_offset=(0.03, 0.04, 0.1),
                  camera_offset=(0.06, 0.06, 0.09))
    p = np.array([2.0, 1.0, 0.5])
    q = p - [0.2, -0.1, 1.0]
    rho = math.hypot(q[0], q[1])
    pan_hand = math.atan2(q[1], q[0]) - math.asin(0.1 / rho)
    hr = math.sqrt(rho ** 2 - 0.01)
    ux, uz = hr - 0.03, q[2] - 0.1
    tilt_hand = math.atan2(uz, ux) - math.asin(0.09 / math.hypot(ux, uz))
    pan, tilt, why = h.aim_one(p)
    assert why == REACHABLE
    assert (pan, tilt) == (pytest.approx(pan_hand, abs=1e-12), pytest.approx(tilt_hand, abs=1e-12))
    v = h.to_camera(pan, tilt, p)
    assert v[0] > 0 and abs(v[1]) < 1e-12 and abs(v[2]) < 1e-12


geometry = st.tuples(*[st.floats(-0.1, 0.1)] * 3)


@settings(max_examples=60, deadline=None)
@given(p0=geometry, t=geometry, c=geometry,
       pts=st.lists(st.tuples(st.floats(-4, 4), st.floats(-4, 4), st.floats(-2, 3)),
                    min_size=1, max_size=20))
def test_aim_puts_points_on_the_optical_axis(p0, t, c, pts):
    h = HeadModel(pan_axis=p0, tilt_offset=t, camera_offset=c, pan_limits=(-4, 4),
                  tilt_limits=(-1.55, 1.55))
    pts = np.array(pts)
    a = h.aim(pts)
    for i in np.flatnonzero(a.reachable):
        v = h.to_camera(a.pan[i], a.tilt[i], pts[i])
        assert v[0] > 0
        assert abs(v[1]) <= 1e-9 * max(1, v[0]) and abs(v[2]) <= 1e-9 * max(1, v[0])
        assert h.in_fovea(a.pan[i], a.tilt[i], pts[i])
    # Only points near the head or beyond +-90 deg of tilt may be refused.
    for i in np.flatnonzero(~a.reachable):
        assert a.reason[i] in (TOO_CLOSE, TILT_LIMIT)


def test_unreachable_is_reported_not_clamped():
    h = HeadModel(pan_limits=(-1.0, 1.0), tilt_limits=(-0.5, 0.5), camera_offset=(0.0, 0.2, 0.0))
    a = h.aim([(0.0, 3.0, 0.0),        # pan ~ 86 deg: beyond the limit
               (3.0, 0.2, 3.0),        # tilt 45 deg: beyond
               (0.05, 0.05, 0.0),      # inside the lateral offset circle
               (np.nan, 0.0, 0.0),
               (3.0, 0.2, 0.0)])
    assert a.reason.tolist() == [PAN_LIMIT, TILT_LIMIT, TOO_CLOSE, NOT_FINITE, REACHABLE]
    # The geometric solution is still reported so callers can say how far out it is.
    assert a.pan[0] > 1.0 and a.tilt[1] > 0.5
    assert math.isnan(a.pan[2]) and math.isnan(a.tilt[3])


def test_pan_wraps_into_wide_limits():
    h = HeadModel(pan_limits=(-1.0, 4.0))
    ang = -160 * DEG                       # = 200 deg: reachable only as +3.49 rad
    pan, _, why = h.aim_one((math.cos(ang), math.sin(ang), 0.0))
    assert why == REACHABLE and pan == pytest.approx(ang + 2 * math.pi)


def test_camera_pose_is_rigid():
    h = HeadModel.from_config(default_config())
    m = h.camera_pose(0.7, -0.4)
    r = m[:3, :3]
    assert r @ r.T == pytest.approx(np.identity(3), abs=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert m[:3, 0] == pytest.approx(h.optical_axis(0.7, -0.4))
    # Zero/zero looks along +x, level.
    assert h.optical_axis(0.0, 0.0) == pytest.approx([1, 0, 0])
    assert h.optical_axis(0.0, 0.3)[2] > 0 and h.optical_axis(0.3, 0.0)[1] > 0


def test_fovea_uses_image_plane_tangents():
    h = HeadModel()  # 58 x 45 deg, fovea 0.5, camera at the origin
    th, tv = h.fovea_tangents
    assert th == pytest.approx(0.5 * math.tan(29 * DEG))
    assert tv == pytest.approx(0.5 * math.tan(22.5 * DEG))
    x = 2.0
    pts = np.array([
        [x, th * x * 0.999, 0.0],              # just inside horizontally
        [x, th * x * 1.001, 0.0],              # just outside
        [x, 0.0, -tv * x * 0.999],
        [x, 0.0, tv * x * 1.001],
        [x, th * x * 0.99, tv * x * 0.99],     # corner
        [-x, 0.0, 0.0],                        # behind the camera
        [x, math.tan(15 * DEG) * x, 0.0],      # 15 deg: outside 14.5 (angles), inside 15.5
        [np.nan, 0.0, 0.0],
    ])
    assert h.in_fovea(0.0, 0.0, pts).tolist() == [True, False, True, False, True, False, True,
                                                  False]
    assert math.degrees(h.fovea_half_angles[0]) == pytest.approx(15.5, abs=0.05)


def test_fovea_many_matches_single():
    h = HeadModel(pan_axis=(0.18, 0.02, 1.1), tilt_offset=(0.01, 0.03, 0.05),
                  camera_offset=(0.05, -0.02, 0.05))
    pans = np.linspace(-1.2, 1.2, 25)
    tilts = np.linspace(-0.9, 0.4, 25)
    pts = np.random.default_rng(3).uniform(-1, 1, (40, 3)) + [2, 0, 1]
    m = h.in_fovea_many(pans, tilts, pts)
    assert m.shape == (25, 40) and m.any()
    for k in range(25):
        assert m[k].tolist() == h.in_fovea(pans[k], tilts[k], pts).tolist()


def test_move_time_matches_the_driver_profile():
    cfg = default_config()
    mt = MoveTimeModel.from_config(cfg)
    rng = np.random.default_rng(0)
    d = rng.uniform(0, 3, 200)
    ours = joint_time(d, cfg.pan.max_velocity, cfg.pan.max_acceleration)
    theirs = [profile.move_time(x, cfg.pan.max_velocity, cfg.pan.max_acceleration) for x in d]
    assert ours == pytest.approx(theirs, rel=1e-12)
    # Both joints start together: the slower one decides.
    t = mt.time(0.0, 0.0, 1.0, 0.2)
    assert float(t) == pytest.approx(max(profile.move_time(1.0, 2.0, 8.0), profile.move_time(0.2, 2.0, 8.0)))


def test_move_time_is_a_metric():
    mt = MoveTimeModel(2.0, 8.0, 1.5, 5.0, 0.01, 0.02)
    rng = np.random.default_rng(1)
    poses = rng.uniform(-1.5, 1.5, (30, 2))
    m = mt.matrix(poses[:, 0], poses[:, 1])
    assert np.allclose(m, m.T) and np.all(np.diag(m) == 0)
    # Triangle inequality over every triple.
    assert np.all(m[:, None, :] <= m[:, :, None] + m[None, :, :] + 1e-12)
