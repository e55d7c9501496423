"""The graph's transform edges as /tf records: every period of the run's clock, the
head's own frames left to the joints."""

from __future__ import annotations

import pytest

import kg

pytest.importorskip("recording.records")
from neck_ros2.graph_tf import GraphFrames  # noqa: E402
from recording.records import HeadGeometry, Transforms  # noqa: E402


def _graph() -> kg.Graph:
    g = kg.Graph()
    for node, kind in (("robot", "robot"), ("t1", "table"), ("cup", "object"),
                       ("head_pan", "frame")):
        g.add_node(node, kind)
    g.set_transform("robot", "t1", xyz=(1.0, 0.0, 0.0))
    g.set_transform("t1", "cup", xyz=(0.1, 0.2, 0.75), quat=(0.0, 0.0, 1.0, 0.0))
    g.set_transform("robot", "head_pan", xyz=(0.0, 0.0, 1.2))    # the joints own it
    g.add_edge("robot", "cup", "want_see")
    return g


def test_transform_edges_go_out_each_period_without_the_heads_frames():
    got: list[Transforms] = []
    graph = _graph()
    hook = GraphFrames(graph, HeadGeometry(), got.append, period_s=1.0)
    hook(0.0)
    hook(0.5)                       # within the period: nothing
    assert len(got) == 1 and got[0].t == 0.0 and not got[0].static
    by_child = {tr.child: tr for tr in got[0].transforms}
    assert set(by_child) == {"t1", "cup"}
    assert by_child["cup"].parent == "t1"
    assert by_child["cup"].translation == (0.1, 0.2, 0.75)
    assert by_child["cup"].rotation == pytest.approx((0.0, 0.0, 1.0, 0.0))
    graph.set_transform("robot", "t1", xyz=(2.0, 0.0, 0.0))    # a table moved
    hook(1.0)
    assert len(got) == 2
    assert {tr.child: tr.translation for tr in got[1].transforms}["t1"] == (2.0, 0.0, 0.0)


def test_a_graph_without_transforms_sends_nothing():
    got: list[Transforms] = []
    g = kg.Graph()
    g.add_node("robot", "robot")
    GraphFrames(g, HeadGeometry(), got.append)(0.0)
    assert got == []
