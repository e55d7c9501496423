"""Replicas in separate processes on loopback: convergence, restart, partition.

Each replica is ``peer.py`` in its own interpreter with its own Zenoh session; the
test process only sends commands and compares dumps (and, for the partition, runs
the TCP relays the isolated replica's only links go through).
"""

from __future__ import annotations

import json
import time

from kg_replicas import converge, endpoint, free_port


def start_mesh(peers, n=3, *extra):
    ports = [free_port() for _ in range(n)]
    started = []
    for i, port in enumerate(ports):
        args = ["--listen", endpoint(port)]
        for p in ports[:i]:
            args += ["--connect", endpoint(p)]
        started.append(peers(*args, *extra))
    return started, ports


def test_1000_mixed_mutations_from_three_processes_converge(peers):
    mesh, _ = start_mesh(peers)
    t0 = time.monotonic()
    # All three at once: each command returns when its replica has made its changes.
    for i, p in enumerate(mesh):
        p.proc.stdin.write(json.dumps({"cmd": "random", "n": 334 if i else 332, "seed": i}) + "\n")
        p.proc.stdin.flush()
    replies = [p._line(60) for p in mesh]
    assert sum(r["applied"] for r in replies) == 1000
    dumps = converge(mesh)
    elapsed = time.monotonic() - t0
    graphs = [d["graph"] for d in dumps]
    assert graphs[0] == graphs[1] == graphs[2]
    for r in replies:  # every replica made every kind of change
        assert set(r["kinds"]) == {"add_node", "remove_node", "add_edge", "remove_edge",
                                   "set_transform", "remove_transform"}
    assert elapsed < 20
    for d, r in zip(dumps, replies):  # every change went out as one message
        assert d["stats"]["puts"] == r["applied"]


def test_a_killed_replica_restarts_and_catches_up(peers):
    (a, b, c), ports = start_mesh(peers)
    a.send(cmd="random", n=100, seed=1)
    converge([a, b, c])
    c.kill()
    a.send(cmd="random", n=100, seed=2)
    b.send(cmd="random", n=100, seed=3)
    # A new process, a new replica id: it joins with the state of its peers.
    c2 = peers("--listen", endpoint(free_port()), "--connect", endpoint(ports[0]),
               "--connect", endpoint(ports[1]))
    dumps = converge([a, b, c2], timeout=10)
    assert dumps[0]["graph"] == dumps[2]["graph"]
    assert len(dumps[2]["graph"]["nodes"]) > 0


PARTITION_SETUP = [
    ["add_node", "robot", "robot"], ["add_node", "t1", "table"], ["add_node", "t2", "table"],
    ["add_node", "t3", "table"], ["add_node", "cup", "object"],
    ["set_transform", "robot", "t1", [1.0, 0.0, 0.0]], ["set_transform", "robot", "t2", [1.0, 1.0, 0.0]],
    ["set_transform", "robot", "t3", [1.0, -1.0, 0.0]], ["set_transform", "robot", "cup", [0.5, 0.0, 0.0]],
    ["add_edge", "robot", "t1", "want_see"], ["add_edge", "robot", "t2", "want_see"],
]


def test_a_partition_heals_with_the_documented_outcome(peers, relay):
    pa, pb = free_port(), free_port()
    fast_retry = json.dumps({"connect/retry": {"period_init_ms": 100, "period_max_ms": 200,
                                               "period_increase_factor": 1.0},
                             "scouting/gossip/enabled": False})
    a = peers("--listen", endpoint(pa))
    b = peers("--listen", endpoint(pb), "--connect", endpoint(pa))
    ra, rb = relay(pa), relay(pb)
    # c listens nowhere and does not gossip: its only links go through the relays.
    c = peers("--listen", "", "--connect", endpoint(ra.port), "--connect", endpoint(rb.port),
              "--zenoh-json", fast_retry)
    a.send(cmd="apply", ops=PARTITION_SETUP)
    converge([a, b, c])

    ra.cut()
    rb.cut()
    time.sleep(0.3)
    assert a.send(cmd="apply", ops=[
        ["remove_edge", "robot", "t1", "want_see"],            # c still has it
        ["add_edge", "robot", "t3", "want_see"],
        ["add_edge", "t2", "t2", "need_check"],                # c removes t2 meanwhile
        ["set_transform", "robot", "t3", [2.0, 0.0, 0.0]],
        ["add_node", "box", "object"],
    ])["errors"] == [None] * 5
    time.sleep(0.01)  # c's changes are later (HLC) than a's
    assert c.send(cmd="apply", ops=[
        ["remove_node", "t2"],
        ["set_transform", "robot", "t3", [3.0, 0.0, 0.0]],     # set twice: the later wins
        ["add_edge", "robot", "cup", "want_see"],
        ["add_node", "box", "table"],                          # type conflict: a's came first
        ["add_edge", "box", "box", "need_check"],              # made on the losing add
    ])["errors"] == [None] * 5
    cut = c.dump()["graph"]
    assert {"source": "robot", "target": "t1", "content": "want_see"} in cut["edges"]
    assert {"source": "robot", "target": "t3", "content": "want_see"} not in cut["edges"]

    ra.restore()
    rb.restore()
    dumps = converge([a, b, c], timeout=15)
    g = dumps[0]["graph"]
    assert g == dumps[2]["graph"]
    nodes = {n["id"]: n["type"] for n in g["nodes"]}
    text = {(e["source"], e["target"], e["content"]) for e in g["edges"] if "content" in e}
    tfs = {(e["source"], e["target"]): e["xyz"] for e in g["edges"] if "xyz" in e}
    assert nodes == {"robot": "robot", "t1": "table", "t3": "table", "cup": "object", "box": "object"}
    assert text == {("robot", "t3", "want_see"), ("robot", "cup", "want_see")}
    assert tfs == {("robot", "t1"): [1.0, 0.0, 0.0], ("robot", "t3"): [3.0, 0.0, 0.0],
                   ("robot", "cup"): [0.5, 0.0, 0.0]}
