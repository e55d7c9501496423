"""The pure merge rules (kg.replicated.crdt) and the wire format, without any network.

Each decided case of the module docstring has a test here that builds the deltas by
hand and merges them in every order, so the outcome cannot depend on delivery.
"""

from __future__ import annotations

import itertools
import random

import pytest

from kg import Pose
from kg.replicated import codec
from kg.replicated.crdt import State, edge_delta, node_delta
from kg.replicated.digest import BUCKETS
from kg.replicated.hlc import HLC

TEXT, TF = "text", "transform"


def s(t: int, r: str = "a", c: int = 0) -> tuple:
    return (t, c, r)


def add(nid, typ, stamp):
    return node_delta(nid, None, ((stamp, typ),))


def rm_node(nid, stamp):
    return node_delta(nid, stamp)


def text(a, b, content, c, inc_a, inc_b):
    return edge_delta((a, b, TEXT, content), None, ((c, inc_a, inc_b, c, None),))


def tf(a, b, c, inc_a, inc_b, stamp=None, x=0.0):
    return edge_delta((a, b, TF, None), None, ((c, inc_a, inc_b, stamp or c, Pose((x, 0.0, 0.0))),))


def rm_edge(key, stamp):
    return edge_delta(key, stamp)


def _orders(deltas):
    if len(deltas) <= 6:
        return list(itertools.permutations(deltas))
    rng = random.Random(len(deltas))  # too many to try them all: a fixed sample
    orders = [tuple(deltas), tuple(reversed(deltas))]
    for _ in range(300):
        order = list(deltas)
        rng.shuffle(order)
        orders.append(tuple(order))
    return orders


def merged_every_order(deltas):
    """Merge ``deltas`` in every order (a fixed sample of orders for long lists), each
    twice; assert all results are equal."""
    results = []
    for order in _orders(deltas):
        st = State()
        st.merge(order)
        st.merge(order[::-1])  # duplicates change nothing
        st.check()
        results.append((st.materialize(), st.digest))
    for r in results[1:]:
        assert r == results[0]
    return results[0][0]


BASE = [add("r", "robot", s(1)), add("t", "table", s(2))]


# -- clock ----------------------------------------------------------------------------


def test_hlc_is_monotonic_and_jumps_past_what_it_observes():
    wall = iter([100, 100, 90, 500]).__next__
    clock = HLC("a", wall)
    a, b = clock.now(), clock.now()
    assert a < b and a[0] == b[0] == 100
    clock.observe((1000, 7, "z"))
    c = clock.now()  # the wall says 90: the clock stays ahead of what it saw
    assert c > (1000, 7, "z") and c[2] == "a"
    assert clock.now() > c  # wall 500 is still behind: the counter moves


def test_stamps_of_different_replicas_never_tie():
    assert HLC("a", lambda: 5).now() != HLC("b", lambda: 5).now()


# -- the decided cases ------------------------------------------------------------------


def test_add_vs_remove_of_an_edge_last_writer_wins():
    key = ("r", "t", TEXT, "want_see")
    added = text("r", "t", "want_see", s(10, "b"), s(1), s(2, "a"))
    assert merged_every_order(BASE + [added, rm_edge(key, s(11, "a"))])["text"] == []
    assert merged_every_order(BASE + [added, rm_edge(key, s(9, "a"))])["text"] == [key]


def test_a_re_add_after_a_removal_wins():
    key = ("r", "t", TEXT, "want_see")
    first = text("r", "t", "want_see", s(5), s(1), s(2))
    again = text("r", "t", "want_see", s(20, "b"), s(1), s(2))
    out = merged_every_order(BASE + [first, rm_edge(key, s(10, "c")), again])
    assert out["text"] == [key]


def test_re_adding_a_removed_node_does_not_bring_its_old_edges_back():
    key = ("r", "t", TEXT, "want_see")
    old_edge = text("r", "t", "want_see", s(5), s(1), s(2))
    out = merged_every_order(BASE + [old_edge, rm_node("t", s(10, "b")), add("t", "table", s(20, "c"))])
    assert out["nodes"] == {"r": "robot", "t": "table"}
    assert out["text"] == []
    # A new edge on the new incarnation is kept.
    new_edge = text("r", "t", "want_see", s(30, "c"), s(1), s(20, "c"))
    out = merged_every_order(BASE + [old_edge, rm_node("t", s(10, "b")), add("t", "table", s(20, "c")), new_edge])
    assert out["text"] == [key]


def test_removing_a_node_while_another_replica_adds_an_edge_to_it():
    # b adds the edge at 15, after a removed the node at 10 (b had not heard yet).
    late_edge = text("r", "t", "want_see", s(15, "b"), s(1), s(2))
    out = merged_every_order(BASE + [rm_node("t", s(10, "a")), late_edge])
    assert out["nodes"] == {"r": "robot"} and out["text"] == []


def test_a_transform_set_twice_keeps_the_latest_pose():
    c = s(3)
    base = BASE + [tf("r", "t", c, s(1), s(2))]
    moved_b = tf("r", "t", c, s(1), s(2), stamp=s(10, "b"), x=2.0)
    moved_c = tf("r", "t", c, s(1), s(2), stamp=s(10, "c"), x=3.0)  # same wall time: c > b
    out = merged_every_order(base + [moved_b, moved_c])
    assert out["transforms"][("r", "t", TF, None)].xyz == (3.0, 0.0, 0.0)


def test_two_creations_of_one_transform_converge():
    out = merged_every_order(BASE + [tf("r", "t", s(3, "a"), s(1), s(2), x=1.0),
                                     tf("r", "t", s(4, "b"), s(1), s(2), x=4.0)])
    assert out["transforms"][("r", "t", TF, None)].xyz == (4.0, 0.0, 0.0)


def test_a_removed_transform_stays_removed_when_another_replica_moved_it():
    c = s(3)
    moved = tf("r", "t", c, s(1), s(2), stamp=s(20, "b"), x=9.0)
    out = merged_every_order(BASE + [tf("r", "t", c, s(1), s(2)), rm_edge(("r", "t", TF, None), s(10, "a")), moved])
    assert out["transforms"] == {}


def test_type_conflict_first_add_wins_and_the_losers_edges_hide():
    loser_edge = text("r", "t", "is_at", s(8, "b"), s(1), s(5, "b"))
    out = merged_every_order([add("r", "robot", s(1)), add("t", "table", s(4, "a")),
                              add("t", "person", s(5, "b")), loser_edge])
    assert out["nodes"]["t"] == "table"
    assert out["text"] == []


def test_same_type_added_twice_keeps_both_incarnations_alive():
    e1 = text("r", "t", "a1", s(8, "a"), s(1), s(4, "a"))
    e2 = text("r", "t", "b1", s(9, "b"), s(1), s(5, "b"))
    out = merged_every_order([add("r", "robot", s(1)), add("t", "table", s(4, "a")),
                              add("t", "table", s(5, "b")), e1, e2])
    assert [k[3] for k in out["text"]] == ["a1", "b1"]


def test_transforms_that_close_a_loop_keep_the_older_link():
    nodes = [add(n, "frame", s(1, n)) for n in "wxyc"]
    old = [tf("w", "x", s(2), s(1, "w"), s(1, "x")), tf("w", "y", s(3), s(1, "w"), s(1, "y"))]
    # x -> c and y -> c created concurrently: w-x-c-y-w is a loop; y -> c is newer.
    out = merged_every_order(nodes + old + [tf("x", "c", s(10, "a"), s(1, "x"), s(1, "c")),
                                            tf("y", "c", s(11, "b"), s(1, "y"), s(1, "c"))])
    assert set(out["transforms"]) == {("w", "x", TF, None), ("w", "y", TF, None), ("x", "c", TF, None)}


def test_a_shadowed_link_appears_when_the_older_one_goes():
    nodes = [add(n, "frame", s(1, n)) for n in "xyc"]
    links = [tf("x", "y", s(2), s(1, "x"), s(1, "y")), tf("x", "c", s(3), s(1, "x"), s(1, "c")),
             tf("y", "c", s(4), s(1, "y"), s(1, "c"))]
    out = merged_every_order(nodes + links + [rm_edge(("x", "c", TF, None), s(9))])
    assert set(out["transforms"]) == {("x", "y", TF, None), ("y", "c", TF, None)}


def test_reverse_transforms_of_one_pair_keep_the_older():
    out = merged_every_order(BASE + [tf("r", "t", s(5, "a"), s(1), s(2)), tf("t", "r", s(6, "b"), s(2), s(1))])
    assert list(out["transforms"]) == [("r", "t", TF, None)]


def test_a_transform_from_a_frame_to_itself_is_never_shown():
    out = merged_every_order(BASE + [tf("r", "r", s(5), s(1), s(1))])
    assert out["transforms"] == {}


def test_an_edge_that_arrives_before_its_nodes_waits_for_them():
    key = ("r", "t", TEXT, "want_see")
    st = State()
    st.merge([text("r", "t", "want_see", s(5), s(1), s(2))])
    assert st.edge_view(key) is None and st.materialize()["text"] == []
    st.merge(BASE)
    assert st.edge_view(key) is not None


# -- state mechanics --------------------------------------------------------------------


def test_merge_reports_what_it_touched_and_nothing_on_repeats():
    st = State()
    nodes, edges = st.merge(BASE + [text("r", "t", "want_see", s(5), s(1), s(2))])
    assert list(nodes) == ["r", "t"] and list(edges) == [("r", "t", TEXT, "want_see")]
    assert st.merge(BASE) == ({}, {})
    nodes, edges = st.merge([rm_node("t", s(9))])
    assert list(nodes) == ["t"] and list(edges) == [("r", "t", TEXT, "want_see")]
    st.check()
    assert ("r", "t", TEXT, "want_see") not in st.edges  # pruned: nothing can revive it


def test_journal_restores_the_exact_previous_state():
    st = State()
    st.merge(BASE + [text("r", "t", "want_see", s(5), s(1), s(2))])
    before = (st.materialize(), list(st.digest), sorted(st.edges), sorted(st.nodes))
    journal: list = []
    st.merge([rm_node("t", s(9)), add("q", "x", s(10)), rm_edge(("r", "q", TEXT, "z"), s(11))], journal)
    assert st.materialize() != before[0]
    st.restore(journal)
    st.check()
    assert (st.materialize(), list(st.digest), sorted(st.edges), sorted(st.nodes)) == before


def test_digest_buckets_find_the_difference():
    a, b = State(), State()
    a.merge(BASE)
    b.merge(BASE)
    assert a.diff_buckets(b.digest) == []
    b.merge([add("extra", "x", s(9))])
    diff = a.diff_buckets(b.digest)
    assert diff == [State.bucket_of(("n", "extra"))]
    a.merge(b.elements(diff))
    assert a.digest == b.digest and len(a.digest) == BUCKETS


def test_elements_list_nodes_before_edges():
    st = State()
    st.merge(BASE + [text("r", "t", "want_see", s(5), s(1), s(2))])
    kinds = [d[0] for d in st.elements()]
    assert kinds == ["n", "n", "e"]


# -- the wire format ----------------------------------------------------------------------


def test_codec_round_trips_every_delta_kind():
    deltas = BASE + [
        rm_node("gone", s(3)),
        text("r", "t", "want_see", s(5), s(1), s(2)),
        tf("r", "t", s(6), s(1), s(2), x=1.5),
        edge_delta(("r", "t", TF, None), None,
                   ((s(7), s(1), s(2), s(7), Pose((0, 0, 0), quat=(0, 0, 0, 2.0))),)),
        rm_edge(("r", "t", TEXT, "x"), s(8)),
    ]
    replica, back = codec.decode(codec.encode("a", deltas))
    assert replica == "a" and back == deltas
    d = [1 << 120] * BUCKETS
    assert codec.decode_digest(codec.encode_digest("b", d)) == ("b", d)


@pytest.mark.parametrize("payload, where", [
    (b"not json", ""),
    (b'{"v": 2, "r": "a", "d": []}', "v"),
    (b'{"v": 1, "d": []}', "r"),
    (b'{"v": 1, "r": "a", "d": [["x", 1, null, []]]}', "d[0]"),
    (b'{"v": 1, "r": "a", "d": [["n", "", null, []]]}', "d[0][1]"),
    (b'{"v": 1, "r": "a", "d": [["n", "a", [1, 2], []]]}', "d[0][2]"),
    (b'{"v": 1, "r": "a", "d": [["n", "a", [true, 0, "a"], []]]}', "d[0][2]"),
    (b'{"v": 1, "r": "a", "d": [["e", ["a", "b", "link", null], null, []]]}', "d[0][1]"),
    (b'{"v": 1, "r": "a", "d": [["e", ["a", "b", "transform", "x"], null, []]]}', "d[0][1][3]"),
    (b'{"v": 1, "r": "a", "d": [["e", ["a", "b", "transform", null], null, '
     b'[[[1,0,"a"],[1,0,"a"],[1,0,"a"],[1,0,"a"],{"xyz": [1, 2]}]]]]}', "d[0][3][0][4].xyz"),
    (b'{"v": 1, "r": "a", "d": [["e", ["a", "b", "text", "c"], null, '
     b'[[[1,0,"a"],[1,0,"a"],[1,0,"a"],[1,0,"a"],{"xyz": [1, 2, 3]}]]]]}', "d[0][3][0][4]"),
])
def test_codec_rejects_malformed_messages_naming_the_part(payload, where):
    with pytest.raises(codec.CodecError) as info:
        codec.decode(payload)
    assert info.value.where == where
