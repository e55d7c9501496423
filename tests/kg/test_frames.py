"""Frame lookups: convention, chains in both directions, errors, and the cache."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import kg
from kg import Graph

Q = math.pi / 2


def chain_graph(**kw) -> Graph:
    """map -> robot -> head -> camera, each link hand-checkable."""
    g = Graph(**kw)
    for frame in ("map", "robot", "head", "camera"):
        g.add_node(frame, "frame")
    g.set_transform("map", "robot", xyz=(2, 1, 0), rpy=(0, 0, Q))  # robot at (2,1), facing +y
    g.set_transform("robot", "head", xyz=(0.5, 0, 1))  # head 0.5 ahead, 1 up
    g.set_transform("head", "camera", xyz=(0.1, 0, 0), rpy=(0, Q, 0))  # pitched down 90 deg
    return g


def test_single_edge_convention():
    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("table", "table")
    g.set_transform("robot", "table", xyz=(1, 0, 0), rpy=(0, 0, Q))
    # The edge holds the table's pose in the robot frame: table origin -> (1, 0, 0).
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "table", "robot"), [1, 0, 0], atol=1e-12)
    # The table's x axis points along the robot's y axis.
    np.testing.assert_allclose(g.transform_point((1, 0, 0), "table", "robot"), [1, 1, 0], atol=1e-12)
    # transform(from, to) maps points in from into to, so it is T_to_from.
    np.testing.assert_allclose(g.transform("table", "robot"), g.get_transform("robot", "table").matrix())


def test_inverse_direction():
    g = chain_graph()
    forward = g.transform("head", "robot")
    backward = g.transform("robot", "head")
    np.testing.assert_allclose(forward @ backward, np.identity(4), atol=1e-12)
    np.testing.assert_allclose(g.transform_point((0.5, 0, 1), "robot", "head"), [0, 0, 0], atol=1e-12)


def test_three_link_chain_hand_computed():
    g = chain_graph()
    # Camera origin: head origin + 0.1 along head x. Head origin in robot: (0.5, 0, 1),
    # so camera origin in robot (0.6, 0, 1). Robot faces +y in map: robot x -> map y.
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "camera", "map"), [2, 1.6, 1], atol=1e-12)
    # Camera pitched +90 deg about y: its z axis points along head +x... (Ry(90) z = x).
    # One metre along camera z: robot (1.6, 0, 1) -> map (2, 2.6, 1).
    np.testing.assert_allclose(g.transform_point((0, 0, 1), "camera", "map"), [2, 2.6, 1], atol=1e-12)
    # And back: that map point is one metre along the camera's z axis.
    np.testing.assert_allclose(g.transform_point((2, 2.6, 1), "map", "camera"), [0, 0, 1], atol=1e-12)
    assert g.frame_path("camera", "map") == ["camera", "head", "robot", "map"]


def test_chain_through_edges_in_both_directions():
    g = Graph()
    for frame in ("a", "b", "c"):
        g.add_node(frame, "frame")
    g.set_transform("a", "b", xyz=(1, 0, 0))  # b at x=1 in a
    g.set_transform("c", "b", xyz=(0, 2, 0))  # b at y=2 in c
    # A point at b's origin is (1, 0, 0) in a and (0, 2, 0) in c.
    np.testing.assert_allclose(g.transform_point((1, 0, 0), "a", "c"), [0, 2, 0], atol=1e-12)
    np.testing.assert_allclose(g.transform_point((0, 2, 0), "c", "a"), [1, 0, 0], atol=1e-12)
    assert g.frame_path("a", "c") == ["a", "b", "c"]


def test_quaternion_and_rpy_edges_give_the_same_chain():
    h = math.sqrt(0.5)
    g1, g2 = Graph(), Graph()
    for g in (g1, g2):
        for frame in ("a", "b", "c"):
            g.add_node(frame, "frame")
    g1.set_transform("a", "b", xyz=(1, 2, 3), rpy=(0, 0, Q))
    g1.set_transform("b", "c", xyz=(0, 0, 1), rpy=(Q, 0, 0))
    g2.set_transform("a", "b", xyz=(1, 2, 3), quat=(0, 0, h, h))
    g2.set_transform("b", "c", xyz=(0, 0, 1), quat=(h, 0, 0, h))
    np.testing.assert_allclose(g1.transform("c", "a"), g2.transform("c", "a"), atol=1e-12)


def test_identity_and_returned_arrays_are_fresh():
    g = chain_graph()
    np.testing.assert_array_equal(g.transform("head", "head"), np.identity(4))
    m = g.transform("head", "map")
    m[:] = 0  # the caller owns it: the cache must not change
    assert g.transform("head", "map")[3, 3] == 1.0
    np.testing.assert_allclose(g.transform("head", "map"), chain_graph().transform("head", "map"))


def test_unconnected_frames_name_both():
    g = chain_graph()
    g.add_node("moon", "frame")
    with pytest.raises(kg.FrameError) as info:
        g.transform("camera", "moon")
    assert info.value.frames == ("camera", "moon")
    assert not g.can_transform("camera", "moon")
    assert g.can_transform("camera", "map")
    with pytest.raises(kg.FrameError):
        g.frame_path("moon", "camera")


def test_unknown_frame():
    g = chain_graph()
    with pytest.raises(kg.UnknownFrame) as info:
        g.transform("camera", "nowhere")
    err = info.value
    assert err.node_id == "nowhere" and err.frames == ("camera", "nowhere")
    assert isinstance(err, kg.FrameError) and isinstance(err, kg.NodeNotFound)
    assert not g.can_transform("nowhere", "nowhere")


def test_transform_point_shapes():
    g = chain_graph()
    pts = np.array([[0, 0, 0], [0, 0, 1]])
    out = g.transform_point(pts, "camera", "map")
    assert out.shape == (2, 3)
    np.testing.assert_allclose(out[1], [2, 2.6, 1], atol=1e-12)
    with pytest.raises(kg.InvalidValue) as info:
        g.transform_point((1, 2), "camera", "map")
    assert info.value.where == "point"


# -- the cache -----------------------------------------------------------------------


def test_update_of_one_edge_changes_every_chain_through_it():
    g = chain_graph()
    g.add_node("table", "table")
    g.add_node("cup", "object")
    g.set_transform("map", "table", xyz=(5, 0, 0))
    g.set_transform("table", "cup", xyz=(0, 0, 0.8))
    # Warm the cache for every pair.
    frames = ["map", "robot", "head", "camera", "table", "cup"]
    before = {(a, b): g.transform(a, b) for a in frames for b in frames}
    g.set_transform("robot", "head", xyz=(0.5, 0, 1.2), rpy=(0, 0, 0.3))  # the head moves
    reference = kg.graph_from_dict(g.to_dict(), Graph(frame_cache=False))
    through = {"head", "camera"}
    for a in frames:
        for b in frames:
            after = g.transform(a, b)
            np.testing.assert_allclose(after, reference.transform(a, b), atol=1e-12)
            crosses = (a in through) != (b in through)
            assert crosses == (not np.allclose(after, before[(a, b)])), (a, b)


def test_cache_follows_removal_and_reconnection():
    g = chain_graph()
    g.transform("camera", "map")
    g.remove_transform("robot", "head")
    with pytest.raises(kg.FrameError):
        g.transform("camera", "map")
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "camera", "head"), [0.1, 0, 0], atol=1e-12)
    # Reconnect the head subtree from the other side: head -> robot this time.
    g.set_transform("head", "robot", xyz=(-0.5, 0, -1))
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "camera", "map"), [2, 1.6, 1], atol=1e-12)
    g._check_invariants()


def test_cache_follows_node_removal_and_readd():
    g = chain_graph()
    g.transform("camera", "map")
    g.remove_node("head")
    with pytest.raises(kg.FrameError):
        g.transform("camera", "robot")
    g.add_node("head", "frame")
    g.set_transform("robot", "head", xyz=(0, 0, 2))
    g.set_transform("head", "camera", xyz=(0, 0, 0))
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "camera", "robot"), [0, 0, 2], atol=1e-12)
    g._check_invariants()


def test_joining_two_trees_at_inner_frames_reroots_one():
    g = Graph()
    for frame in ("a", "b", "c", "x", "y", "z"):
        g.add_node(frame, "frame")
    g.set_transform("a", "b", xyz=(1, 0, 0))
    g.set_transform("b", "c", xyz=(1, 0, 0))
    g.set_transform("x", "y", xyz=(0, 1, 0))
    g.set_transform("y", "z", xyz=(0, 1, 0))
    g.transform("c", "a")
    g.transform("z", "x")  # warm both trees
    g.set_transform("c", "y", xyz=(0, 0, 1), rpy=(0, 0, Q))  # both ends are inner/leaf frames
    # x's origin: y is at c + (0,0,1) rotated 90 deg; x is at y - (0,1,0) in y, i.e. -x in c.
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "x", "a"), [3, 0, 1], atol=1e-12)
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "z", "a"), [1, 0, 1], atol=1e-12)
    g._check_invariants()


tree_ops = st.lists(
    st.tuples(st.sampled_from(["set", "remove", "lookup"]), st.integers(0, 7), st.integers(0, 7),
              st.tuples(*[st.floats(-2, 2)] * 6)),
    max_size=60,
)


@settings(max_examples=80, deadline=None)
@given(tree_ops)
def test_cached_lookups_equal_uncached_after_any_sequence(ops):
    cached, plain = Graph(), Graph(frame_cache=False)
    frames = [f"f{i}" for i in range(8)]
    for g in (cached, plain):
        for f in frames:
            g.add_node(f, "frame")
    for op, i, j, (x, y, z, r, p, yaw) in ops:
        a, b = frames[i], frames[j]
        if op == "set":
            outcomes = []
            for g in (cached, plain):
                try:
                    g.set_transform(a, b, xyz=(x, y, z), rpy=(r, p, yaw))
                    outcomes.append(None)
                except kg.FrameLoop:
                    outcomes.append("loop")
            assert outcomes[0] == outcomes[1]
        elif op == "remove":
            for g in (cached, plain):
                g.remove_transform(a, b, missing_ok=True)
        else:
            assert cached.can_transform(a, b) == plain.can_transform(a, b)
            if cached.can_transform(a, b):
                np.testing.assert_allclose(cached.transform(a, b), plain.transform(a, b), atol=1e-9)
    cached._check_invariants()
    for a in frames:
        for b in frames:
            if plain.can_transform(a, b):
                np.testing.assert_allclose(cached.transform(a, b), plain.transform(a, b), atol=1e-9)
                path = cached.frame_path(a, b)
                assert path[0] == a and path[-1] == b and len(set(path)) == len(path)


def test_a_new_parent_of_a_tree_root_keeps_the_tree_cached():
    g = chain_graph()
    g.add_node("gps", "frame")
    g.transform("camera", "map")
    cached = dict(g._store.frames._cache)
    g.set_transform("gps", "map", xyz=(10, 0, 0))  # a lone frame becomes map's parent
    # The map tree keeps its root (and its cache); gps hangs under it.
    assert g._store.frames.root("gps") == "map"
    assert g._store.frames._cache["camera"] is cached["camera"]
    np.testing.assert_allclose(g.transform_point((0, 0, 0), "camera", "gps"), [12, 1.6, 1], atol=1e-12)
    g._check_invariants()
