"""Subscriptions: one event per change, order, filters, errors, re-entrancy, replay, transactions."""

from __future__ import annotations

import logging
import re

import pytest

import kg
from kg import Edge, Event, Graph, Node


@pytest.fixture
def g() -> Graph:
    graph = Graph()
    graph.add_node("robot", "robot")
    graph.add_node("table_1", "table")
    graph.add_node("alice", "person")
    return graph


def summary(events):
    return [(e.action, e.kind, e.item.id if e.node else (e.edge.source, e.edge.target)) for e in events]


def test_one_event_per_change_in_order(g):
    events = []
    g.subscribe(events.append)
    g.add_node("cup", "object")
    g.add_edge("robot", "cup", "want_see")
    g.set_transform("robot", "cup", xyz=(1, 0, 0))
    g.set_transform("robot", "cup", xyz=(2, 0, 0))
    g.remove_edge("robot", "cup", "want_see")
    g.remove_node("cup")
    assert summary(events) == [
        ("added", "node", "cup"),
        ("added", "text", ("robot", "cup")),
        ("added", "transform", ("robot", "cup")),
        ("updated", "transform", ("robot", "cup")),
        ("removed", "text", ("robot", "cup")),
        ("removed", "transform", ("robot", "cup")),
        ("removed", "node", "cup"),
    ]
    seqs = [e.seq for e in events]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    assert all(e.old is None for e in events if e.action != "updated")
    assert not any(e.replay for e in events)


def test_events_arrive_after_the_change_is_applied(g):
    seen = []

    def check(event):
        if event.edge is not None and event.action == "added":
            seen.append(g.has_edge(event.edge.source, event.edge.target, event.edge.content))

    g.subscribe(check, kind="text")
    g.add_edge("robot", "table_1", "want_see")
    assert seen == [True]


def test_a_subscriber_never_sees_a_half_applied_node_removal(g):
    g.add_edge("robot", "alice", "want_talk")
    g.add_edge("alice", "table_1", "is_at")
    g.set_transform("robot", "alice", xyz=(1, 0, 0))
    views = []
    g.subscribe(lambda e: views.append((e.action, g.has_node("alice"), len(g.edges()))))
    g.remove_node("alice")
    # Every callback, even for the first cascaded edge, sees the whole removal done.
    assert views == [("removed", False, 0)] * 4


def test_cascade_order_edges_then_node(g):
    g.add_edge("robot", "alice", "a")
    g.add_edge("alice", "robot", "b")
    g.add_edge("alice", "alice", "c")
    g.add_edge("table_1", "alice", "d")
    events = []
    g.subscribe(events.append)
    g.remove_node("alice")
    assert [e.edge.content for e in events[:-1]] == ["a", "b", "c", "d"]  # insertion order
    assert events[-1].node == Node("alice", "person")


def test_filter_by_kind_content_and_endpoints(g):
    got = {name: [] for name in ("node", "text", "transform", "edge", "want", "pattern", "regex",
                                 "source", "target", "type", "stype", "ttype", "action", "match", "multi")}
    g.subscribe(got["node"].append, kind="node")
    g.subscribe(got["text"].append, kind="text")
    g.subscribe(got["transform"].append, kind="transform")
    g.subscribe(got["edge"].append, kind="edge")
    g.subscribe(got["want"].append, content="want_see")
    g.subscribe(got["pattern"].append, content=re.compile("want_.*"))
    g.subscribe(got["regex"].append, content_regex="is_.*")
    g.subscribe(got["source"].append, source="alice")
    g.subscribe(got["target"].append, target="cup")
    g.subscribe(got["type"].append, type="object")
    g.subscribe(got["stype"].append, content="want_see", source_type="robot")
    g.subscribe(got["ttype"].append, target_type="table")
    g.subscribe(got["action"].append, action="removed")
    g.subscribe(got["match"].append, match=lambda e: e.node is not None and e.node.id.startswith("c"))
    g.subscribe(got["multi"].append, kind=("node", "transform"), action=["added", "updated"])

    g.add_node("cup", "object")  # 1 node
    g.add_edge("robot", "table_1", "want_see")
    g.add_edge("alice", "table_1", "want_see")
    g.add_edge("alice", "cup", "is_near")
    g.add_edge("robot", "alice", "want_talk")
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    g.set_transform("robot", "table_1", xyz=(2, 0, 0))
    g.remove_edge("alice", "cup", "is_near")

    assert summary(got["node"]) == [("added", "node", "cup")]
    assert len(got["text"]) == 5 and len(got["transform"]) == 2 and len(got["edge"]) == 7
    assert [e.edge.source for e in got["want"]] == ["robot", "alice"]
    assert [e.edge.content for e in got["pattern"]] == ["want_see", "want_see", "want_talk"]
    assert [e.action for e in got["regex"]] == ["added", "removed"]
    assert [e.edge.target for e in got["source"]] == ["table_1", "cup", "cup"]
    assert [e.action for e in got["target"]] == ["added", "removed"]  # the node event has no target
    assert summary(got["type"]) == [("added", "node", "cup")]
    assert [e.edge.source for e in got["stype"]] == ["robot"]
    assert len(got["ttype"]) == 4
    assert [e.edge.content for e in got["action"]] == ["is_near"]
    assert summary(got["match"]) == [("added", "node", "cup")]
    assert [e.kind for e in got["multi"]] == ["node", "transform", "transform"]


def test_endpoint_type_filters_see_nodes_removed_in_the_same_cascade(g):
    got = []
    g.add_edge("robot", "table_1", "want_see")
    g.subscribe(got.append, content="want_see", source_type="robot", target_type="table")
    g.remove_node("table_1")
    assert [e.action for e in got] == ["removed"]


def test_filter_argument_errors(g):
    with pytest.raises(kg.InvalidValue) as info:
        g.subscribe(print, kind="geometric")
    assert info.value.where == "kind"
    with pytest.raises(kg.InvalidValue) as info:
        g.subscribe(print, action="changed")
    assert info.value.where == "action"
    with pytest.raises(kg.InvalidValue):
        g.subscribe(print, content="a", content_regex="b")
    with pytest.raises(kg.InvalidValue):
        g.subscribe(print, match=42)
    with pytest.raises(kg.InvalidValue) as info:
        g.subscribe("not callable")
    assert info.value.where == "callback"


def test_a_raising_callback_is_logged_and_does_not_stop_others(g, caplog):
    got = []

    def boom(event):
        raise RuntimeError("subscriber bug")

    bad = g.subscribe(boom)
    g.subscribe(got.append)
    with caplog.at_level(logging.ERROR, logger="kg"):
        g.add_node("cup", "object")
        g.add_node("plate", "object")
    assert len(got) == 2
    assert bad.errors == 2 and bad.active
    records = [r for r in caplog.records if r.name == "kg"]
    assert len(records) == 2 and records[0].exc_info[0] is RuntimeError
    assert g.has_node("plate")


def test_unsubscribe_handle_forms(g):
    got = []
    handle = g.subscribe(got.append)
    assert isinstance(handle, kg.Subscription) and handle.active
    g.add_node("a", "x")
    handle()  # callable
    handle.unsubscribe()  # idempotent
    assert not handle.active
    g.add_node("b", "x")
    with g.subscribe(got.append) as scoped:
        g.add_node("c", "x")
    assert not scoped.active
    g.add_node("d", "x")
    assert [e.node.id for e in got] == ["a", "c"]


def test_unsubscribing_drops_queued_events(g):
    got = []
    later = None

    def first(event):
        later.unsubscribe()  # the second subscriber's copy of this event is still queued

    g.subscribe(first)
    later = g.subscribe(got.append)
    g.add_node("cup", "object")
    assert got == []


def test_reentrant_mutation_is_queued_not_nested(g):
    log = []
    depth = [0]

    def react(event):
        depth[0] += 1
        log.append((depth[0], event.node.id))
        if event.node.id == "cup":
            g.add_node("saucer", "object")  # from inside a callback
            assert g.has_node("saucer")  # applied at once ...
            log.append((depth[0], "after add"))
        depth[0] -= 1

    other = []
    g.subscribe(react, kind="node")
    g.subscribe(other.append, kind="node")
    g.add_node("cup", "object")
    # ... but delivered after the current callback returned, to everyone, in order.
    assert log == [(1, "cup"), (1, "after add"), (1, "saucer")]
    assert [e.node.id for e in other] == ["cup", "saucer"]
    assert other[0].seq < other[1].seq


def test_reentrant_chain_reaction_terminates_in_order(g):
    got = []

    def grow(event):
        n = int(event.node.id[1:])
        if n < 5:
            g.add_node(f"n{n + 1}", "x")

    g.subscribe(grow, type="x")
    g.subscribe(got.append, type="x")
    g.add_node("n0", "x")
    assert [e.node.id for e in got] == [f"n{i}" for i in range(6)]


def test_callback_may_subscribe_and_unsubscribe(g):
    inner = []
    handles = []

    def outer(event):
        if event.node.id == "cup":
            handles.append(g.subscribe(inner.append, replay=True))
        elif event.node.id == "fork":
            handles[0].unsubscribe()  # before inner's copy of "fork" is delivered

    g.subscribe(outer, kind="node", action="added")
    g.add_node("cup", "object")  # outer subscribes inner, with replay (cup included)
    g.add_node("plate", "object")
    g.add_node("fork", "object")
    assert [e.node.id for e in inner if e.replay] == ["robot", "table_1", "alice", "cup"]
    assert [e.node.id for e in inner if not e.replay] == ["plate"]


# -- replay ----------------------------------------------------------------------------


def test_replay_delivers_current_content_first(g):
    g.add_edge("robot", "table_1", "want_see")
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    got = []
    g.subscribe(got.append, replay=True)
    g.add_node("cup", "object")
    assert [e.replay for e in got] == [True] * 5 + [False]
    assert summary(got[:5]) == [("added", "node", "robot"), ("added", "node", "table_1"),
                                ("added", "node", "alice"), ("added", "text", ("robot", "table_1")),
                                ("added", "transform", ("robot", "table_1"))]
    assert got[0].seq == got[4].seq < got[5].seq


def test_replay_respects_filters(g):
    g.add_edge("robot", "table_1", "want_see")
    g.add_edge("robot", "alice", "want_see")
    got = []
    g.subscribe(got.append, content="want_see", target_type="table", replay=True)
    assert [(e.edge.target, e.replay) for e in got] == [("table_1", True)]


# -- transactions --------------------------------------------------------------------


def test_transaction_delivers_after_the_block(g):
    got = []
    g.subscribe(got.append)
    with g.transaction():
        g.add_node("cup", "object")
        g.add_edge("robot", "cup", "want_see")
        assert got == []  # nothing delivered while the block runs
        assert g.has_edge("robot", "cup", "want_see")  # but visible to this thread
    assert [e.action for e in got] == ["added", "added"]


def test_transaction_rolls_back_on_error(g):
    g.add_edge("robot", "table_1", "want_see")
    g.set_transform("robot", "table_1", xyz=(1, 0, 0))
    before = g.to_dict()
    got = []
    g.subscribe(got.append)
    with pytest.raises(kg.NodeNotFound):
        with g.transaction():
            g.set_transform("robot", "table_1", xyz=(5, 0, 0))
            g.remove_node("table_1")
            g.add_node("cup", "object")
            g.add_edge("cup", "ghost", "on")
    assert got == []
    after = g.to_dict()
    assert sorted(map(str, after["nodes"])) == sorted(map(str, before["nodes"]))
    assert sorted(map(str, after["edges"])) == sorted(map(str, before["edges"]))
    assert g.transform_point((0, 0, 0), "table_1", "robot").tolist() == [1.0, 0.0, 0.0]
    g._check_invariants()
    g.add_node("fork", "object")
    assert got[0].seq == got[0].seq and got[0].node.id == "fork"


def test_a_caught_error_inside_a_transaction_undoes_only_that_part(g):
    got = []
    g.subscribe(got.append)
    with g.transaction():
        g.add_node("cup", "object")
        with pytest.raises(kg.NodeTypeConflict):
            with g.transaction():
                g.add_node("plate", "object")
                g.add_node("cup", "person")
        g.add_node("fork", "object")
    assert [e.node.id for e in got] == ["cup", "fork"]
    assert [e.seq for e in got] == [got[0].seq, got[0].seq + 1]
    assert not g.has_node("plate")


def test_subscribe_inside_a_transaction_is_refused(g):
    with pytest.raises(kg.TransactionError):
        with g.transaction():
            g.subscribe(print)


# -- events as data ------------------------------------------------------------------


def test_events_convert_to_mutations(g):
    mirror = Graph()
    g.subscribe(lambda e: mirror.apply(e.as_mutation()), replay=True)
    g.add_edge("robot", "table_1", "want_see")
    g.set_transform("robot", "table_1", xyz=(1, 0, 0), quat=(0, 0, 0, 1))
    g.set_transform("robot", "table_1", xyz=(2, 0, 0), rpy=(0, 0, 1))
    g.remove_node("alice")
    g.remove_edge("robot", "table_1", "want_see")
    assert mirror.to_dict() == g.to_dict()
    g.remove_transform("robot", "table_1")
    assert mirror.to_dict() == g.to_dict()


def test_event_fields():
    edge = Edge("a", "b", "text", "c")
    event = Event("added", edge=edge, seq=3)
    assert (event.kind, event.item, event.old, event.replay) == ("text", edge, None, False)
    assert event.as_mutation() == {"op": "add_edge", "source": "a", "target": "b", "content": "c"}


def test_a_raising_match_predicate_does_not_fail_the_change(g, caplog):
    got = []
    g.subscribe(got.append, match=lambda e: 1 / 0)
    other = []
    g.subscribe(other.append)
    with caplog.at_level(logging.ERROR, logger="kg"):
        g.add_node("cup", "object")
    assert g.has_node("cup") and got == [] and len(other) == 1
    assert any(r.name == "kg" for r in caplog.records)
