"""Clients against a real kg.Graph: activation by want_see + transform, exact removal."""

from __future__ import annotations

import numpy as np
import pytest

from attention.clients import (
    CLIENTS,
    TABLE_POINTS,
    AttentionClient,
    PersonClient,
    TableClient,
    make_clients,
    register_client,
)
from attention.points import AttentionPoint, PointSink
from attention.server.store import PointStore
from kg import Graph

pytestmark = pytest.mark.ideal_only("builds no servo")


class StoreSink:
    """A PointSink over the server's real store, recording the calls."""

    def __init__(self):
        self.store = PointStore()
        self.calls = []

    def add_points(self, points):
        self.calls.append(("add", [p.id for p in points]))
        self.store.add(points, 0)

    def remove_points(self, type, instance=None):
        gone = self.store.remove(type, instance)
        self.calls.append(("remove", gone))
        return gone


def scene(*tables):
    g = Graph()
    g.add_node("robot", "robot")
    for i, name in enumerate(tables):
        g.add_node(name, "table")
        g.set_transform("robot", name, xyz=(1.0 + i, 0.0, 0.0))
    return g


def test_sink_protocol():
    assert isinstance(StoreSink(), PointSink)


def test_table_points_in_the_reference_order():
    g = scene("t1")
    g.add_edge("robot", "t1", "want_see")
    sink = StoreSink()
    c = TableClient(g, sink)
    assert sink.store.ids == tuple(f"table.t1.{k}" for k in range(10))
    pts = [sink.store.get(f"table.t1.{k}") for k in range(10)]
    assert [p.xyz for p in pts] == list(TABLE_POINTS)
    assert {p.frame for p in pts} == {"t1"}
    assert TABLE_POINTS[:6] == ((0.5, 0.15, 0.75), (0.5, -0.15, 0.75), (0.0, 0.15, 0.75),
                                (0.0, -0.15, 0.75), (-0.5, 0.15, 0.75), (-0.5, -0.15, 0.75))
    assert TABLE_POINTS[6:] == ((0.4, 0.6, 1.0), (0.4, -0.6, 1.0), (-0.4, 0.6, 1.0),
                                (-0.4, -0.6, 1.0))
    c.close()
    assert len(sink.store) == 0


def test_removal_is_by_exact_instance():
    g = scene("t1", "t10", "t100")
    for t in ("t1", "t10", "t100"):
        g.add_edge("robot", t, "want_see")
    sink = StoreSink()
    c = TableClient(g, sink)
    assert len(sink.store) == 30
    g.remove_edge("robot", "t1", "want_see")
    assert sink.calls[-1] == ("remove", [f"table.t1.{k}" for k in range(10)])
    assert {p.split(".")[1] for p in sink.store.ids} == {"t10", "t100"}
    g.remove_node("t10")
    assert {p.split(".")[1] for p in sink.store.ids} == {"t100"}
    c.close()


def test_activation_needs_a_robot_source_and_a_resolvable_frame():
    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("waiter", "person")
    g.add_node("t1", "table")
    sink = StoreSink()
    c = TableClient(g, sink)
    g.add_edge("waiter", "t1", "want_see")        # not from a robot
    g.add_edge("robot", "t1", "want_see")         # no transform yet
    assert len(sink.store) == 0
    g.add_node("room", "room")
    g.set_transform("room", "t1", xyz=(1, 0, 0))  # a chain, but not to the robot
    assert len(sink.store) == 0
    g.set_transform("room", "robot", xyz=(0, 0, 0))
    assert len(sink.store) == 10                  # robot <- room -> t1 resolves now
    g.remove_transform("room", "robot")           # chain broken: the points go
    assert len(sink.store) == 0
    g.set_transform("robot", "room", xyz=(0, 1, 0))
    assert len(sink.store) == 10
    g.remove_edge("waiter", "t1", "want_see")     # another source leaving changes nothing
    assert len(sink.store) == 10
    c.close()


def test_existing_edges_are_picked_up_at_start_and_events_not_polled():
    g = scene("t1", "t2")
    g.add_edge("robot", "t2", "want_see")
    sink = StoreSink()
    c = TableClient(g, sink)
    assert [call[0] for call in sink.calls] == ["add"]
    # Moving a frame does not make a client resend anything.
    g.set_transform("robot", "t2", xyz=(3.0, 0.0, 0.0))
    assert len(sink.calls) == 1
    c.close(remove_points=False)
    g.add_edge("robot", "t1", "want_see")         # unsubscribed: nothing happens
    assert len(sink.calls) == 1


def test_person_point_follows_the_person():
    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("ann", "person")
    g.set_transform("robot", "ann", xyz=(2.0, 0.0, 0.0))
    g.add_edge("robot", "ann", "want_see")
    sink = StoreSink()
    c = PersonClient(g, sink)
    (pid,) = sink.store.ids
    p = sink.store.get(pid)
    assert pid == "person.ann.0" and p.frame == "ann" and p.xyz == (0.0, 0.0, 1.6)
    before = g.transform_point(p.xyz, p.frame, "robot")
    g.set_transform("robot", "ann", xyz=(2.0, 1.0, 0.0))
    after = g.transform_point(p.xyz, p.frame, "robot")
    assert after - before == pytest.approx([0.0, 1.0, 0.0])
    c.close()


def test_registry_and_per_type_overrides():
    assert {"table", "person", "object"} <= set(CLIENTS)
    g = scene("t1")
    g.add_node("cup", "object")
    g.set_transform("t1", "cup", xyz=(0.0, 0.0, 0.75))
    g.add_edge("robot", "t1", "want_see")
    g.add_edge("robot", "cup", "want_see")
    sink = StoreSink()
    clients = make_clients(g, sink, points={"table": [[0, 0, 0.75], [0.2, 0, 0.75]]})
    assert set(sink.store.ids) == {"table.t1.0", "table.t1.1", "object.cup.0"}
    for c in clients:
        c.close()
    with pytest.raises(ValueError):
        make_clients(g, sink, types=["dragon"])


def test_a_new_stimulus_type_is_a_small_class():
    @register_client
    class PlantClient(AttentionClient):
        type_name = "plant"
        points = ((0.0, 0.0, 0.3), (0.0, 0.0, 0.6))

    try:
        g = Graph()
        g.add_node("robot", "robot")
        g.add_node("ficus", "plant")
        g.set_transform("robot", "ficus", xyz=(1, 1, 0))
        sink = StoreSink()
        c = CLIENTS["plant"](g, sink)
        g.add_edge("robot", "ficus", "want_see")
        assert sink.store.ids == ("plant.ficus.0", "plant.ficus.1")
        c.close()
    finally:
        del CLIENTS["plant"]


def test_point_records_validate():
    with pytest.raises(ValueError):
        AttentionPoint("ta.ble", "t1", 0, "t1", (0, 0, 0))
    with pytest.raises(ValueError):
        AttentionPoint("table", "t1", 0, "t1", (0, np.nan, 0))
    p = AttentionPoint("table", "t1.a", 3, "t1.a", (0, 0, 0))
    assert p.id == "table.t1.a.3"
