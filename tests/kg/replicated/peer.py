"""A replica in its own process, driven by JSON lines on stdin (the multi-process tests).

Prints ``{"endpoint": ..., "replica": ...}`` on its first line, then answers one JSON
line per command::

    {"cmd": "random", "n": 334, "seed": 1}   n random mutations that change the graph
    {"cmd": "apply", "ops": [["add_node", "a", "x"], ...]}   each op; errors listed
    {"cmd": "dump"}                          {"graph", "digest", "stats", "peers"}
    {"cmd": "sync"}                          an anti-entropy round now
    {"cmd": "quit"}

Not a test module (no ``test_`` prefix): the tests start it with the interpreter.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))))

from kg import GraphError, mutations  # noqa: E402
from kg.replicated import ReplicatedGraph  # noqa: E402

NODES = [f"n{i}" for i in range(24)]


def canonical(graph) -> dict:
    d = graph.to_dict()
    return {"nodes": sorted(d["nodes"], key=json.dumps), "edges": sorted(d["edges"], key=json.dumps)}


def apply(graph, op: list) -> bool:
    """Apply ``[name, *args]``; True if it changed the graph (False: a no-op)."""
    name, args = op[0], op[1:]
    if name == "set_transform":
        m = mutations.set_transform(args[0], args[1], xyz=args[2])
    else:
        m = getattr(mutations, name)(*args)
    return bool(graph.apply(m))


def random_op(rng: random.Random, graph) -> list:
    present = [n.id for n in graph.nodes()]
    r = rng.random()
    if r < 0.25 or len(present) < 4:
        return ["add_node", rng.choice(NODES), rng.choice(["table", "table", "person"])]
    a, b = rng.sample(present, 2)
    if r < 0.32:
        return ["remove_node", a]
    if r < 0.55:
        return ["add_edge", a, b, rng.choice(["want_see", "is_at", "near"])]
    if r < 0.65:
        edges = graph.edges(kind="text")
        if edges:
            e = rng.choice(edges)
            return ["remove_edge", e.source, e.target, e.content]
    if r < 0.93:
        tfs = graph.edges(kind="transform")
        if tfs and rng.random() < 0.5:  # move an existing frame
            e = rng.choice(tfs)
            a, b = e.source, e.target
        return ["set_transform", a, b, [rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0]]
    tfs = graph.edges(kind="transform")
    if tfs:
        e = rng.choice(tfs)
        return ["remove_transform", e.source, e.target]
    return ["add_node", rng.choice(NODES), "table"]


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--name", default="test")
    ap.add_argument("--listen", action="append")
    ap.add_argument("--connect", action="append")
    ap.add_argument("--zenoh-config", default=None)
    ap.add_argument("--zenoh-json", default=None, help="a JSON object of zenoh config paths")
    ap.add_argument("--sync-interval", type=float, default=0.5)
    ap.add_argument("--join-timeout", type=float, default=3.0)
    args = ap.parse_args()
    zconf = args.zenoh_config or (json.loads(args.zenoh_json) if args.zenoh_json else None)
    listen = None if args.listen is None else [e for e in args.listen if e]
    graph = ReplicatedGraph(args.name, listen=listen, connect=args.connect, zenoh_config=zconf,
                            sync_interval=args.sync_interval, join_timeout=args.join_timeout)
    out = sys.stdout
    print(json.dumps({"endpoint": graph.endpoint, "replica": graph.replica_id}), file=out, flush=True)
    try:
        for line in sys.stdin:
            cmd = json.loads(line)
            kind = cmd["cmd"]
            if kind == "quit":
                break
            if kind == "random":
                rng = random.Random(cmd["seed"])
                done = refused = noop = 0
                kinds: dict[str, int] = {}
                while done < cmd["n"]:
                    op = random_op(rng, graph)
                    try:
                        if apply(graph, op):
                            done += 1
                            kinds[op[0]] = kinds.get(op[0], 0) + 1
                        else:
                            noop += 1
                    except GraphError:
                        refused += 1
                reply = {"applied": done, "refused": refused, "noop": noop, "kinds": kinds}
            elif kind == "apply":
                errors: list[str | None] = []
                for op in cmd["ops"]:
                    try:
                        apply(graph, op)
                        errors.append(None)
                    except GraphError as exc:
                        errors.append(type(exc).__name__)
                reply = {"errors": errors}
            elif kind == "dump":
                graph.check_replica()
                reply = {"graph": canonical(graph), "digest": graph.digest(), "stats": graph.stats,
                         "peers": graph.peers()}
            elif kind == "sync":
                reply = {"synced": graph.sync(5.0)}
            else:
                reply = {"error": f"unknown command {kind!r}"}
            print(json.dumps(reply), file=out, flush=True)
    finally:
        graph.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
