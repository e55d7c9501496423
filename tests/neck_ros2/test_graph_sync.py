"""ros2_knowledge_graph's protocol with our graph as one participant, without a network:
two :class:`GraphProtocol` replicas (ours and a stand-in for a ROS participant) exchange
messages by hand, each through CDR and back, so what crosses is what the wire carries."""

from __future__ import annotations

import itertools
import math

import pytest

import kg
from neck_ros2 import graph_map, graph_sync
from neck_ros2 import kg_msgs as km

recording_types = pytest.importorskip("recording.types")


@pytest.fixture(scope="module")
def ty():
    t = recording_types.types()
    km.register(t)
    return t


def _wire(ty, msgs):
    return [ty.deserialize(ty.serialize(m), km.GRAPH_UPDATE) for m in msgs]


class Pair:
    """Our graph ``a`` (participant ``ours``) and a ROS participant's graph ``b``, each
    with a recorder of its change events."""

    def __init__(self, ty, seed_ours=True):
        self.ty = ty
        clock = itertools.count(1_800_000_000_000_000_000, 1_000)
        self.a, self.b = kg.Graph(), kg.Graph()
        if seed_ours:
            self.a.add_node("robot", "robot")
            self.a.add_node("t1", "table")
            self.a.set_transform("robot", "t1", xyz=(1.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.3))
        self.pa = graph_sync.GraphProtocol(ty, self.a, "ours", wall_ns=lambda: next(clock))
        self.pb = graph_sync.GraphProtocol(ty, self.b, "ros", wall_ns=lambda: next(clock))
        self.ea: list = []
        self.eb: list = []
        self.a.subscribe(self.ea.append)
        self.b.subscribe(self.eb.append)

    def flush(self, out_a=(), out_b=()):
        """Deliver messages both ways, and the change events they cause, until quiet;
        returns how many messages crossed."""
        crossed = 0
        out_a, out_b = list(out_a), list(out_b)
        while out_a or out_b or self.ea or self.eb:
            out_a += self.pa.local_events(self.ea)
            out_b += self.pb.local_events(self.eb)
            self.ea.clear()
            self.eb.clear()
            to_b, to_a, out_a, out_b = _wire(self.ty, out_a), _wire(self.ty, out_b), [], []
            crossed += len(to_b) + len(to_a)
            for m in to_b:
                out_b += self.pb.incoming(m)
            for m in to_a:
                out_a += self.pa.incoming(m)
        return crossed

    def start(self):
        self.flush(self.pa.start(0.0))


def test_start_up_reqsync_then_sync_merges_both_ways(ty):
    p = Pair(ty)
    p.b.add_node("robot", "robot")
    p.b.add_node("cup", "object")
    p.eb.clear()
    out = p.pa.start(0.0)
    assert [m.operation_type for m in out] == [km.REQSYNC]
    assert out[0].node_id == "ours" and out[0].element_type == km.GRAPH
    p.flush(out)
    assert p.pa.synced
    # Their cup came to us; our table and its transform went to them: both hold the union.
    assert {n.id for n in p.a.nodes()} == {n.id for n in p.b.nodes()} == {"robot", "t1", "cup"}
    assert p.b.get_transform("robot", "t1").as_quat() == pytest.approx(
        p.a.get_transform("robot", "t1").as_quat())
    assert p.pa.counts["dropped"] == 0 and p.pb.counts["dropped"] == 0


def test_reqsync_repeats_every_100ms_for_a_second_until_synced(ty):
    p = Pair(ty)
    assert len(p.pa.start(10.0)) == 1
    sent = [t for t in (10.05, 10.1, 10.15, 10.2, 10.5, 10.95, 11.0, 11.05, 11.2)
            if p.pa.tick(t)]
    assert sent == [10.1, 10.2, 10.5, 10.95]   # 100 ms apart at least, and for 1 s
    assert not p.pa.requesting and not p.pa.tick(12.0)
    q = Pair(ty)
    q.pa.start(0.0)
    q.flush(q.pa.tick(0.1))        # answered: no more REQSYNC
    assert q.pa.synced and q.pa.tick(0.2) == []


def test_their_want_see_edge_arrives_as_a_text_edge_and_nothing_echoes(ty):
    p = Pair(ty)
    p.start()
    p.b.add_edge("robot", "t1", "want_see")
    crossed = p.flush()
    assert p.a.has_edge("robot", "t1", "want_see")
    assert crossed == 1            # their UPDATE, and no update back
    p.b.remove_edge("robot", "t1", "want_see")
    assert p.flush() == 1 and not p.a.has_edge("robot", "t1", "want_see")


def test_our_changes_appear_in_theirs(ty):
    p = Pair(ty)
    p.start()
    with p.a.transaction():
        p.a.add_node("person_1", "person")
        p.a.set_transform("robot", "person_1", xyz=(2.0, 0.5, 0.0), quat=(0, 0, 0.6, 0.8))
        p.a.add_edge("robot", "person_1", "want_see")
    p.flush()
    assert p.b.has_edge("robot", "person_1", "want_see")
    assert p.b.get_transform("robot", "person_1").as_quat() == pytest.approx((0, 0, 0.6, 0.8))
    p.a.set_transform("robot", "person_1", xyz=(2.5, 0.5, 0.0))   # the person walked
    p.flush()
    assert p.b.get_transform("robot", "person_1").xyz == (2.5, 0.5, 0.0)
    p.a.remove_node("person_1")    # its edges go first, then the node
    p.flush()
    assert not p.b.has_node("person_1") and p.b.edges(target="person_1") == []


def test_a_late_event_sends_the_present_state(ty):
    p = Pair(ty)
    p.start()
    p.a.add_edge("robot", "t1", "want_see")
    p.a.remove_edge("robot", "t1", "want_see")
    added, removed = p.ea[-2:]
    # The "added" event handled after the removal: nothing to send, theirs never had it.
    assert p.pa.local_events([added]) == [] and p.pa.local_events([removed]) == []
    p.ea.clear()
    assert not p.b.has_edge("robot", "t1", "want_see")


def _edge(ty, source, target, ctype, **content):
    return ty.make(f"{km.PACKAGE}/msg/Edge", source_node_id=source, target_node_id=target,
                   content=ty.make(f"{km.PACKAGE}/msg/Content", type=ctype, **content))


def _update(ty, op, element, **fields):
    return ty.make(km.GRAPH_UPDATE, node_id="ros", operation_type=op, element_type=element,
                   **fields)


@pytest.mark.parametrize("ctype", [0, 1, 2, 3, 5, 6, 7, 8, 9, 10, 13, 14, 15, 16, 200])
def test_unmapped_content_types_are_dropped(ty, ctype):
    p = Pair(ty)
    before = p.a.to_dict()
    out = p.pa.incoming(_update(ty, km.UPDATE, km.EDGE, edge=_edge(ty, "robot", "t1", ctype)))
    assert out == [] and p.a.to_dict() == before and p.pa.counts["dropped"] == 1


@pytest.mark.parametrize("msg", [
    lambda ty: _update(ty, km.UPDATE, km.NODE, node=ty.make(f"{km.PACKAGE}/msg/Node",
                                                            node_name="", node_class="x")),
    lambda ty: _update(ty, km.UPDATE, km.NODE, node=ty.make(f"{km.PACKAGE}/msg/Node",
                                                            node_name="x", node_class="")),
    lambda ty: _update(ty, km.UPDATE, km.NODE, node=ty.make(
        f"{km.PACKAGE}/msg/Node", node_name="t1", node_class="person")),   # a type change
    lambda ty: _update(ty, km.UPDATE, km.NODE, node=ty.make(
        f"{km.PACKAGE}/msg/Node", node_name="x" * 1025, node_class="object")),
    lambda ty: _update(ty, km.UPDATE, km.EDGE, edge=_edge(ty, "robot", "nowhere", km.STRING,
                                                          string_value="want_see")),
    lambda ty: _update(ty, km.UPDATE, km.EDGE, edge=_edge(ty, "robot", "t1", km.STRING)),
    lambda ty: _update(ty, km.REMOVE, km.NODE),
    lambda ty: _update(ty, 7, km.NODE),
    lambda ty: _update(ty, km.UPDATE, 9),
    lambda ty: _update(ty, km.SYNC, km.NODE),
])
def test_bad_updates_are_dropped_and_change_nothing(ty, msg):
    p = Pair(ty)
    before = p.a.to_dict()
    assert p.pa.incoming(msg(ty)) == []
    assert p.a.to_dict() == before and p.pa.counts["dropped"] == 1


def _tf_update(ty, target, xyz, quat):
    tf = ty.make("geometry_msgs/msg/TransformStamped", transform=ty.make(
        "geometry_msgs/msg/Transform",
        translation=ty.make("geometry_msgs/msg/Vector3", x=xyz[0], y=xyz[1], z=xyz[2]),
        rotation=ty.make("geometry_msgs/msg/Quaternion", x=quat[0], y=quat[1], z=quat[2],
                         w=quat[3])))
    return _update(ty, km.UPDATE, km.EDGE, edge=_edge(ty, "robot", target, km.TF, tf_value=tf))


@pytest.mark.parametrize("xyz, quat", [((math.nan, 0, 0), (0, 0, 0, 1)),
                                       ((1, 0, 0), (0, 0, 0, 0)),
                                       ((math.inf, 0, 0), (0, 0, 0, 1))])
def test_bad_transforms_are_refused_by_the_graph(ty, xyz, quat):
    p = Pair(ty)
    before = p.a.get_transform("robot", "t1")
    assert p.pa.incoming(_tf_update(ty, "t1", xyz, quat)) == []
    assert p.a.get_transform("robot", "t1") == before and p.pa.counts["dropped"] == 1


def test_tf_and_statictf_set_the_transform_and_remove_takes_it_away(ty):
    p = Pair(ty)
    p.pa.incoming(_tf_update(ty, "t1", (2.0, 0.0, 0.5), (0, 0, 0.6, 0.8)))
    assert p.a.get_transform("robot", "t1").xyz == (2.0, 0.0, 0.5)
    static = _tf_update(ty, "t1", (3.0, 0.0, 0.5), (0, 0, 0, 1))
    static.edge.content.type = km.STATICTF
    p.pa.incoming(static)
    assert p.a.get_transform("robot", "t1").xyz == (3.0, 0.0, 0.5)
    p.pa.incoming(_update(ty, km.REMOVE, km.EDGE, edge=_edge(ty, "robot", "t1", km.TF)))
    assert not p.a.has_edge("robot", "t1", kind="transform")


def test_an_oversized_graph_is_dropped_whole(ty, monkeypatch):
    monkeypatch.setattr(graph_sync, "MAX_GRAPH_ELEMENTS", 5)
    p = Pair(ty)
    nodes = [graph_map.node_msg(ty, kg.Node(f"n{i}", "object")) for i in range(6)]
    big = ty.make(f"{km.PACKAGE}/msg/Graph", nodes=nodes)
    for op, target in ((km.SYNC, "ours"), (km.REQSYNC, "")):
        assert p.pa.incoming(_update(ty, op, km.GRAPH, target_node=target, graph=big)) == []
    assert not p.a.has_node("n0") and p.pa.counts["dropped"] == 2


def test_a_sync_for_someone_else_and_our_own_echo_are_ignored(ty):
    p = Pair(ty)
    g = ty.make(f"{km.PACKAGE}/msg/Graph", nodes=[graph_map.node_msg(ty, kg.Node("x", "y"))])
    assert p.pa.incoming(_update(ty, km.SYNC, km.GRAPH, target_node="other", graph=g)) == []
    echo = _update(ty, km.UPDATE, km.NODE, node=graph_map.node_msg(ty, kg.Node("x", "y")))
    echo.node_id = "ours"
    assert p.pa.incoming(echo) == [] and p.pa.counts["echoes"] == 1
    assert not p.a.has_node("x") and not p.pa.synced


def test_their_node_removal_also_removes_the_edges_into_it_on_both_sides(ty):
    """Theirs drops only a removed node's outgoing edges; our removal events send the
    REMOVE of the incoming ones, so both graphs agree."""
    p = Pair(ty)
    p.start()
    p.a.add_edge("robot", "t1", "want_see")
    p.flush()
    p.b.remove_node("t1")
    p.flush()
    assert not p.a.has_node("t1") and p.a.edges(target="t1") == []
    assert p.b.edges(target="t1") == []


def test_node_properties_are_not_carried(ty):
    p = Pair(ty)
    prop = ty.make(f"{km.PACKAGE}/msg/Property", key="colour", value=ty.make(
        f"{km.PACKAGE}/msg/Content", type=km.STRING, string_value="red"))
    node = ty.make(f"{km.PACKAGE}/msg/Node", node_name="cup", node_class="object",
                   properties=[prop])
    p.pa.incoming(_update(ty, km.UPDATE, km.NODE, node=node))
    assert p.a.get_node("cup") == kg.Node("cup", "object")
