"""A scripted ROS 2 participant of ros2_knowledge_graph's protocol, in another process.

    python ros_planner.py PORT NAME

It stands in for a planner node using ros2_knowledge_graph's ``GraphNode`` on a ROS 2
machine: a Zenoh client of the router at ``tcp/127.0.0.1:PORT`` with its own node and
endpoint tokens, that publishes and reads ``GraphUpdate`` on ``graph_update`` with its
own serializer (cyclonedds-idl, not rosbags) and zenoh-ext attachments. It behaves as
``GraphNode.cpp`` does: REQSYNC every 100 ms for a second or until a SYNC addressed to it,
which then replaces its graph; it answers REQSYNCs with SYNC; it applies others' updates.

Commands, one JSON object a line on stdin (a line of JSON back for each):
``{"cmd": "reqsync"}``, ``{"cmd": "node", "id", "class"}``, ``{"cmd": "edge", "source",
"target", "text" | "tf": [x, y, z, qx, qy, qz, qw], "remove": bool}``, ``{"cmd":
"remove_node", "id"}``, ``{"cmd": "raw", "hex", "attach": bool}`` (any bytes),
``{"cmd": "content", "source", "target", "type"}`` (an edge of another content type),
``{"cmd": "big", "n", "target"}`` (a SYNC of n nodes), ``{"cmd": "graph"}`` (its graph).
Every update it receives is reported as ``{"got": {...}}``.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import zenoh
import zenoh.ext as ze

sys.path.insert(0, str(Path(__file__).parent))
import idl  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from neck_ros2 import kg_msgs, wire  # noqa: E402

GU = kg_msgs.GRAPH_UPDATE
P = kg_msgs.PACKAGE


class Planner:
    def __init__(self, port: int, name: str):
        ty = SimpleNamespace(store=get_typestore(Stores.ROS2_JAZZY))
        kg_msgs.register(ty)
        self.store = ty.store
        self.hash = self.store.hash_rihs01(GU)
        self.graph_id = f"{name}{time.time_ns()}"
        self.nodes: dict[str, str] = {}
        self.edges: list[tuple] = []     # (source, target, type, text, tf)
        self.synced = threading.Event()
        self.lock = threading.Lock()
        conf = zenoh.Config()
        for key, value in (("mode", "client"), ("connect/endpoints", [f"tcp/127.0.0.1:{port}"]),
                           ("scouting/multicast/enabled", False),
                           ("transport/shared_memory/enabled", False)):
            conf.insert_json5(key, json.dumps(value))
        self.session = zenoh.open(conf)
        zid = str(self.session.zid())
        node = wire.NodeId(0, zid, 0, name)
        pub_ep = wire.Endpoint(node, 1, wire.PUBLISHER, "/graph_update", GU, self.hash,
                               wire.QoS(depth=1000))
        sub_ep = wire.Endpoint(node, 2, wire.SUBSCRIPTION, "/graph_update", GU, self.hash,
                               wire.QoS(depth=100))
        self.gid = wire.gid(wire.endpoint_token(pub_ep))
        self.seq = 0
        self.keep: list[Any] = [self.session.liveliness().declare_token(t) for t in
                     (wire.node_token(node), wire.endpoint_token(pub_ep),
                      wire.endpoint_token(sub_ep))]
        self.pub = self.session.declare_publisher(pub_ep.key)
        self.keep.append(self.session.declare_subscriber(pub_ep.key, self.on_sample))

    # -- the wire ------------------------------------------------------------------------

    def send(self, msg, attach: bool = True) -> None:
        self.put(msg.serialize(), attach)

    def put(self, payload: bytes, attach: bool = True) -> None:
        self.seq += 1
        att = ze.z_serialize((ze.Int64(self.seq), ze.Int64(time.time_ns()), self.gid))
        self.pub.put(payload, attachment=att if attach else None)

    def update(self, op: int, element: int, **fields):
        sec, ns = divmod(time.time_ns(), 1_000_000_000)
        return idl.make(self.store, GU, node_id=self.graph_id, operation_type=op,
                        element_type=element,
                        stamp=idl.make(self.store, "builtin_interfaces/msg/Time", sec=sec,
                                       nanosec=ns), **fields)

    def graph_msg(self):
        nodes = [idl.make(self.store, f"{P}/msg/Node", node_name=n, node_class=c)
                 for n, c in self.nodes.items()]
        return idl.make(self.store, f"{P}/msg/Graph", nodes=nodes,
                        edges=[self.edge_msg(*e) for e in self.edges])

    def edge_msg(self, source, target, ctype, text="", tf=None):
        content = {"type": ctype, "string_value": text}
        if tf is not None:
            tr = idl.make(self.store, "geometry_msgs/msg/Transform",
                          translation=idl.make(self.store, "geometry_msgs/msg/Vector3",
                                               x=tf[0], y=tf[1], z=tf[2]),
                          rotation=idl.make(self.store, "geometry_msgs/msg/Quaternion",
                                            x=tf[3], y=tf[4], z=tf[5], w=tf[6]))
            content["tf_value"] = idl.make(
                self.store, "geometry_msgs/msg/TransformStamped", child_frame_id=target,
                header=idl.make(self.store, "std_msgs/msg/Header", frame_id=source),
                transform=tr)
        return idl.make(self.store, f"{P}/msg/Edge", source_node_id=source,
                        target_node_id=target,
                        content=idl.make(self.store, f"{P}/msg/Content", **content))

    # -- GraphNode's behaviour -------------------------------------------------------------

    def on_sample(self, sample) -> None:
        if sample.attachment is None:
            return
        msg = idl.idl_class(self.store, GU).deserialize(sample.payload.to_bytes())
        if msg.node_id == self.graph_id:
            return
        with self.lock:
            self.apply(msg)
        say(got={"op": msg.operation_type, "element": msg.element_type,
                 "author": msg.node_id, "target": msg.target_node,
                 "node": [msg.node.node_name, msg.node.node_class],
                 "removed_node": msg.removed_node,
                 "edge": [msg.edge.source_node_id, msg.edge.target_node_id,
                          msg.edge.content.type, msg.edge.content.string_value],
                 "graph": [len(msg.graph.nodes), len(msg.graph.edges)]})

    def apply(self, msg) -> None:
        K = kg_msgs
        if msg.element_type == K.GRAPH:
            if msg.operation_type == K.SYNC and msg.target_node == self.graph_id:
                self.nodes = {n.node_name: n.node_class for n in msg.graph.nodes}
                self.edges = [self.edge_tuple(e) for e in msg.graph.edges]
                self.synced.set()
            elif msg.operation_type == K.REQSYNC:
                self.send(self.update(K.SYNC, K.GRAPH, target_node=msg.node_id,
                                      graph=self.graph_msg()))
        elif msg.element_type == K.NODE:
            if msg.operation_type == K.UPDATE:
                self.nodes[msg.node.node_name] = msg.node.node_class
            elif msg.operation_type == K.REMOVE:
                self.nodes.pop(msg.removed_node, None)
                self.edges = [e for e in self.edges if e[0] != msg.removed_node]
        elif msg.element_type == K.EDGE:
            e = self.edge_tuple(msg.edge)
            same = [x for x in self.edges if x[:3] == e[:3]
                    and (e[2] != K.STRING or x[3] == e[3])]
            if msg.operation_type == K.UPDATE and e[0] in self.nodes and e[1] in self.nodes:
                self.edges = [x for x in self.edges if x not in same] + [e]
            elif msg.operation_type == K.REMOVE:
                self.edges = [x for x in self.edges if x not in same]

    @staticmethod
    def edge_tuple(e):
        t = e.content.tf_value.transform
        tf = [t.translation.x, t.translation.y, t.translation.z, t.rotation.x, t.rotation.y,
              t.rotation.z, t.rotation.w]
        return (e.source_node_id, e.target_node_id, e.content.type, e.content.string_value,
                tf if e.content.type in (kg_msgs.TF, kg_msgs.STATICTF) else None)

    def reqsync(self) -> bool:
        start = time.monotonic()
        while not self.synced.is_set() and time.monotonic() - start <= 1.0:
            with self.lock:
                self.send(self.update(kg_msgs.REQSYNC, kg_msgs.GRAPH, graph=self.graph_msg()))
            self.synced.wait(0.1)
        return self.synced.is_set()

    def command(self, c: dict) -> dict:
        K = kg_msgs
        with self.lock:
            if c["cmd"] == "node":
                self.nodes[c["id"]] = c["class"]
                self.send(self.update(K.UPDATE, K.NODE, node=idl.make(
                    self.store, f"{P}/msg/Node", node_name=c["id"], node_class=c["class"])))
            elif c["cmd"] == "remove_node":
                self.nodes.pop(c["id"], None)
                self.edges = [e for e in self.edges if e[0] != c["id"]]
                self.send(self.update(K.REMOVE, K.NODE, removed_node=c["id"]))
            elif c["cmd"] in ("edge", "content"):
                ctype = (c["type"] if c["cmd"] == "content" else
                         K.STRING if "text" in c else K.TF)
                e = (c["source"], c["target"], ctype, c.get("text", ""), c.get("tf"))
                msg = self.update(K.REMOVE if c.get("remove") else K.UPDATE, K.EDGE,
                                  edge=self.edge_msg(*e))
                self.edges = [x for x in self.edges if x[:4] != e[:4]]
                if not c.get("remove"):
                    self.edges.append(e)
                self.send(msg)
            elif c["cmd"] == "raw":
                self.put(bytes.fromhex(c["hex"]), c.get("attach", True))
            elif c["cmd"] == "big":
                nodes = [idl.make(self.store, f"{P}/msg/Node", node_name=f"n{i}",
                                  node_class="object") for i in range(c["n"])]
                self.send(self.update(K.SYNC, K.GRAPH, target_node=c["target"], graph=idl.make(
                    self.store, f"{P}/msg/Graph", nodes=nodes)))
        if c["cmd"] == "reqsync":
            return {"synced": self.reqsync(), "id": self.graph_id}
        with self.lock:
            return {"graph": {"nodes": self.nodes,
                              "edges": [list(e[:4]) + [e[4]] for e in self.edges]},
                    "id": self.graph_id}


_lock = threading.Lock()


def say(**fields) -> None:
    with _lock:
        sys.stdout.write(json.dumps(fields) + "\n")
        sys.stdout.flush()


def main() -> None:
    planner = Planner(int(sys.argv[1]), sys.argv[2])
    say(ready=True, id=planner.graph_id)
    for line in sys.stdin:
        say(reply=planner.command(json.loads(line)))
    for k in planner.keep:
        k.undeclare()
    planner.session.close()


if __name__ == "__main__":
    main()
