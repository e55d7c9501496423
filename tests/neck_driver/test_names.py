"""The head file's optional [names] table: the joints' and frames' names on ROS 2."""

from __future__ import annotations

import pytest

from neck_driver.config import HeadConfig, default_config
from neck_driver.errors import ConfigError
from neck_driver.names import Names


def _with(names):
    d = default_config().to_dict()
    d["names"] = names
    return d


def test_defaults_are_the_kg_graphs_frames_and_are_not_written():
    cfg = default_config()
    assert cfg.names == Names()
    assert (cfg.names.robot_frame, cfg.names.pan_joint) == ("robot", "pan")
    assert "names" not in cfg.to_dict()


def test_given_names_round_trip():
    cfg = HeadConfig.from_dict(_with({"pan_joint": "head_pan_joint",
                                      "tilt_joint": "head_tilt_joint",
                                      "robot_frame": "base_link"}))
    assert cfg.names.pan_joint == "head_pan_joint" and cfg.names.robot_frame == "base_link"
    assert cfg.names.camera_frame == "camera"        # what is not given keeps its default
    assert HeadConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize("names, key", [
    ({"pan_joint": "pan joint"}, "names.pan_joint"),
    ({"robot_frame": ""}, "names.robot_frame"),
    ({"camera_frame": "1cam"}, "names.camera_frame"),
    ({"camera_frame": 7}, "names.camera_frame"),
    ({"tilt_joint": "pan"}, "names.tilt_joint"),
    ({"pan_frame": "robot"}, "names.robot_frame"),
    ({"torso_frame": "torso"}, "names.torso_frame"),
])
def test_bad_names_name_the_key(names, key):
    with pytest.raises(ConfigError) as info:
        HeadConfig.from_dict(_with(names))
    assert info.value.key == key
