"""The head on a ROS 2 graph, seen from other processes: a Zenoh router on loopback stands
in for the ROS machine's; a plain Zenoh observer reads the topics as rmw_zenoh would; a
scripted ros2_knowledge_graph participant (``ros_planner.py``, its own serializer) moves
the emulated head with ``want_see`` edges and sends it bad input.
"""

from __future__ import annotations

import json
import math
import time

import pytest

import kg
from neck_ros2 import kg_msgs as km
from neck_ros2 import wire

pytest.importorskip("recording.types")
idl = pytest.importorskip("idl")
from attention import AttentionSystem  # noqa: E402
from neck_driver.neck import Neck  # noqa: E402
from neck_ros2.node import Ros2Node  # noqa: E402


def _head_graph() -> kg.Graph:
    g = kg.Graph()
    with g.transaction():
        g.add_node("robot", "robot")
        g.add_node("left", "object")
        g.add_node("right", "object")
        g.set_transform("robot", "left", xyz=(1.0, 0.8, 1.0))
        g.set_transform("robot", "right", xyz=(1.0, -0.8, 1.0))
    return g


def _wait(predicate, timeout=15.0, what="condition"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"{what} not met within {timeout} s"
        time.sleep(0.02)


def _sample(observer, topic_key_part, timeout=15.0):
    return observer.next(lambda m: topic_key_part in m.get("key", ""), timeout)


def test_an_observer_reads_the_head_as_rmw_zenoh_writes_it(side, ros_router, tmp_path):
    observer = side("ros_side.py", "observe", ros_router)
    graph = _head_graph()
    graph.add_edge("robot", "left", "want_see")
    with Neck.connect("fake://ros-observer") as neck, \
            Ros2Node("neck", "/robot", connect=[f"tcp/127.0.0.1:{ros_router}"]) as ros:
        listener = ros.attention_listener(neck.config)
        store = ros.ty.store
        with AttentionSystem(graph, neck, dwell=0.2, rest=None, listeners=[listener]):
            tokens = {}
            for topic in ("%robot%joint_states", "%tf", "%tf_static",
                          "%robot%attention%markers", "%robot%attention%events"):
                line = observer.next(lambda m, t=topic: f"/{t}/" in m.get("token", ""))
                tokens[topic.rsplit("%", 1)[1]] = wire.parse_token(line["token"])
            node = observer.next(lambda m: "/NN/" in m.get("token", ""))
            assert wire.parse_token(node["token"]) == ros.node
            assert tokens["tf_static"].qos == wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1)
            assert tokens["joint_states"].qos == wire.QoS(depth=10)
            assert tokens["tf"].qos == wire.QoS(depth=100)
            decoded = {}
            for topic, typename in (("robot/joint_states/", "sensor_msgs/msg/JointState"),
                                    ("tf/", "tf2_msgs/msg/TFMessage"),
                                    ("robot/attention/markers/",
                                     "visualization_msgs/msg/MarkerArray"),
                                    ("robot/attention/events/", "neck_msgs/msg/AttentionEvent")):
                s = _sample(observer, f"0/{topic}")
                assert s["key"].endswith("/" + ros.ty.type_hash(typename))
                payload = bytes.fromhex(s["payload"])
                decoded[topic] = idl.idl_class(store, typename).deserialize(payload)
                att, layout = wire.decode_attachment(bytes.fromhex(s["attachment"]))
                ep = next(t for t in tokens.values() if t.key == s["key"])
                assert layout == wire.CURRENT and att.gid == wire.gid(wire.endpoint_token(ep))
                assert abs(att.timestamp_ns - time.time_ns()) < 60e9 and att.sequence >= 1
        js = decoded["robot/joint_states/"]
        assert list(js.name) == ["pan", "tilt"] and all(math.isfinite(v) for v in js.position)
        assert {t.child_frame_id for t in decoded["tf/"].transforms} == {"head_pan", "head_tilt"}
        assert decoded["robot/attention/markers/"].markers
    # Closing the node took it off the graph.
    assert observer.next(lambda m: m.get("token") == node["token"] and not m["alive"])


def test_ignored_want_see_targets_are_events_on_the_topic(side, ros_router):
    from attention.ignored import NO_TRANSFORM, UNKNOWN_TYPE

    observer = side("ros_side.py", "observe", ros_router)
    graph = _head_graph()
    graph.add_edge("robot", "left", "want_see")
    with Neck.connect("fake://ros-ignored") as neck, \
            Ros2Node("neck", "/robot", connect=[f"tcp/127.0.0.1:{ros_router}"]) as ros:
        Event = idl.idl_class(ros.ty.store, "neck_msgs/msg/AttentionEvent")
        IGNORED = ros.ty.cls("neck_msgs/msg/AttentionEvent").IGNORED
        with AttentionSystem(graph, neck, dwell=0.2, rest=None,
                             listeners=[ros.attention_listener(neck.config)]) as system:
            observer.next(lambda m: "/%robot%attention%events/" in m.get("token", ""))
            # Asked for while the head runs: a door (no client) and a table with no frame.
            with graph.transaction():
                graph.add_node("door1", "door")
                graph.set_transform("robot", "door1", xyz=(2.0, 0.0, 0.0))
                graph.add_node("lost", "table")
                graph.add_edge("robot", "door1", "want_see")
                graph.add_edge("robot", "lost", "want_see")

            def ignored(node):
                def match(m):
                    if "0/robot/attention/events/" not in m.get("key", ""):
                        return False
                    e = Event.deserialize(bytes.fromhex(m["payload"]))
                    return e.kind == IGNORED and list(e.ids) == [node]
                return Event.deserialize(bytes.fromhex(observer.next(match, 15)["payload"]))

            door, lost = ignored("door1"), ignored("lost")
            assert door.detail.startswith(UNKNOWN_TYPE) and json.loads(door.info) == {
                "type": "door"}
            assert lost.detail.startswith(NO_TRANSFORM) and json.loads(lost.info) == {
                "type": "table"}
        by = {e["node"]: e for e in system.summary()["ignored"]}
        assert by["door1"]["reason"] == door.detail and by["lost"]["reason"] == lost.detail


def test_a_late_subscriber_gets_tf_static_from_the_advanced_publishers_cache(side, ros_router):
    from recording import records as r

    with Ros2Node("neck", connect=[f"tcp/127.0.0.1:{ros_router}"]) as ros:
        ros.session.wait_open(10)
        head = ros.publish_head(r.HeadGeometry(camera_offset=(0.05, 0.0, 0.05)),
                                stamp_offset_s=0.0)
        head.put(r.JointSample(0.0, ("pan", "tilt"), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))
        _wait(lambda: head.stats["sent"].get("/tf_static") == 1, what="tf_static sent")
        late = side("ros_side.py", "observe_history", ros_router)
        s = late.next(lambda m: "/tf_static/" in m.get("key", ""), 15)
        msg = idl.idl_class(ros.ty.store, "tf2_msgs/msg/TFMessage").deserialize(
            bytes.fromhex(s["payload"]))
        assert [t.child_frame_id for t in msg.transforms] == ["camera", "camera_optical"]


def _planner(side, port):
    planner = side("ros_planner.py", port, "planner")
    return planner


def test_a_ros_planners_want_see_edges_move_the_head(side, ros_router):
    observer = side("ros_side.py", "observe", ros_router)
    planner = _planner(side, ros_router)
    graph = _head_graph()
    with Neck.connect("fake://ros-planner") as neck, \
            Ros2Node("neck", connect=[f"tcp/127.0.0.1:{ros_router}"]) as ros, \
            AttentionSystem(graph, neck, dwell=0.2, rest=None) as system:
        bridge = ros.bridge_graph(graph)
        ros.session.wait_open(10)
        sub = observer.next(lambda m: m.get("token") == wire.endpoint_token(bridge.endpoint))
        assert wire.parse_token(sub["token"]).qos == wire.QoS(depth=100)
        planner.send(cmd="reqsync")
        reply = planner.reply()
        assert reply["synced"] is True
        planner.send(cmd="graph")
        theirs = planner.reply()["graph"]
        assert theirs["nodes"] == {"robot": "robot", "left": "object", "right": "object"}
        assert sorted(e[:3] for e in theirs["edges"]) == [["robot", "left", km.TF],
                                                         ["robot", "right", km.TF]]
        start = system.status()
        assert start.points == 0

        planner.send(cmd="edge", source="robot", target="left", text="want_see")
        _wait(lambda: (system.status().head or (0, 0))[0] > 0.5, what="head turned left")
        assert list(system.status().target) == ["object.left.0"]
        planner.send(cmd="edge", source="robot", target="left", text="want_see", remove=True)
        planner.send(cmd="edge", source="robot", target="right", text="want_see")
        _wait(lambda: (system.status().head or (0, 0))[0] < -0.5, what="head turned right")
        planner.send(cmd="edge", source="robot", target="right", text="want_see", remove=True)
        _wait(lambda: system.status().points == 0, what="no point attended")

        # Ours appear in theirs, and the observer sees the update with its attachment.
        graph.add_node("cup", "object")
        got = planner.next(lambda m: m.get("got", {}).get("node") == ["cup", "object"])
        assert got["got"]["author"] == bridge.graph_id
        s = observer.next(lambda m: "/graph_update/" in m.get("key", "")
                          and bridge.graph_id.encode().hex() in m["payload"])
        msg = idl.idl_class(ros.ty.store, km.GRAPH_UPDATE).deserialize(
            bytes.fromhex(s["payload"]))
        assert msg.node_id == bridge.graph_id
        wire.decode_attachment(bytes.fromhex(s["attachment"]))
        assert bridge.counts["rejected"] == 0 and bridge.error is None


def test_bad_input_from_the_ros_side_is_dropped_and_moves_nothing(side, ros_router, caplog):
    planner = _planner(side, ros_router)
    graph = _head_graph()
    with Neck.connect("fake://ros-bad") as neck, \
            Ros2Node("neck", connect=[f"tcp/127.0.0.1:{ros_router}"]) as ros, \
            AttentionSystem(graph, neck, dwell=0.2, rest=None) as system:
        bridge = ros.bridge_graph(graph)
        planner.send(cmd="reqsync")
        assert planner.reply()["synced"] is True
        # Both start-ups over (every SYNC answer in): what follows is only the bad input.
        _wait(lambda: not bridge.protocol.requesting, what="our REQSYNCs over")
        time.sleep(0.5)
        before = graph.to_dict()
        counted = bridge.counts["rejected"] + bridge.counts["dropped"]
        for cmd in (
            {"cmd": "raw", "hex": "00010000ffffffff"},                 # a string past the end
            {"cmd": "raw", "hex": "00010000" + "41" * 64},              # garbage
            {"cmd": "raw", "hex": "deadbeef00000000"},                   # not CDR
            {"cmd": "raw", "hex": "", "attach": True},                   # empty
            {"cmd": "raw", "hex": "0001000000000000", "attach": False},  # no attachment
            {"cmd": "content", "source": "robot", "target": "left", "type": 1},
            {"cmd": "content", "source": "robot", "target": "left", "type": 99},
            {"cmd": "edge", "source": "robot", "target": "left",
             "tf": [float("nan"), 0, 0, 0, 0, 0, 1]},
            {"cmd": "edge", "source": "robot", "target": "ghost", "text": "want_see"},
            {"cmd": "node", "id": "left", "class": "person"},
            {"cmd": "big", "n": 20_001, "target": bridge.graph_id},
        ):
            planner.send(**cmd)
            planner.reply()
        _wait(lambda: bridge.counts["rejected"] + bridge.counts["dropped"] >= counted + 11,
              what="every bad sample counted")
        assert (bridge.counts["rejected"], bridge.counts["dropped"]) == (5, 6)
        assert graph.to_dict() == before
        assert system.status().points == 0 and abs((system.status().head or (0, 0))[0]) < 0.05
        # Still alive: a good update after all that is applied.
        planner.send(cmd="edge", source="robot", target="left", text="want_see")
        _wait(lambda: graph.has_edge("robot", "left", "want_see"), what="good update applied")
        assert bridge.error is None and system.error is None
