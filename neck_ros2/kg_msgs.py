"""The paper's graph messages (ros2_knowledge_graph_msgs) in rosbags' type store.

The ``.msg`` files in ``neck_ros2/msg`` hold the fields of fmrico/ros2_knowledge_graph's
messages line for line, so the type hash a ROS 2 build of that package computes is the one
our store computes (docs/design.md, "ROS 2"). :func:`register` adds them to the
:class:`recording.types.Types` every ROS 2 message of ours is built with; the constants
below are the messages' own (a test checks them against the store).
"""

from __future__ import annotations

from importlib import resources
from typing import Any

__all__ = ["PACKAGE", "NAMES", "GRAPH_UPDATE", "register", "msg_text",
           "BOOL", "STRING", "TF", "STATICTF", "ERROR", "CONTENT_NAMES",
           "UPDATE", "REMOVE", "SYNC", "REQSYNC", "NODE", "EDGE", "GRAPH"]

PACKAGE = "ros2_knowledge_graph_msgs"
NAMES = ("Content", "Property", "Node", "Edge", "Graph", "GraphUpdate")
GRAPH_UPDATE = f"{PACKAGE}/msg/GraphUpdate"

# Content.type
CONTENT_NAMES = ("BOOL", "INT", "FLOAT", "DOUBLE", "STRING", "VBOOL", "VINT", "VFLOAT",
                 "VDOUBLE", "VSTRING", "POSE", "TF", "STATICTF", "VPOSE", "VTF", "ERROR")
BOOL, STRING, TF, STATICTF, ERROR = 0, 4, 11, 12, 15
# GraphUpdate.operation_type and element_type
UPDATE, REMOVE, SYNC, REQSYNC = 0, 1, 2, 3
NODE, EDGE, GRAPH = 0, 1, 2


def msg_text(name: str) -> str:
    """The ``.msg`` text of ``name`` (one of :data:`NAMES`)."""
    return (resources.files(__package__) / "msg" / f"{name}.msg").read_text("utf-8")


def register(ty: Any) -> None:
    """Add the six types to ``ty``'s store (a :class:`recording.types.Types`); a store
    that has them already is left as it is."""
    if GRAPH_UPDATE in ty.store.fielddefs:
        return
    from rosbags.typesys import get_types_from_msg

    found: dict[str, Any] = {}
    for name in NAMES:
        found.update(get_types_from_msg(msg_text(name), f"{PACKAGE}/msg/{name}"))
    ty.store.register(found)
