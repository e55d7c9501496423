"""The head configuration file: validation with key paths, round trips, atomic saves."""

from __future__ import annotations

import math
import os

import pytest

from neck_driver import config as c
from neck_driver.errors import ConfigError

pytestmark = pytest.mark.ideal_only("builds no servo")


def test_default_config_is_the_demo_head():
    cfg = c.default_config()
    assert (cfg.pan.id, cfg.tilt.id) == (1, 2)
    assert cfg.pan.model == cfg.tilt.model == "xl430-w250"
    assert cfg.bus.baud == 1_000_000
    assert cfg.geometry.pan_axis == (0.18, 0.0, 1.1)
    assert (cfg.camera.hfov_deg, cfg.camera.vfov_deg, cfg.camera.fovea) == (58.0, 45.0, 0.5)
    assert cfg.bus.profile == "velocity"


def _look_at(cfg, point):
    """(pan, tilt) that puts ``point`` on the camera's optical axis (local test helper)."""
    g = cfg.geometry
    dx, dy = point[0] - g.pan_axis[0], point[1] - g.pan_axis[1]
    pan = math.atan2(dy, dx)
    r = math.hypot(dx, dy) - g.tilt_offset[0]
    h = point[2] - g.pan_axis[2] - g.tilt_offset[2]
    cx, cz = g.camera_offset[0], g.camera_offset[2]

    def miss(t):  # signed distance of the point from the optical axis at tilt t
        px = r - (cx * math.cos(t) - cz * math.sin(t))
        pz = h - (cx * math.sin(t) + cz * math.cos(t))
        return pz * math.cos(t) - px * math.sin(t)

    lo, hi = -1.55, 1.55
    for _ in range(80):
        mid = (lo + hi) / 2
        if miss(lo) * miss(mid) <= 0:
            hi = mid
        else:
            lo = mid
    return pan, (lo + hi) / 2


def test_default_limits_cover_every_point_of_the_three_demo_tables():
    cfg = c.default_config()
    for cx, cy in ((1.0, 0.0), (1.5, 2.0), (1.5, -2.0)):
        for k in range(16):
            for rr in (0.0, 0.3, 0.6):
                for z in (0.75, 0.875, 1.0):
                    a = 2 * math.pi * k / 16
                    pan, tilt = _look_at(cfg, (cx + rr * math.cos(a), cy + rr * math.sin(a), z))
                    assert cfg.pan.min < pan < cfg.pan.max
                    assert cfg.tilt.min < tilt < cfg.tilt.max


def test_default_ranges_fit_single_turn_position_mode():
    cfg = c.default_config()
    for j in (cfg.pan, cfg.tilt):
        lo, hi = j.units.tick_range(j.min, j.max)
        assert 0 <= lo < hi <= 4095


def test_save_and_load_round_trip(tmp_path):
    cfg = c.default_config()
    path = tmp_path / "head.toml"
    c.save_config(cfg, path)
    text = path.read_text()
    first = [ln for ln in text.splitlines() if ln and not ln.startswith("#")][0]
    assert first == "schema = 1"
    assert c.load_config(path) == cfg
    assert os.listdir(tmp_path) == ["head.toml"]


def test_rest_is_optional(tmp_path):
    d = c.default_config().to_dict()
    del d["rest"]
    assert c.HeadConfig.from_dict(d).rest is None


def test_save_is_atomic(tmp_path, monkeypatch):
    path = tmp_path / "head.toml"
    c.save_config(c.default_config(), path)
    before = path.read_text()

    def broken(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken)
    other = c.HeadConfig.from_dict({**c.default_config().to_dict(), "rest": {"pan": 0.5,
                                                                            "tilt": 0.0}})
    with pytest.raises(OSError):
        c.save_config(other, path)
    assert path.read_text() == before
    assert os.listdir(tmp_path) == ["head.toml"]


def _with(path: str, value):
    d = c.default_config().to_dict()
    node = d
    parts = path.split(".")
    for p in parts[:-1]:
        node = node[p]
    if value is _DELETE:
        del node[parts[-1]]
    else:
        node[parts[-1]] = value
    return d


_DELETE = object()


@pytest.mark.parametrize("key,value", [
    ("pan.id", 300), ("pan.id", "1"), ("pan.id", True), ("tilt.id", 1),
    ("pan.model", "ax-12"), ("pan.min", -4.0), ("pan.max", float("nan")),
    ("tilt.max", -1.3), ("pan.max_velocity", 0.0), ("pan.max_velocity", 100.0),
    ("tilt.max_acceleration", -1.0), ("pan.reverse", 1), ("pan.zero_offset", 5000),
    ("pan.zero_offset", 1.5), ("pan.timing_excess_s", -0.1), ("bus.baud", 12345),
    ("bus.baud", 4_500_000), ("bus.latency_ms", -1), ("bus.retries", 20),
    ("bus.profile", "fast"), ("geometry.pan_axis", [0, 0]), ("geometry.camera_offset", [0, 0, 99]),
    ("camera.hfov_deg", 0.0), ("camera.fovea", 1.5), ("rest.pan", 3.0), ("schema", 2),
    ("pan.max_velocity", _DELETE), ("camera.fovea", _DELETE), ("schema", _DELETE),
    ("rest.tilt", _DELETE), ("pan", _DELETE), ("pan.bogus", 1), ("bogus", 1),
    ("geometry.extra", [0, 0, 0]),
])
def test_every_field_is_validated_with_its_key_path(key, value):
    with pytest.raises(ConfigError) as e:
        c.HeadConfig.from_dict(_with(key, value))
    assert e.value.key == key


def test_joint_range_error_names_the_allowed_range():
    with pytest.raises(ConfigError) as e:
        c.HeadConfig.from_dict(_with("pan.max_velocity", 100.0))
    assert e.value.key == "pan.max_velocity"
    assert "6.35" in str(e.value)  # the XL430's Velocity Limit in rad/s


def test_zero_offset_and_reverse_shift_the_allowed_range():
    d = _with("pan.zero_offset", 1000)
    d["pan"]["max"] = 3.0  # beyond tick 4095 once the zero moved by 1000 ticks
    with pytest.raises(ConfigError) as e:
        c.HeadConfig.from_dict(d)
    assert e.value.key == "pan.max"
    d["pan"]["reverse"] = True  # reversed with the zero moved, +-1.5 rad still fits
    d["pan"]["max"] = 1.5
    d["pan"]["min"] = -1.5
    assert c.HeadConfig.from_dict(d).pan.units.tick_range(-1.5, 1.5)[0] >= 0


def test_load_reports_the_path_and_key(tmp_path):
    path = tmp_path / "bad.toml"
    c.save_config(c.default_config(), path)
    path.write_text(path.read_text().replace("max_velocity = 2.0", "max_velocity = -2.0", 1))
    with pytest.raises(ConfigError) as e:
        c.load_config(path)
    assert e.value.key == "pan.max_velocity" and e.value.path == str(path)
    path.write_text("schema = = 1")
    with pytest.raises(ConfigError) as e:
        c.load_config(path)
    assert e.value.path == str(path)
    with pytest.raises(ConfigError):
        c.load_config(tmp_path / "missing.toml")


def test_dataclasses_are_frozen_and_validate_when_built_directly():
    cfg = c.default_config()
    with pytest.raises(AttributeError):
        cfg.pan.min = 0.0
    with pytest.raises(ConfigError) as e:
        c.JointConfig(id=1, model="xl430-w250", min=1.0, max=0.0, max_velocity=1.0,
                      max_acceleration=1.0)
    assert e.value.key == "max"


def test_integers_are_accepted_for_real_fields():
    d = _with("pan.max_velocity", 2)
    assert c.HeadConfig.from_dict(d).pan.max_velocity == 2.0
    assert isinstance(c.HeadConfig.from_dict(d).pan.max_velocity, float)


@pytest.mark.parametrize("key,value", [
    ("pan.id", 300), ("pan.model", "ax-12"), ("tilt.id", 1), ("pan.bogus", 1), ("bogus", 1),
    ("pan.max_velocity", _DELETE), ("geometry.pan_axis", [0, 0]),
])
def test_a_file_error_names_its_key_once(tmp_path, key, value):
    import tomli_w

    path = tmp_path / "head.toml"
    path.write_text(tomli_w.dumps(_with(key, value)))
    with pytest.raises(ConfigError) as e:
        c.load_config(path)
    assert e.value.key == key
    text = str(e.value)
    assert text.startswith(f"{path}: {key}") and text.count(key) == 1, text
