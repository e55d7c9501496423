"""Values and pose math: Node, Edge, Pose, rotations checked against hand-computed cases."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

import kg
from kg.frames import invert, matrix_to_quat, matrix_to_rpy, quat_to_matrix, rpy_to_matrix
from kg.model import Pose

angles = st.floats(-math.pi, math.pi, allow_nan=False)
coords = st.floats(-100, 100, allow_nan=False)


def test_node_and_edge_are_frozen_and_hashable():
    node = kg.Node("robot", "robot")
    with pytest.raises(AttributeError):
        node.id = "other"
    edge = kg.Edge("robot", "table_1", kg.TEXT, "want_see")
    with pytest.raises(AttributeError):
        edge.content = "x"
    assert {node: 1}[kg.Node("robot", "robot")] == 1
    assert edge == kg.Edge("robot", "table_1", "text", "want_see")
    pose_edge = kg.Edge("a", "b", kg.TRANSFORM, Pose((1, 2, 3)))
    assert hash(pose_edge) == hash(kg.Edge("a", "b", kg.TRANSFORM, Pose((1.0, 2.0, 3.0))))


@pytest.mark.parametrize("node_id, node_type, where", [("", "t", "id"), ("a", "", "type"), (3, "t", "id"),
                                                       ("a", None, "type")])
def test_node_rejects_empty_or_non_string(node_id, node_type, where):
    with pytest.raises(kg.InvalidValue) as info:
        kg.Node(node_id, node_type)
    assert info.value.where == where


def test_edge_validates_kind_and_content():
    with pytest.raises(kg.InvalidValue) as info:
        kg.Edge("a", "b", "geometric", "x")
    assert info.value.where == "kind"
    with pytest.raises(kg.InvalidValue):
        kg.Edge("a", "b", kg.TRANSFORM, "not a pose")
    with pytest.raises(kg.InvalidValue):
        kg.Edge("a", "b", kg.TEXT, "")
    with pytest.raises(kg.InvalidValue):
        _ = kg.Edge("a", "b", kg.TEXT, "x").pose


def test_edge_to_dict_layout():
    assert kg.Edge("r", "t", kg.TEXT, "want_see").to_dict() == {"source": "r", "target": "t", "content": "want_see"}
    quat_edge = kg.Edge("r", "t", kg.TRANSFORM, Pose((1, 0, 0), quat=(0, 0, 0, 2)))
    assert quat_edge.to_dict() == {"source": "r", "target": "t", "xyz": [1.0, 0.0, 0.0], "quat": [0.0, 0.0, 0.0, 2.0]}


def test_pose_keeps_what_it_was_given():
    rpy_pose = Pose((1, 2, 3), rpy=(0.1, 0.2, 0.3))
    assert rpy_pose.rpy == (0.1, 0.2, 0.3) and rpy_pose.quat is None
    assert all(isinstance(v, float) for v in rpy_pose.xyz)
    # A non-unit quaternion is stored as given (a saved file reads back the same)
    # and normalised only for the rotation.
    quat_pose = Pose((0, 0, 0), quat=(0, 0, 0, 2))
    assert quat_pose.quat == (0.0, 0.0, 0.0, 2.0) and quat_pose.rpy is None
    assert quat_pose.as_quat() == (0.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose(quat_pose.matrix(), np.identity(4))
    assert Pose().rpy == (0.0, 0.0, 0.0) and Pose().xyz == (0.0, 0.0, 0.0)


def test_pose_matrix_is_a_fresh_copy():
    pose = Pose((1, 0, 0))
    m = pose.matrix()
    m[0, 3] = 99.0
    assert pose.matrix()[0, 3] == 1.0


@pytest.mark.parametrize(
    "kwargs, where",
    [
        ({"xyz": (1, 2)}, "xyz"),
        ({"xyz": (1, 2, 3, 4)}, "xyz"),
        ({"xyz": (1, 2, float("nan"))}, "xyz"),
        ({"xyz": (1, 2, float("inf"))}, "xyz"),
        ({"xyz": (1, True, 3)}, "xyz"),
        ({"xyz": "abc"}, "xyz"),
        ({"xyz": 5}, "xyz"),
        ({"xyz": (0, 0, 0), "rpy": (0, 0)}, "rpy"),
        ({"xyz": (0, 0, 0), "rpy": (0, 0, "1")}, "rpy"),
        ({"xyz": (0, 0, 0), "quat": (0, 0, 1)}, "quat"),
        ({"xyz": (0, 0, 0), "quat": (0, 0, 0, 0)}, "quat"),
        ({"xyz": (0, 0, 0), "quat": (0, 0, 0, 1), "rpy": (0, 0, 0)}, "quat"),
    ],
)
def test_pose_validation_names_the_field(kwargs, where):
    with pytest.raises(kg.PoseError) as info:
        Pose(**kwargs)
    assert info.value.where == where
    assert isinstance(info.value, ValueError)


def test_pose_accepts_numpy_values():
    pose = Pose(np.array([1, 2, 3], dtype=np.int64), rpy=np.array([0.0, 0.0, 0.5]))
    assert pose.xyz == (1.0, 2.0, 3.0) and pose.rpy == (0.0, 0.0, 0.5)


# -- rotations against hand-computed matrices ---------------------------------------


def test_yaw_quarter_turn_maps_x_to_y():
    r = rpy_to_matrix(0, 0, math.pi / 2)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(r @ [0, 1, 0], [-1, 0, 0], atol=1e-15)


def test_pitch_quarter_turn_maps_x_to_minus_z():
    r = rpy_to_matrix(0, math.pi / 2, 0)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 0, -1], atol=1e-15)


def test_roll_quarter_turn_maps_y_to_z():
    r = rpy_to_matrix(math.pi / 2, 0, 0)
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, 1], atol=1e-15)


def test_rpy_is_fixed_axes_x_then_y_then_z():
    # ROS setRPY: R = Rz(yaw) Ry(pitch) Rx(roll). Roll 90 then yaw 90 (fixed axes):
    # y -> z by roll, z stays z under yaw.  x -> x by roll, -> y by yaw.
    r = rpy_to_matrix(math.pi / 2, 0, math.pi / 2)
    np.testing.assert_allclose(r @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(r @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    c, s = math.cos, math.sin
    roll, pitch, yaw = 0.3, -0.7, 1.1
    rx = np.array([[1, 0, 0], [0, c(roll), -s(roll)], [0, s(roll), c(roll)]])
    ry = np.array([[c(pitch), 0, s(pitch)], [0, 1, 0], [-s(pitch), 0, c(pitch)]])
    rz = np.array([[c(yaw), -s(yaw), 0], [s(yaw), c(yaw), 0], [0, 0, 1]])
    np.testing.assert_allclose(rpy_to_matrix(roll, pitch, yaw), rz @ ry @ rx, atol=1e-15)


def test_quaternion_hand_cases():
    h = math.sqrt(0.5)
    np.testing.assert_allclose(quat_to_matrix(0, 0, h, h), rpy_to_matrix(0, 0, math.pi / 2), atol=1e-15)
    np.testing.assert_allclose(quat_to_matrix(h, 0, 0, h), rpy_to_matrix(math.pi / 2, 0, 0), atol=1e-15)
    np.testing.assert_allclose(quat_to_matrix(0, 0, 1, 0), rpy_to_matrix(0, 0, math.pi), atol=1e-15)
    with pytest.raises(ValueError):
        quat_to_matrix(0, 0, 0, 0)


def test_pose_matrix_places_translation():
    m = Pose((1, 2, 3), rpy=(0, 0, math.pi / 2)).matrix()
    # A point at x=1 in the child frame is at (1, 2+1, 3) in the parent.
    np.testing.assert_allclose(m @ [1, 0, 0, 1], [1, 3, 3, 1], atol=1e-15)


@settings(max_examples=60, deadline=None)
@given(angles, st.floats(-1.5, 1.5), angles)
def test_rpy_and_quaternion_agree(roll, pitch, yaw):
    r = rpy_to_matrix(roll, pitch, yaw)
    q = matrix_to_quat(r)
    assert q[3] >= 0 and math.isclose(sum(v * v for v in q), 1.0, rel_tol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(*q), r, atol=1e-12)
    np.testing.assert_allclose(rpy_to_matrix(*matrix_to_rpy(r)), r, atol=1e-12)
    rpy_pose = Pose((0, 0, 0), rpy=(roll, pitch, yaw))
    quat_pose = Pose((0, 0, 0), quat=rpy_pose.as_quat())
    np.testing.assert_allclose(quat_pose.matrix(), rpy_pose.matrix(), atol=1e-12)
    np.testing.assert_allclose(rpy_to_matrix(*quat_pose.as_rpy()), r, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(st.tuples(coords, coords, coords), st.lists(st.floats(-1, 1), min_size=4, max_size=4))
@example((0.0, 0.0, 0.0), [1.0, 1e-9, 1.0, 0.0])  # next to gimbal lock
def test_from_matrix_and_invert(xyz, quat):
    if sum(v * v for v in quat) < 1e-6:
        quat = [0, 0, 0, 1]
    m = Pose(xyz, quat=quat).matrix()
    for form in ("rpy", "quat"):
        np.testing.assert_allclose(Pose.from_matrix(m, form=form).matrix(), m, atol=1e-9)
    np.testing.assert_allclose(invert(m) @ m, np.identity(4), atol=1e-9)


def test_gimbal_lock_round_trip():
    for pitch in (math.pi / 2, -math.pi / 2):
        r = rpy_to_matrix(0.4, pitch, 0.3)
        np.testing.assert_allclose(rpy_to_matrix(*matrix_to_rpy(r)), r, atol=1e-12)


def test_from_matrix_rejects_bad_input():
    with pytest.raises(kg.PoseError):
        Pose.from_matrix(np.identity(3))
    with pytest.raises(kg.InvalidValue):
        Pose.from_matrix(np.identity(4), form="euler")
