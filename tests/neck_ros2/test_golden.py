"""Golden bytes: every message the bridge publishes, serialized by a second, independent
serializer (cyclonedds-idl), is byte for byte what we put on the wire, and decodes back.

The messages are the ones a run publishes: the recording's encoder fed one record of each
kind (joint samples, points, every attention event, goals, the scene, transforms, health,
the run's description), and every ``GraphUpdate`` the graph protocol sends.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import kg
from neck_ros2 import graph_sync
from neck_ros2 import kg_msgs as km

recording_types = pytest.importorskip("recording.types")
idl = pytest.importorskip("idl")
from recording import records as r  # noqa: E402
from recording.topics import TOPICS, Encoder  # noqa: E402


@pytest.fixture(scope="module")
def ty():
    t = recording_types.types()
    km.register(t)
    return t


GEOMETRY = r.HeadGeometry(pan_axis=(0.18, 0.0, 1.1), tilt_offset=(0.0, 0.0, 0.05),
                          camera_offset=(0.05, 0.0, 0.05))
RECORDS = [
    r.JointSample(1.25, ("pan", "tilt"), (0.4, -0.2), (0.8, -0.1), (0.05, -0.12)),
    r.PointsSample(1.3, ("table.t1.0", "table.t1.1", "person.p.0"),
                   np.array([[1.0, 0.15, 0.75], [1.0, -0.15, 0.75], [2.0, 0.5, 1.6]]),
                   np.array([0.0, 3.5, 12.0]), np.array([True, False, False]),
                   ("table.t1.0",)),
    *[r.Event(1.4 + i / 10, kind, ("table.t1.0",), "why", (0.1, -0.2), {"n": i})
      for i, kind in enumerate(r.EVENT_KINDS)],
    r.Goal(2.0, ("table.t1.1",), 0.3, -0.15, 2.6, ("table.t1.1", "person.p.0")),
    r.Scene(2.1, (r.SceneItem("table", "t1", (1.0, 0.0, 0.725), (1.2, 0.6, 0.05)),
                  r.SceneItem("person", "p", (2.0, 0.5, 0.85), (0.4, 0.4, 1.7)))),
    r.Transforms(2.2, (r.Transform("robot", "t1", (1.0, 0.0, 0.0), (0.0, 0.0, 0.6, 0.8)),)),
    r.Transforms(2.3, (r.Transform("robot", "base", (0.0, 0.0, 0.1)),), static=True),
    r.Health(2.4, (r.JointHealth("pan", 0.4, 0.5, 0.1, 0.05, 41.0, 12.1, True, False,
                                 (-1.9, 1.9)),
                   r.JointHealth("tilt", -0.2, -0.2, 0.0, -0.1, 40.0, 12.0, True, True,
                                 (-0.8, 0.8), 0x20, ("overload",)))),
    r.RunInfo(0.0, "start", {"command": "run", "head": {"pan": {"id": 1}}}),
    r.RunInfo(3.0, "end", {"summary": {"attended": 3}}),
]


def _published(ty):
    enc = Encoder(ty, GEOMETRY, marker_period_s=0.0)
    for record in RECORDS:
        yield from ((topic.type, msg) for topic, _, msg in enc.encode(record))


def _graph_updates(ty):
    clock = itertools.count(1_800_000_000_123_456_789, 1_000)
    g = kg.Graph()
    g.add_node("robot", "robot")
    g.add_node("t1", "table")
    g.set_transform("robot", "t1", xyz=(1.0, 0.2, 0.0), rpy=(0.0, 0.0, 0.5))
    g.add_edge("robot", "t1", "want_see")
    g.add_edge("t1", "t1", "need_check")
    p = graph_sync.GraphProtocol(ty, g, "neck123", wall_ns=lambda: next(clock))
    events: list = []
    g.subscribe(events.append)
    out = p.start(0.0)                                                 # REQSYNC, whole graph
    req = ty.make(km.GRAPH_UPDATE, node_id="planner", operation_type=km.REQSYNC,
                  element_type=km.GRAPH)
    out += p.incoming(req)                                             # SYNC to the planner
    g.add_node("cup", "object")
    g.set_transform("robot", "cup", xyz=(0.5, -0.3, 0.8), quat=(0.0, 0.0, 0.0, 1.0))
    g.add_edge("robot", "cup", "want_see")
    out += p.local_events(events)                                      # UPDATEs
    events.clear()
    g.remove_node("cup")
    out += p.local_events(events)                                      # REMOVEs
    assert {(m.operation_type, m.element_type) for m in out} == {
        (km.REQSYNC, km.GRAPH), (km.SYNC, km.GRAPH), (km.UPDATE, km.NODE),
        (km.UPDATE, km.EDGE), (km.REMOVE, km.EDGE), (km.REMOVE, km.NODE)}
    return [(km.GRAPH_UPDATE, m) for m in out]


def test_every_published_message_equals_cyclonedds_bytes(ty):
    msgs = list(_published(ty)) + _graph_updates(ty)
    # Every topic of the table is covered (markers included).
    assert {t for t, _ in msgs} >= {topic.type for topic in TOPICS.values()} | {km.GRAPH_UPDATE}
    for typename, msg in msgs:
        ours = ty.serialize(msg)
        theirs = idl.to_idl(ty.store, typename, msg).serialize()
        assert ours[:4] == b"\x00\x01\x00\x00"
        assert ours == theirs, typename
        decoded = idl.idl_class(ty.store, typename).deserialize(ours)
        assert decoded.serialize() == ours, typename


def test_a_joint_state_by_hand(ty):
    """One message checked against bytes written out by hand (XCDR1, little-endian)."""
    msg = next(m for t, m in _published(ty) if t == "sensor_msgs/msg/JointState")
    sec, nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
    le = lambda fmt, *v: np.array(v, dtype=fmt).tobytes()  # noqa: E731
    expected = (b"\x00\x01\x00\x00" + le("<i4", sec) + le("<u4", nanosec)
                + le("<u4", 1) + b"\x00" + b"\x00" * 3          # frame_id "" and padding
                + le("<u4", 2) + le("<u4", 4) + b"pan\x00" + le("<u4", 5) + b"tilt\x00"
                + b"\x00" * 3                                     # pad to 4
                + le("<u4", 2) + b"\x00" * 4 + le("<f8", 0.4, -0.2)   # pad to 8 (after 4)
                + le("<u4", 2) + b"\x00" * 4 + le("<f8", 0.8, -0.1)
                + le("<u4", 2) + b"\x00" * 4 + le("<f8", 0.05, -0.12))
    assert ty.serialize(msg) == expected
