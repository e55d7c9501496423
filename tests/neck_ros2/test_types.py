"""Type hashes: rosbags' store gives the published RIHS01 values, and the paper's graph
messages registered from ``neck_ros2/msg`` hash as a ROS build of the same fields would."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

from neck_ros2 import kg_msgs

rosbags = pytest.importorskip("rosbags.typesys")

# As `ros2 topic info -v` and rosidl's generated type descriptions report them (the same
# from Iron on: these types did not change).
PUBLISHED = {
    "sensor_msgs/msg/JointState":
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    "tf2_msgs/msg/TFMessage":
        "RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087",
    "visualization_msgs/msg/MarkerArray":
        "RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf",
    # Default values (w = 1) are not part of the hash: this checks the store drops them.
    "geometry_msgs/msg/Quaternion":
        "RIHS01_8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
    "builtin_interfaces/msg/Time":
        "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
}
GRAPH_UPDATE = "RIHS01_a39607203ccbdfc1b2ccf024e51f9397b42ffc2a3299533faf6c2bd1c3421ea3"
DISTROS = ("ROS2_HUMBLE", "ROS2_IRON", "ROS2_JAZZY", "ROS2_KILTED")


def _store(name: str):
    return SimpleNamespace(store=rosbags.get_typestore(rosbags.Stores[name]))


@pytest.mark.parametrize("distro", DISTROS)
def test_published_hashes(distro):
    ty = _store(distro)
    for typename, digest in PUBLISHED.items():
        assert ty.store.hash_rihs01(typename) == digest, typename


@pytest.mark.parametrize("distro", DISTROS)
def test_graph_update_hash(distro):
    ty = _store(distro)
    kg_msgs.register(ty)
    kg_msgs.register(ty)   # a second time is a no-op
    assert ty.store.hash_rihs01(kg_msgs.GRAPH_UPDATE) == GRAPH_UPDATE


def test_constants_are_the_messages():
    ty = _store("ROS2_JAZZY")
    kg_msgs.register(ty)
    update = ty.store.types[kg_msgs.GRAPH_UPDATE]
    for name in ("UPDATE", "REMOVE", "SYNC", "REQSYNC", "NODE", "EDGE", "GRAPH"):
        assert getattr(update, name) == getattr(kg_msgs, name)
    content = ty.store.types[f"{kg_msgs.PACKAGE}/msg/Content"]
    for value, name in enumerate(kg_msgs.CONTENT_NAMES):
        assert getattr(content, name) == value
    for name in ("BOOL", "STRING", "TF", "STATICTF", "ERROR"):
        assert getattr(content, name) == getattr(kg_msgs, name)


def test_field_lines_are_ros2_knowledge_graphs():
    """The fields of fmrico/ros2_knowledge_graph's GraphUpdate.msg (master, 93b3d31), in
    order: the hash depends on names, types and order."""
    ty = _store("ROS2_JAZZY")
    kg_msgs.register(ty)
    fields = [name for name, _ in ty.store.fielddefs[kg_msgs.GRAPH_UPDATE][1]]
    assert fields == ["stamp", "node_id", "target_node", "operation_type", "element_type",
                      "removed_node", "node", "edge", "graph"]
    fields = [name for name, _ in ty.store.fielddefs[f"{kg_msgs.PACKAGE}/msg/Content"][1]]
    assert fields == ["type", "bool_value", "int_value", "float_value", "double_value",
                      "string_value", "pose_value", "tf_value", "bool_vector", "int_vector",
                      "float_vector", "double_vector", "string_vector", "pose_vector",
                      "tf_vector"]
