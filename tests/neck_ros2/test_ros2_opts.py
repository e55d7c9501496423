"""The --ros2 flags: every bad combination is refused, naming the flag, before anything
opens; a missing extra is named."""

from __future__ import annotations

import argparse
import importlib.util

import pytest

from neck_cli import ros2_opts


def _args(*argv: str, allow_remote: bool = True) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    ros2_opts.add_ros2_options(p, allow_remote=allow_remote)
    if not allow_remote:
        p.add_argument("--allow-remote", action="store_true")
    return p.parse_args(list(argv))


def test_no_ros2_no_problem():
    assert ros2_opts.check_ros2(_args()) is None
    assert ros2_opts.check_ros2(_args("--ros2")) is None


@pytest.mark.parametrize("argv, flag", [
    (("--ros2-connect", "tcp/127.0.0.1:7447"), "--ros2-connect"),
    (("--ros2-name", "head"), "--ros2-name"),
    (("--ros2-humble",), "--ros2-humble"),
    (("--ros2-attachments", "named"), "--ros2-attachments"),
    (("--ros2-allow-remote",), "--ros2-allow-remote"),
])
def test_a_ros2_flag_needs_ros2(argv, flag):
    problem = ros2_opts.check_ros2(_args(*argv))
    assert problem is not None and problem.startswith(flag) and "--ros2" in problem


@pytest.mark.parametrize("argv, flag", [
    (("--ros2", "--ros2-name", "9head"), "--ros2-name"),
    (("--ros2", "--ros2-name", "a/b"), "--ros2-name"),
    (("--ros2", "--ros2-namespace", "/ro bot"), "--ros2-namespace"),
    (("--ros2", "--ros2-connect", "tcp/192.0.2.7:7447"), "--ros2-connect"),
    (("--ros2", "--ros2-connect", "nonsense"), "--ros2-connect"),
    (("--ros2", "--ros2-config", "/no/such/file.json5"), "--ros2-config"),
])
def test_bad_values_name_their_flag(argv, flag):
    problem = ros2_opts.check_ros2(_args(*argv))
    assert problem is not None and problem.startswith(flag + ":")


def test_a_remote_router_needs_the_allow_flag():
    remote = ("--ros2", "--ros2-connect", "tcp/192.0.2.7:7447")
    assert "--ros2-allow-remote" in ros2_opts.check_ros2(_args(*remote))
    assert ros2_opts.check_ros2(_args(*remote, "--ros2-allow-remote")) is None
    # neck kg serve has one --allow-remote for the graph and ROS alike.
    assert "--allow-remote" in ros2_opts.check_ros2(_args(*remote, allow_remote=False))
    assert ros2_opts.check_ros2(_args(*remote, "--allow-remote", allow_remote=False)) is None


def test_bad_ros_domain_id(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", "300")
    assert ros2_opts.check_ros2(_args("--ros2")).startswith("ROS_DOMAIN_ID:")


def test_a_missing_extra_is_named(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "xxhash" else real(name, *a))
    problem = ros2_opts.check_ros2(_args("--ros2"))
    assert problem is not None and "xxhash" in problem and ".[ros2]" in problem
