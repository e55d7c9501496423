"""The embedding API: the head (and its graph) as one ROS 2 node.

    from neck_ros2.node import Ros2Node
    with Ros2Node("neck", connect=["tcp/127.0.0.1:7447"]) as ros:
        listener = ros.attention_listener(config)       # AttentionSystem(listeners=[...])
        ros.bridge_graph(graph)                         # graph_update, both ways

A :class:`Ros2Node` owns one :class:`neck_ros2.session.Ros2Session` and one node on it;
:meth:`~Ros2Node.publish_head` and :meth:`~Ros2Node.bridge_graph` add the head's topics
and the paper's graph to that node. Closing it closes them and takes the node off the ROS
graph.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from typing import Any

from . import kg_msgs, wire
from .bridge import GraphBridge
from .publisher import HeadPublisher
from .session import Ros2Session

__all__ = ["Ros2Node", "named_geometry"]


def named_geometry(config: Any) -> tuple[Any, dict[str, str]]:
    """The recording's head geometry of a head config with the frames its ``[names]``
    give, and the joints' names (``pan``/``tilt`` -> theirs)."""
    from dataclasses import replace

    from recording.attention_feed import head_geometry

    n = config.names
    geometry = replace(head_geometry(config), robot_frame=n.robot_frame, pan_frame=n.pan_frame,
                       tilt_frame=n.tilt_frame, camera_frame=n.camera_frame,
                       optical_frame=n.optical_frame)
    return geometry, {"pan": n.pan_joint, "tilt": n.tilt_joint}


class Ros2Node:
    """Node ``name`` in ``namespace`` on the ROS 2 graph reached at ``connect`` (default
    the local router, ``tcp/127.0.0.1:7447``). ``domain`` defaults to ``ROS_DOMAIN_ID``;
    a non-loopback endpoint needs ``allow_remote``; ``zenoh_config`` (a JSON5 file or
    ``{path: value}``) comes first, for authentication and access control; ``layout`` is
    the attachment layout (``"current"``, or ``"named"`` for rmw_zenoh before Jazzy 0.2.4
    / Humble 0.1.2); ``type_hashes=False`` puts ``TypeHashNotSupported`` in the keys and
    tokens, as Humble's rmw_zenoh does; ``distro`` the type store the messages are built
    with."""

    def __init__(self, name: str = "neck", namespace: str = "/", *,
                 connect: Iterable[str] | None = None, domain: int | None = None,
                 allow_remote: bool = False, zenoh_config: Any = None,
                 layout: str = wire.CURRENT, type_hashes: bool = True,
                 distro: str | None = None):
        from recording.types import DEFAULT_DISTRO, types

        wire.check_node_name(name)
        wire.check_namespace(namespace)
        self.ty = types(distro or DEFAULT_DISTRO)
        kg_msgs.register(self.ty)
        self.session = Ros2Session(connect=connect, domain=domain, allow_remote=allow_remote,
                                   zenoh_config=zenoh_config, layout=layout,
                                   type_hashes=type_hashes)
        self.node = self.session.node(name, namespace)
        self.head: HeadPublisher | None = None
        self.graph: GraphBridge | None = None
        self.closed = False

    def publish_head(self, geometry: Any, *, stamp_offset_s: float | None = None) -> HeadPublisher:
        """Publish the head's records (see :mod:`neck_ros2.publisher`); its ``put`` is the
        sink a run feeds. ``geometry``: a :class:`recording.records.HeadGeometry`, or a
        head config (its ``[names]`` name the joints and frames); ``stamp_offset_s``: wall
        time minus the run's clock (default: the monotonic clock's offset, right for a
        real run)."""
        if self.head is not None:
            raise RuntimeError("this node already publishes a head")
        joints = None
        if not hasattr(geometry, "robot_frame"):
            geometry, joints = named_geometry(geometry)
        if stamp_offset_s is None:
            stamp_offset_s = time.time() - time.monotonic()
        self.head = HeadPublisher(self.session, self.node, self.ty, geometry,
                                  joint_names=joints, stamp_offset_s=stamp_offset_s)
        return self.head

    def attention_listener(self, config: Any, *, stamp_offset_s: float | None = None) -> Any:
        """A listener for :class:`attention.AttentionSystem` (``listeners=[...]``) that
        publishes what the attention server does, from a head config."""
        from attention.kinematics import HeadModel
        from recording.attention_feed import AttentionFeed

        head = self.publish_head(config, stamp_offset_s=stamp_offset_s)
        return AttentionFeed([head.put], HeadModel.from_config(config).in_fovea)

    def bridge_graph(self, graph: Any, *, graph_id: str | None = None) -> GraphBridge:
        """Share ``graph`` on ``graph_update`` (see :mod:`neck_ros2.bridge`)."""
        if self.graph is not None:
            raise RuntimeError("this node already bridges a graph")
        self.graph = GraphBridge(self.session, self.node, self.ty, graph, graph_id=graph_id)
        return self.graph

    def check_health(self) -> None:
        if self.graph is not None:
            self.graph.check_health()

    @property
    def stats(self) -> dict[str, Any]:
        return {"node": self.node.name, "namespace": self.node.namespace,
                "domain": self.node.domain, "connected": self.session.connected,
                **({"topics": self.head.stats} if self.head else {}),
                **({"graph": self.graph.counts} if self.graph else {})}

    def close(self) -> dict[str, Any]:
        """Publish what is queued, stop, leave the ROS graph; returns :attr:`stats`. A
        second call only returns them."""
        if self.closed:
            return self.stats
        self.closed = True
        if self.head is not None:
            self.head.close()
        if self.graph is not None:
            self.graph.close()
        stats = self.stats
        self.session.close()
        return stats

    def __enter__(self) -> Ros2Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
