"""Graph rules and queries: nodes, text and transform edges, errors and their attributes."""

from __future__ import annotations

import re

import pytest

import kg
from kg import Edge, Graph, Node


@pytest.fixture
def g() -> Graph:
    graph = Graph()
    graph.add_node("robot", "robot")
    graph.add_node("table_1", "table")
    graph.add_node("table_2", "table")
    graph.add_node("alice", "person")
    return graph


# -- nodes ---------------------------------------------------------------------------


def test_add_node_returns_node_and_is_queryable(g):
    assert g.add_node("cup", "object") == Node("cup", "object")
    assert g.get_node("cup") == Node("cup", "object")
    assert g.has_node("cup") and not g.has_node("plate")


def test_add_same_node_again_is_a_no_op_without_event(g):
    events = []
    g.subscribe(events.append)
    assert g.add_node("robot", "robot") == Node("robot", "robot")
    assert events == []
    assert len(g.nodes()) == 4


def test_add_node_with_another_type_names_both_types(g):
    with pytest.raises(kg.NodeTypeConflict) as info:
        g.add_node("table_1", "person")
    err = info.value
    assert (err.node_id, err.existing_type, err.requested_type) == ("table_1", "table", "person")
    assert isinstance(err, kg.GraphError) and isinstance(err, ValueError)
    assert g.get_node("table_1").type == "table"


def test_nodes_by_type_in_insertion_order(g):
    assert [n.id for n in g.nodes()] == ["robot", "table_1", "table_2", "alice"]
    assert g.nodes(type="table") == [Node("table_1", "table"), Node("table_2", "table")]
    assert g.nodes("chair") == []


def test_get_missing_node_raises_node_not_found(g):
    with pytest.raises(kg.NodeNotFound) as info:
        g.get_node("ghost")
    assert info.value.node_id == "ghost"
    assert isinstance(info.value, KeyError) and isinstance(info.value, kg.GraphError)


def test_remove_node_removes_its_edges_in_both_directions(g):
    g.add_edge("robot", "table_1", "want_see")
    g.add_edge("table_1", "robot", "seen_by")
    g.add_edge("table_1", "table_1", "need_check")
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    g.add_edge("robot", "table_2", "want_see")
    assert g.remove_node("table_1") is True
    assert not g.has_node("table_1")
    assert g.edges() == [Edge("robot", "table_2", "text", "want_see")]
    assert g.edges(source="table_1") == [] and g.edges(target="table_1") == []
    g._check_invariants()


def test_remove_missing_node(g):
    with pytest.raises(kg.NodeNotFound) as info:
        g.remove_node("ghost")
    assert info.value.node_id == "ghost"
    assert g.remove_node("ghost", missing_ok=True) is False


def test_readding_a_removed_node_with_another_type_is_fine(g):
    g.remove_node("alice")
    g.add_node("alice", "robot")
    assert g.get_node("alice").type == "robot"
    assert g.nodes("person") == []


# -- text edges ------------------------------------------------------------------------


def test_add_edge_and_query(g):
    edge = g.add_edge("robot", "table_1", "want_see")
    assert edge == Edge("robot", "table_1", "text", "want_see")
    assert g.has_edge("robot", "table_1", "want_see")
    assert not g.has_edge("table_1", "robot", "want_see")
    assert g.edges(source="robot") == [edge]


def test_several_edges_per_pair_and_duplicates_merge(g):
    events = []
    g.subscribe(events.append)
    g.add_edge("robot", "table_1", "want_see")
    g.add_edge("robot", "table_1", "is_near")
    g.add_edge("robot", "table_1", "want_see")  # merged
    assert [e.content for e in g.edges("robot", "table_1")] == ["want_see", "is_near"]
    assert len(events) == 2


def test_self_edge_for_one_argument_predicate(g):
    g.add_edge("table_1", "table_1", "need_check")
    assert g.has_edge("table_1", "table_1", "need_check")
    assert g.edges(source="table_1") == g.edges(target="table_1")


@pytest.mark.parametrize("source, target, missing, where", [("ghost", "robot", "ghost", "source"),
                                                           ("robot", "ghost", "ghost", "target")])
def test_edge_needs_both_nodes(g, source, target, missing, where):
    with pytest.raises(kg.NodeNotFound) as info:
        g.add_edge(source, target, "want_see")
    assert info.value.node_id == missing and info.value.where == where
    with pytest.raises(kg.NodeNotFound) as info:
        g.set_transform(source, target, xyz=(0, 0, 0))
    assert info.value.node_id == missing
    assert g.edges() == []


@pytest.mark.parametrize("content", ["", None, 3])
def test_text_content_must_be_a_non_empty_string(g, content):
    with pytest.raises(kg.InvalidValue) as info:
        g.add_edge("robot", "table_1", content)
    assert info.value.where == "content"


def test_remove_edge(g):
    g.add_edge("robot", "table_1", "want_see")
    g.add_edge("robot", "table_1", "is_near")
    assert g.remove_edge("robot", "table_1", "want_see") is True
    assert [e.content for e in g.edges()] == ["is_near"]
    with pytest.raises(kg.EdgeNotFound) as info:
        g.remove_edge("robot", "table_1", "want_see")
    err = info.value
    assert (err.source, err.target, err.kind, err.content) == ("robot", "table_1", "text", "want_see")
    assert isinstance(err, KeyError)
    assert g.remove_edge("robot", "table_1", "want_see", missing_ok=True) is False


# -- queries -------------------------------------------------------------------------


@pytest.fixture
def busy(g) -> Graph:
    g.add_edge("robot", "table_1", "want_see")
    g.add_edge("robot", "table_2", "want_see")
    g.add_edge("robot", "alice", "want_talk")
    g.add_edge("alice", "table_1", "is_at")
    g.add_edge("table_2", "table_2", "need_check")
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    g.set_transform("robot", "alice", xyz=(2, 0, 0))
    return g


def test_edges_by_each_filter(busy):
    assert [(e.source, e.target) for e in busy.edges(content="want_see")] == [("robot", "table_1"),
                                                                              ("robot", "table_2")]
    assert len(busy.edges(source="robot")) == 5
    assert len(busy.edges(source="robot", kind="text")) == 3
    assert [e.content for e in busy.edges(target="table_1")] == ["want_see", "is_at", busy.get_transform("robot", "table_1")]
    assert [e.target for e in busy.edges(kind="transform")] == ["table_1", "alice"]
    assert busy.edges(source="robot", target="alice", kind="transform")[0].content.xyz == (2.0, 0.0, 0.0)
    assert busy.edges(source="nobody") == []
    assert len(busy.edges()) == 7


def test_edges_by_pattern(busy):
    wants = busy.edges(content=re.compile(r"want_.*"))
    assert [e.content for e in wants] == ["want_see", "want_see", "want_talk"]
    # A pattern must match the whole content.
    assert busy.edges(content=re.compile("want")) == []
    assert busy.edges(content_regex="want_(see|talk)", target="alice") == [Edge("robot", "alice", "text", "want_talk")]
    # A content filter never matches a transform.
    assert busy.edges(kind="transform", content="want_see") == []


def test_edges_filter_errors(busy):
    with pytest.raises(kg.InvalidValue) as info:
        busy.edges(kind="geometric")
    assert info.value.where == "kind"
    with pytest.raises(kg.InvalidValue):
        busy.edges(content="a", content_regex="b")
    with pytest.raises(kg.InvalidValue) as info:
        busy.edges(content_regex="(")
    assert info.value.where == "content_regex"
    with pytest.raises(kg.InvalidValue):
        busy.edges(content=42)


def test_has_edge_variants(busy):
    assert busy.has_edge("robot", "table_1")
    assert busy.has_edge("robot", "table_1", kind="transform")
    assert not busy.has_edge("robot", "table_2", kind="transform")
    assert busy.has_edge("robot", "alice", re.compile("want_.*"))
    assert busy.has_edge("robot", "alice", content_regex="want_t.*")
    assert not busy.has_edge("robot", "alice", "want_see")
    assert not busy.has_edge("table_1", "robot")


def test_queries_return_snapshots(busy):
    edges = busy.edges()
    nodes = busy.nodes()
    busy.remove_node("robot")
    assert len(edges) == 7 and len(nodes) == 4


# -- transform edges -----------------------------------------------------------------


def test_set_transform_stores_without_loss(g):
    edge = g.set_transform("robot", "table_1", xyz=(1, 0, 0), rpy=(0, 0, 0.5))
    assert edge.kind == "transform" and edge.content.rpy == (0.0, 0.0, 0.5)
    pose = g.get_transform("robot", "table_1")
    assert pose.xyz == (1.0, 0.0, 0.0) and pose.rpy == (0.0, 0.0, 0.5) and pose.quat is None
    g.set_transform("robot", "table_2", xyz=(0, 1, 0), quat=(0, 0, 0.6, 0.8))
    assert g.get_transform("robot", "table_2").quat == (0.0, 0.0, 0.6, 0.8)
    g.set_transform("robot", "alice", pose=kg.Pose((3, 0, 0), quat=(0, 0, 0, 1)))
    assert g.get_transform("robot", "alice") == kg.Pose((3, 0, 0), quat=(0, 0, 0, 1))


def test_one_transform_per_ordered_pair_update_emits_updated(g):
    events = []
    g.subscribe(events.append)
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    g.set_transform("robot", "table_1", xyz=(2, 0, 0))
    assert len(g.edges(kind="transform")) == 1
    assert g.get_transform("robot", "table_1").xyz == (2.0, 0.0, 0.0)
    assert [e.action for e in events] == ["added", "updated"]
    assert events[1].old.content.xyz == (1.0, 0.0, 0.0)
    assert events[1].edge.content.xyz == (2.0, 0.0, 0.0)


def test_setting_the_same_pose_again_is_a_no_op(g):
    events = []
    g.subscribe(events.append)
    g.set_transform("robot", "table_1", xyz=(1, 0, 0), rpy=(0, 0, 0))
    edge = g.set_transform("robot", "table_1", xyz=(1.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0))
    assert edge.content.xyz == (1.0, 0.0, 0.0)
    assert len(events) == 1


def test_set_transform_argument_errors(g):
    with pytest.raises(kg.PoseError) as info:
        g.set_transform("robot", "table_1", xyz=(1, 0))
    assert info.value.where == "xyz"
    with pytest.raises(kg.InvalidValue):
        g.set_transform("robot", "table_1", xyz=(0, 0, 0), pose=kg.Pose())
    with pytest.raises(kg.InvalidValue):
        g.set_transform("robot", "table_1", pose=(0, 0, 0))
    assert g.edges() == []


def test_transforms_must_form_a_tree(g):
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    g.set_transform("table_1", "table_2", xyz=(1, 0, 0))
    with pytest.raises(kg.FrameLoop) as info:
        g.set_transform("table_2", "robot", xyz=(0, 0, 0))
    assert info.value.frames == ("table_2", "robot")
    with pytest.raises(kg.FrameLoop):  # the reverse of an existing edge
        g.set_transform("table_1", "robot", xyz=(0, 0, 0))
    with pytest.raises(kg.FrameLoop):  # a frame is not its own parent
        g.set_transform("alice", "alice", xyz=(0, 0, 0))
    assert len(g.edges(kind="transform")) == 2
    g._check_invariants()


def test_a_text_edge_and_a_transform_coexist_on_one_pair(g):
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    g.add_edge("robot", "table_1", "want_see")
    g.remove_transform("robot", "table_1")
    assert g.edges() == [Edge("robot", "table_1", "text", "want_see")]


def test_remove_transform(g):
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    with pytest.raises(kg.EdgeNotFound) as info:
        g.remove_transform("table_1", "robot")  # the stored direction only
    assert info.value.kind == "transform"
    assert g.remove_transform("robot", "table_1") is True
    assert g.remove_transform("robot", "table_1", missing_ok=True) is False
    with pytest.raises(kg.EdgeNotFound):
        g.get_transform("robot", "table_1")


# -- the mutation path ---------------------------------------------------------------


def test_apply_plain_mutations(g):
    events = g.apply({"op": "add_edge", "source": "robot", "target": "table_1", "content": "want_see"})
    assert [e.action for e in events] == ["added"]
    assert g.apply({"op": "add_edge", "source": "robot", "target": "table_1", "content": "want_see"}) == []
    g.apply({"op": "set_transform", "source": "robot", "target": "table_1", "xyz": [1, 0, 0], "quat": [0, 0, 0, 1]})
    assert g.get_transform("robot", "table_1").quat == (0.0, 0.0, 0.0, 1.0)
    with pytest.raises(kg.SchemaError) as info:
        g.apply({"op": "explode"})
    assert info.value.where == "op"
    with pytest.raises(kg.InvalidValue):
        g.apply(["add_node"])


def test_subclass_can_intercept_every_mutation():
    seen = []

    class Recording(Graph):
        def _apply(self, mutation):
            seen.append(dict(mutation))
            return super()._apply(mutation)

    rg = Recording()
    rg.add_node("a", "x")
    rg.add_node("b", "x")
    rg.set_transform("a", "b", xyz=(1, 2, 3))
    rg.add_edge("a", "b", "c")
    rg.remove_node("a")
    assert [m["op"] for m in seen] == ["add_node", "add_node", "set_transform", "add_edge", "remove_node"]
    replica = Graph()
    for m in seen:
        replica.apply(m)
    assert replica.to_dict() == rg.to_dict()


def test_graph_base_is_abstract():
    with pytest.raises(TypeError):
        kg.GraphBase()


def test_repr(g):
    assert repr(g) == "<Graph nodes=4 edges=0>"
