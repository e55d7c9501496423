"""The head presets: ``--head`` names, and the TIAGo head checked number by number against
the files it cites (typed here from PAL's repositories at the commits the preset names),
and driven on emulated servos within exactly its limits and speeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neck_driver.config import default_config
from neck_driver.errors import ConfigError, LimitError
from neck_driver.presets import load_head, load_preset, preset_names, preset_path

# pal-robotics/tiago_robot foxy-devel 33d7addf, tiago_description/urdf/head/head.urdf.xacro
HEAD_MAX_VEL = 3.0
HEAD_1_LIMITS_DEG = (-75.0, 75.0)
HEAD_2_LIMITS_DEG = (-60.0, 45.0)
HEAD_EPS = 0.07                       # soft limits of the safety controller
HEAD_1_ORIGIN = ((0.182, 0.0, 0.0), (0.0, 0.0, 0.0))          # in torso_lift_link
HEAD_2_ORIGIN = ((0.005, 0.0, 0.098), (math.pi / 2, 0.0, 0.0))  # in head_1_link, axis z
# tiago_description/urdf/torso/torso.urdf.xacro
TORSO_FIXED_ORIGIN = (-0.062, 0.0, 0.193)                      # in base_link
TORSO_LIFT_ORIGIN = (0.0, 0.0, 0.597)
# tiago_bringup/config/motions/..._pal-gripper_no-ft-sensor.yaml: "home" ends at 0.15 m
TORSO_LIFT = 0.15
# tiago_description/urdf/sensors/xtion_pro_live.urdf.xacro: head_front_camera_rgb_joint
RGB_ORIGIN = (0.0, 0.022, 0.0)
# humble-devel 9c460fbe, tiago_description/urdf/calibration/calibration_constants.urdf.xacro
CAMERA_ORIGIN = ((0.0908, 0.08, 0.0), (-math.pi / 2, 0.0, 0.0))  # in head_2_link
# pal-robotics/pmb2_robot foxy-devel 58cba9be, pmb2_description/urdf/base/base.urdf.xacro
WHEEL_RADIUS = 0.0985                 # base_footprint -> base_link z
# Asus Xtion PRO LIVE, as gb_attention 1.0.0's AttentionServerNode.hpp: H_FOV, V_FOV
XTION_FOV_DEG = (58.0, 45.0)


def _tf(xyz, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A URDF origin as a 4x4 transform (fixed-axis roll, pitch, yaw)."""
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    m = np.eye(4)
    m[:3, :3] = rz @ ry @ rx
    m[:3, 3] = xyz
    return m


def _rot_z(q: float) -> np.ndarray:
    return _tf((0.0, 0.0, 0.0), (0.0, 0.0, q))


def test_presets_are_named_and_default_is_the_demo_head():
    assert preset_names() == ["default", "tiago"]
    assert load_preset("default") == default_config() == load_head("default")
    assert preset_path("tiago").is_file()


def test_head_spec_is_a_preset_or_a_file(tmp_path):
    from neck_driver.config import save_config

    path = tmp_path / "mine.toml"
    save_config(load_preset("tiago"), path)
    assert load_head(str(path)) == load_preset("tiago")
    with pytest.raises(ConfigError) as e:
        load_head("tiagoo")
    assert e.value.key == "head"
    with pytest.raises(ConfigError):
        preset_path("tiagoo")


def test_tiago_joint_limits_and_speeds_are_the_urdf_ones():
    cfg = load_preset("tiago")
    lo, hi = (math.radians(d) for d in HEAD_1_LIMITS_DEG)
    assert cfg.pan.limits == pytest.approx((lo + HEAD_EPS, hi - HEAD_EPS), abs=1e-6)
    lo, hi = (math.radians(d) for d in HEAD_2_LIMITS_DEG)
    assert cfg.tilt.limits == pytest.approx((lo + HEAD_EPS, hi - HEAD_EPS), abs=1e-6)
    assert cfg.pan.max_velocity == cfg.tilt.max_velocity == HEAD_MAX_VEL
    # No published acceleration: the demo head's, so the heads differ in cited numbers only.
    assert cfg.pan.max_acceleration == default_config().pan.max_acceleration
    assert cfg.tilt.max_acceleration == default_config().tilt.max_acceleration
    assert (cfg.camera.hfov_deg, cfg.camera.vfov_deg) == XTION_FOV_DEG
    assert cfg.camera.fovea == 0.5


def test_tiago_geometry_is_the_urdf_chain_from_base_footprint():
    cfg = load_preset("tiago")
    g = cfg.geometry
    lift = _tf((0.0, 0.0, WHEEL_RADIUS)) @ _tf(TORSO_FIXED_ORIGIN) \
        @ _tf(TORSO_LIFT_ORIGIN) @ _tf((0.0, 0.0, TORSO_LIFT))
    head_1 = lift @ _tf(*HEAD_1_ORIGIN)
    assert g.pan_axis == pytest.approx(tuple(head_1[:3, 3]), abs=1e-9)
    for pan, tilt in [(0.0, 0.0), (0.7, -0.4), (-1.1, 0.5)]:
        # head_2 turns about its own z, which the +90 deg roll makes the pan frame's -y:
        # a positive head_2_joint looks up, as our tilt.
        head_2 = head_1 @ _rot_z(pan) @ _tf(*HEAD_2_ORIGIN) @ _rot_z(tilt)
        rgb = head_2 @ _tf(*CAMERA_ORIGIN) @ _tf(RGB_ORIGIN)
        c_pan, s_pan = math.cos(pan), math.sin(pan)
        c_t, s_t = math.cos(tilt), math.sin(tilt)
        rz = np.array([[c_pan, -s_pan, 0], [s_pan, c_pan, 0], [0, 0, 1]])
        ry = np.array([[c_t, 0, -s_t], [0, 1, 0], [s_t, 0, c_t]])   # Ry(-tilt)
        ours = np.array(g.pan_axis) + rz @ (np.array(g.tilt_offset) + ry @ np.array(g.camera_offset))
        assert ours == pytest.approx(rgb[:3, 3], abs=1e-9)
        # The camera frame looks along the tilted x axis, as the kinematics assume.
        assert rgb[:3, :3] @ np.array([1.0, 0, 0]) == pytest.approx(rz @ ry @ [1.0, 0, 0])
    assert g.pan_axis[2] + g.tilt_offset[2] + g.camera_offset[2] == pytest.approx(1.2165)


def test_emulated_servos_follow_the_tiago_limits_and_speed():
    from neck_driver.clock import SimClock
    from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus
    from neck_driver.neck import Neck

    cfg = load_preset("tiago")
    clock = SimClock()
    bus = FakeBus([EmulatedServo(1, cfg.pan.model), EmulatedServo(2, cfg.tilt.model)],
                  clock=clock)
    register_bus("preset-tiago", bus)
    try:
        with Neck.connect("fake://preset-tiago", cfg, clock=clock) as neck:
            t0 = clock.now()
            arrival = neck.move_to(cfg.pan.max, cfg.tilt.min)
            d, v, a = cfg.pan.max, cfg.pan.max_velocity, cfg.pan.max_acceleration
            assert arrival - t0 == pytest.approx(d / v + v / a, rel=0.02)
            peak = 0.0
            while clock.now() < arrival:
                clock.advance(0.02)
                peak = max(peak, abs(neck.state().pan.velocity))
            clock.advance(0.2)
            st = neck.state()
            assert st.pan.position == pytest.approx(cfg.pan.max, abs=0.002)
            assert st.tilt.position == pytest.approx(cfg.tilt.min, abs=0.002)
            assert peak == pytest.approx(cfg.pan.max_velocity, rel=0.03)
            for pan, tilt in [(cfg.pan.max + 0.01, 0.0), (0.0, cfg.tilt.max + 0.01)]:
                with pytest.raises(LimitError):
                    neck.move_to(pan, tilt)
    finally:
        unregister_bus("preset-tiago")
