"""Concurrency: the graph under many writer threads with subscribers, and the attention system
started and stopped again and again while other threads write the graph.

* ``kg.Graph``: 8 writer threads (nodes, text edges, transforms, cascading removals and
  transactions) with 4 subscribers (everything, a filtered one, a mirror replaying the
  events into a second graph, one that reads the graph inside its callback). At the end the
  graph is consistent (its invariants hold and the mirror equals it), every event arrived
  once in one global order, and each writer's own events arrive in the order it made them.
* ``attention.AttentionSystem`` on an emulated head: 25 start/stop cycles at random moments
  while two threads add and remove ``want_see`` edges and move things. Every stop leaves no
  loop thread, the head answering and at rest, and nothing unsafe on the wire; the suite's
  autouse check then finds no thread, file descriptor or port left behind.
"""

from __future__ import annotations

import random
import threading
import time

from wire import check_history

import kg
from attention import AttentionSystem
from kg import Graph
from neck_driver.neck import Neck

WRITERS = 8
STEPS = 120


def test_many_writers_and_subscribers_keep_the_graph_consistent_and_ordered():
    g = Graph()
    g.add_node("world", "frame")
    everything: list[kg.Event] = []
    texts: list[kg.Event] = []
    mirror = Graph()
    reads: list[int] = []
    errors: list[BaseException] = []
    g.subscribe(everything.append)
    g.subscribe(texts.append, kind="text")
    g.subscribe(lambda e: mirror.apply(e.as_mutation()), replay=True)

    def reader(event):
        # A callback that reads the graph it is told about (never older than its event).
        if event.kind == "transform" and event.action != "removed":
            try:
                g.transform(event.edge.source, event.edge.target)
                reads.append(1)
            except (kg.FrameError, kg.NodeNotFound):
                pass  # removed meanwhile by another writer: newer, never half-applied

    g.subscribe(reader)
    start = threading.Barrier(WRITERS)

    def writer(w: int) -> None:
        rng = random.Random(w)
        me = f"w{w}"
        try:
            start.wait()
            g.add_node(me, "writer")
            g.set_transform("world", me, xyz=(w, 0.0, 0.0))
            for i in range(STEPS):
                item = f"{me}.{i}"
                if rng.random() < 0.3:
                    with g.transaction():      # all or nothing, delivered together
                        g.add_node(item, "item")
                        g.set_transform(me, item, xyz=(0.0, i, 0.0))
                        g.add_edge(me, item, f"step {i}")
                else:
                    g.add_node(item, "item")
                    g.add_edge(me, item, f"step {i}")
                    g.set_transform(me, item, xyz=(0.0, i, 0.0))
                g.set_transform("world", me, xyz=(w, i, 0.0))
                if i % 4 == 0:
                    g.remove_node(item)        # cascades: its edges go too
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(w,), name=f"rel-writer-{w}")
               for w in range(WRITERS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(60)
    assert not any(t.is_alive() for t in threads)
    assert errors == []

    g._check_invariants()
    assert mirror.to_dict() == g.to_dict()
    seqs = [e.seq for e in everything]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # every change once, in order
    assert [e.seq for e in texts] == sorted(e.seq for e in texts)
    for w in range(WRITERS):
        mine = [int(e.edge.content.split()[1]) for e in texts
                if e.action == "added" and e.edge.source == f"w{w}"]
        assert mine == list(range(STEPS))
        moves = [e.edge.content.xyz[1] for e in everything
                 if e.kind == "transform" and e.edge.source == "world"
                 and e.edge.target == f"w{w}" and e.action != "removed"]
        assert moves == sorted(moves)
    assert len(g.nodes("item")) == WRITERS * (STEPS - len(range(0, STEPS, 4)))
    assert reads


def test_the_attention_system_started_and_stopped_repeatedly_while_the_graph_changes(rig):
    r = rig()
    graph = Graph()
    graph.add_node("robot", "robot")
    things = [("cup", "object", (1.0, 0.3, 0.2)), ("t1", "table", (1.0, -0.2, 0.0)),
              ("bob", "person", (2.0, 1.0, 0.0))]
    for name, kind, xyz in things:
        graph.add_node(name, kind)
        graph.set_transform("robot", name, xyz=xyz)
    graph.add_edge("robot", "cup", "want_see")
    stop = threading.Event()
    errors: list[BaseException] = []

    def churn(seed: int) -> None:
        rng = random.Random(seed)
        try:
            while not stop.is_set():
                name, _, xyz = rng.choice(things)
                if rng.random() < 0.5:
                    if not graph.has_edge("robot", name, "want_see"):
                        graph.add_edge("robot", name, "want_see")
                    elif rng.random() < 0.5:
                        graph.remove_edge("robot", name, "want_see")
                else:
                    graph.set_transform("robot", name, xyz=(xyz[0], xyz[1] + rng.uniform(
                        -0.3, 0.3), xyz[2]))
                time.sleep(0.001)
        except kg.GraphError:
            pass  # a race between two churners on the same edge: the graph refused one
        except BaseException as exc:
            errors.append(exc)

    churners = [threading.Thread(target=churn, args=(i,), name=f"rel-churn-{i}")
                for i in range(2)]
    rng = random.Random(0)
    with Neck.connect(r.url, r.config, clock=r.clock) as neck:
        for t in churners:
            t.start()
        try:
            system = AttentionSystem(graph, neck)
            for _cycle in range(25):
                system.start()
                time.sleep(rng.uniform(0.0, 0.02))
                summary = system.stop()
                assert not system.running and summary is not None
                assert system.error is None, system.error
                assert not [t for t in threading.enumerate() if t.name == "attention-server"]
                assert not neck.state().moving          # stopped means at rest
        finally:
            stop.set()
            for t in churners:
                t.join(10)
    assert errors == []
    check_history(r.bus, r.config).assert_safe()
