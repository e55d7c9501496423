"""Benchmark of the replicated graph: three processes on loopback, and a late joiner.

Measures, with every replica in its own process (this script in ``--worker`` mode) and
Zenoh on 127.0.0.1:

* **1,000 changes visible everywhere**: three replicas apply their share of 1,000 mixed
  mutations (node and edge adds and removes, new and moved transforms; each one a real
  change) at the same wall-clock instant; the time until the last replica held the final
  graph (the last change any replica's subscriber saw, all digests equal).
* **messages per mutation**: Zenoh puts and received samples (and bytes) per mutation
  during that run, and the anti-entropy queries it cost.
* **late joiner**: one replica holds a 10,000-edge graph; a new process joins; the time
  its constructor took to fetch and merge the state (and until its digest matched), plus
  the process start-up, the state's size on the wire.
* **baselines** in the same run: the same 1,000 mutations applied to an in-process
  ``kg.Graph`` and to a detached ``ReplicatedGraph`` (the CRDT's cost without a network),
  and the 10,000-edge graph loaded from a dict into an in-process ``kg.Graph``.

    python tools/bench_replicated.py            # readable
    python tools/bench_replicated.py --json     # one JSON object
"""

from __future__ import annotations

import argparse
import json
import platform
import random
import selectors
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import kg  # noqa: E402
from kg import mutations  # noqa: E402

CONTENTS = ["want_see", "is_at", "near", "need_check"]


# -- workloads -----------------------------------------------------------------------------


def mixed_mutations(n: int, seed: int, prefix: str) -> list[dict[str, Any]]:
    """``n`` mutations that each change the graph, valid in this order, on ids of their own."""
    rng = random.Random(seed)
    g = kg.Graph()
    out: list[dict[str, Any]] = []
    counter = 0
    while len(out) < n:
        nodes = [x.id for x in g.nodes()]
        r = rng.random()
        if r < 0.2 or len(nodes) < 3:
            counter += 1
            m = mutations.add_node(f"{prefix}{counter}", rng.choice(["table", "person", "object"]))
        elif r < 0.25:
            m = mutations.remove_node(rng.choice(nodes))
        elif r < 0.5:
            s, t = rng.sample(nodes, 2)
            m = mutations.add_edge(s, t, rng.choice(CONTENTS))
        elif r < 0.6 and g.edges(kind="text"):
            e = rng.choice(g.edges(kind="text"))
            m = mutations.remove_edge(e.source, e.target, e.content)
        elif r < 0.95:
            tfs = g.edges(kind="transform")
            if tfs and rng.random() < 0.6:
                e = rng.choice(tfs)  # a frame that moves
                s, t = e.source, e.target
            else:
                s, t = rng.sample(nodes, 2)
            m = mutations.set_transform(s, t, xyz=[rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0])
        elif g.edges(kind="transform"):
            e = rng.choice(g.edges(kind="transform"))
            m = mutations.remove_transform(e.source, e.target)
        else:
            continue
        try:
            if g.apply(m):
                out.append(m)
        except kg.GraphError:
            pass  # e.g. a transform that would close a loop: not part of the workload
    return out


def big_graph(n_edges: int, seed: int) -> tuple[list[dict], list[dict]]:
    """Nodes and edges tables: a robot, n/5 objects placed in its frame, the rest text edges."""
    rng = random.Random(seed)
    n_objects = n_edges // 5
    nodes = [{"id": "robot", "type": "robot"}] + [{"id": f"o{i}", "type": "object"} for i in range(n_objects)]
    edges: list[dict] = [{"source": "robot", "target": f"o{i}", "xyz": [rng.uniform(0.5, 3), rng.uniform(-2, 2), 0.0]}
                         for i in range(n_objects)]
    seen = set()
    while len(edges) < n_edges:
        s, t, c = rng.randrange(n_objects), rng.randrange(n_objects), rng.choice(CONTENTS)
        if (s, t, c) not in seen:
            seen.add((s, t, c))
            edges.append({"source": f"o{s}", "target": f"o{t}", "content": c})
    return nodes, edges


# -- the worker process ------------------------------------------------------------------------


def worker(args: argparse.Namespace) -> int:
    from kg.replicated import ReplicatedGraph

    t0 = time.time()
    graph = ReplicatedGraph("bench", listen=args.listen or None, connect=args.connect or None,
                            sync_interval=args.sync_interval, join_timeout=10.0)
    join_s = time.time() - t0
    last = [time.time()]
    graph.subscribe(lambda e: last.__setitem__(0, time.time()))
    out = sys.stdout
    print(json.dumps({"endpoint": graph.endpoint, "replica": graph.replica_id, "join_s": join_s,
                      "digest": graph.digest(), "edges": len(graph.edges()), "joined_at": t0 + join_s}),
          file=out, flush=True)
    work: list[dict] = []
    try:
        for line in sys.stdin:
            cmd = json.loads(line)
            if cmd["cmd"] == "quit":
                break
            if cmd["cmd"] == "gen":
                work = mixed_mutations(cmd["n"], cmd["seed"], cmd["prefix"])
                reply: dict[str, Any] = {"generated": len(work)}
            elif cmd["cmd"] == "go":
                time.sleep(max(0.0, cmd["at"] - time.time()))
                start = time.perf_counter()
                for m in work:
                    graph.apply(m)
                reply = {"apply_s": time.perf_counter() - start}
            elif cmd["cmd"] == "build":
                nodes, edges = big_graph(cmd["edges"], cmd["seed"])
                kg.graph_from_entries(nodes, [], graph)
                for i in range(0, len(edges), 1000):  # a message per thousand edges
                    kg.graph_from_entries([], edges[i:i + 1000], graph)
                reply = {"edges": len(graph.edges())}
            elif cmd["cmd"] == "state":
                reply = {"digest": graph.digest(), "last_change": last[0], "stats": graph.stats,
                         "edges": len(graph.edges()), "nodes": len(graph.nodes())}
            else:
                reply = {"error": cmd["cmd"]}
            print(json.dumps(reply), file=out, flush=True)
    finally:
        graph.close()
    return 0


class Proc:
    def __init__(self, *args: str):
        self.started = time.time()
        self.p = subprocess.Popen([sys.executable, __file__, "--worker", *args], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, text=True, cwd=ROOT)
        assert self.p.stdin is not None and self.p.stdout is not None
        self.stdin, self.stdout = self.p.stdin, self.p.stdout
        self.hello = self.read(60)
        self.startup_s = time.time() - self.started

    def read(self, timeout: float = 120) -> dict:
        sel = selectors.DefaultSelector()
        sel.register(self.stdout, selectors.EVENT_READ)
        if not sel.select(timeout):
            raise TimeoutError("worker did not answer")
        line = self.stdout.readline()
        if not line:
            raise RuntimeError(f"worker exited with {self.p.wait()}")
        return json.loads(line)

    def send(self, **cmd: Any) -> None:
        self.stdin.write(json.dumps(cmd) + "\n")
        self.stdin.flush()

    def ask(self, **cmd: Any) -> dict:
        self.send(**cmd)
        return self.read()

    def close(self) -> None:
        try:
            self.send(cmd="quit")
            self.p.wait(10)
        except (BrokenPipeError, subprocess.TimeoutExpired):
            self.p.kill()
            self.p.wait()


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _converged(procs: list[Proc], timeout: float = 60.0) -> list[dict]:
    deadline = time.monotonic() + timeout
    while True:
        states = [p.ask(cmd="state") for p in procs]
        if len({s["digest"] for s in states}) == 1:
            time.sleep(0.2)  # and stays so: nothing was still in flight
            again = [p.ask(cmd="state") for p in procs]
            if [s["digest"] for s in again] == [s["digest"] for s in states]:
                return again
        if time.monotonic() > deadline:
            raise TimeoutError("replicas did not converge")
        time.sleep(0.02)


# -- the measurements --------------------------------------------------------------------------


def bench_mesh(n: int, seed: int, sync_interval: float) -> dict[str, Any]:
    ports = [_port() for _ in range(3)]
    procs: list[Proc] = []
    try:
        for i, port in enumerate(ports):
            args = ["--listen", f"tcp/127.0.0.1:{port}", "--sync-interval", str(sync_interval)]
            for other in ports[:i]:
                args += ["--connect", f"tcp/127.0.0.1:{other}"]
            procs.append(Proc(*args))
        shares = [n - 2 * (n // 3), n // 3, n // 3]
        for i, (p, k) in enumerate(zip(procs, shares)):
            assert p.ask(cmd="gen", n=k, seed=seed + i, prefix=f"w{i}_")["generated"] == k
        _converged(procs)
        before = [p.ask(cmd="state")["stats"] for p in procs]
        at = time.time() + 0.5
        for p in procs:
            p.send(cmd="go", at=at)
        applied = [p.read() for p in procs]
        states = _converged(procs)
        after = [s["stats"] for s in states]

        def total(key: str) -> int:
            return sum(a[key] - b[key] for a, b in zip(after, before))

        visible_s = max(s["last_change"] for s in states) - at
        return {
            "mutations": n,
            "replicas": 3,
            "visible_everywhere_s": visible_s,
            "apply_s_per_replica": [a["apply_s"] for a in applied],
            "puts_per_mutation": total("puts") / n,
            "samples_per_mutation": total("samples") / n,
            "put_bytes_per_mutation": total("put_bytes") / n,
            "anti_entropy_queries": total("queries"),
            "anti_entropy_repairs": total("repairs"),
            "final_edges": states[0]["edges"],
            "final_nodes": states[0]["nodes"],
        }
    finally:
        for p in procs:
            p.close()


def bench_late_joiner(n_edges: int, seed: int) -> dict[str, Any]:
    port = _port()
    a = Proc("--listen", f"tcp/127.0.0.1:{port}")
    joiner = None
    try:
        assert a.ask(cmd="build", edges=n_edges, seed=seed)["edges"] == n_edges
        target = a.ask(cmd="state")
        joiner = Proc("--listen", f"tcp/127.0.0.1:{_port()}", "--connect", f"tcp/127.0.0.1:{port}")
        hello = joiner.hello
        converged_s = hello["join_s"]
        if hello["digest"] != target["digest"]:
            state = _converged([a, joiner])[1]
            converged_s = state["last_change"] - (hello["joined_at"] - hello["join_s"])
        return {
            "edges": n_edges,
            "join_s": hello["join_s"],
            "converged_s": converged_s,
            "complete_at_join": hello["digest"] == target["digest"],
            "process_startup_s": joiner.startup_s - hello["join_s"],
            "fetched_bytes": joiner.ask(cmd="state")["stats"]["reply_bytes"],
        }
    finally:
        if joiner is not None:
            joiner.close()
        a.close()


def baselines(n: int, n_edges: int, seed: int) -> dict[str, Any]:
    from kg.replicated import ReplicatedGraph

    work = []
    for i, k in enumerate([n - 2 * (n // 3), n // 3, n // 3]):
        work += mixed_mutations(k, seed + i, f"w{i}_")
    out: dict[str, Any] = {"mutations": len(work), "edges": n_edges}
    makers: tuple[tuple[str, Callable[[], kg.Graph]], ...] = (
        ("graph_mutations_s", kg.Graph),
        ("detached_replica_mutations_s", lambda: ReplicatedGraph(detached=True)))
    for label, make in makers:
        g = make()
        t0 = time.perf_counter()
        for m in work:
            g.apply(m)
        out[label] = time.perf_counter() - t0
    nodes, edges = big_graph(n_edges, seed)
    data = {"schema": 1, "nodes": nodes, "edges": edges}
    t0 = time.perf_counter()
    kg.graph_from_dict(data, kg.Graph())
    out["graph_load_s"] = time.perf_counter() - t0
    src = ReplicatedGraph(detached=True)
    kg.graph_from_dict(data, src)
    message = src.state_message()
    t0 = time.perf_counter()
    ReplicatedGraph(detached=True).receive(message)
    out["detached_merge_s"] = time.perf_counter() - t0
    out["state_message_bytes"] = len(message)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--mutations", type=int, default=1000)
    ap.add_argument("--edges", type=int, default=10_000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--sync-interval", type=float, default=2.0)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--listen", action="append", default=[], help=argparse.SUPPRESS)
    ap.add_argument("--connect", action="append", default=[], help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker(args)
    result: dict[str, Any] = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "mesh": bench_mesh(args.mutations, args.seed, args.sync_interval),
        "late_joiner": bench_late_joiner(args.edges, args.seed),
        "baseline": baselines(args.mutations, args.edges, args.seed),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    m, j, b = result["mesh"], result["late_joiner"], result["baseline"]
    print(f"replicated graph, 3 processes on loopback (Python {result['python']}, {result['machine']})")
    print(f"  {m['mutations']} mixed mutations (split over 3 replicas) visible on every replica: "
          f"{m['visible_everywhere_s'] * 1e3:.1f} ms")
    print(f"    applying locally: {', '.join(f'{s * 1e3:.1f}' for s in m['apply_s_per_replica'])} ms per replica")
    print(f"  messages per mutation: {m['puts_per_mutation']:.2f} puts, {m['samples_per_mutation']:.2f} "
          f"samples received, {m['put_bytes_per_mutation']:.0f} bytes per put; "
          f"{m['anti_entropy_queries']} anti-entropy queries, {m['anti_entropy_repairs']} repairs")
    print(f"  late joiner on a {j['edges']}-edge graph: join {j['join_s'] * 1e3:.0f} ms "
          f"(converged {j['converged_s'] * 1e3:.0f} ms, complete at join: {j['complete_at_join']}), "
          f"{j['fetched_bytes'] / 1e6:.2f} MB fetched, process start-up {j['process_startup_s'] * 1e3:.0f} ms")
    print("  baseline, in one process:")
    print(f"    kg.Graph applying the same {b['mutations']} mutations: {b['graph_mutations_s'] * 1e3:.1f} ms; "
          f"a detached ReplicatedGraph: {b['detached_replica_mutations_s'] * 1e3:.1f} ms")
    print(f"    kg.Graph loading the {b['edges']}-edge graph: {b['graph_load_s'] * 1e3:.0f} ms; "
          f"a detached replica merging its state message: {b['detached_merge_s'] * 1e3:.0f} ms "
          f"({b['state_message_bytes'] / 1e6:.2f} MB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
