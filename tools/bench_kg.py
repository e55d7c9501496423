"""Benchmark of the knowledge graph: time per mutation and per transform() lookup.

Builds a graph of --nodes nodes and --edges edges: a frame tree over every node (a
4-ary tree plus one --deep-link chain hanging from the root) and text edges between
random pairs for the rest. Then measures, on that graph:

* mutations: add_edge, remove_edge, set_transform updating an existing edge (with
  no subscriber and with a few filtered ones, as attention clients have), remove_node
  of a node with its edges;
* transform() lookups: short chains (2 and 3 links) with a warm cache and right after
  an update of the top edge of the chain (which invalidates both ends), and the deep
  chain the same two ways;
* the baseline: the same lookups on a graph built with frame_cache=False, which
  composes the chain on every call.

    python tools/bench_kg.py            # readable table
    python tools/bench_kg.py --json     # one JSON object

Numbers are microseconds per operation (mean over a loop; for single timed calls,
the median and 99th percentile are given too).
"""

from __future__ import annotations

import argparse
import gc
import json
import platform
import random
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

import kg  # noqa: E402

CONTENTS = ["want_see", "is_at", "is_near", "need_check", "sees", "part_of", "holds", "knows"]
FANOUT = 4


def build(n_nodes: int, n_edges: int, deep: int, seed: int, **graph_kw: Any) -> tuple[kg.Graph, dict[str, float]]:
    rng = random.Random(seed)
    g = kg.Graph(**graph_kw)
    timings: dict[str, float] = {}
    ids = [f"n{i}" for i in range(n_nodes)]
    chain = ids[n_nodes - deep:]
    tree = ids[: n_nodes - deep]

    t0 = time.perf_counter()
    for i, node_id in enumerate(ids):
        g.add_node(node_id, "chain" if i >= n_nodes - deep else ("robot" if i == 0 else rng.choice(["table", "person", "object"])))
    timings["add_node"] = (time.perf_counter() - t0) / n_nodes

    t0 = time.perf_counter()
    for i in range(1, len(tree)):
        g.set_transform(tree[(i - 1) // FANOUT], tree[i], xyz=(rng.uniform(-2, 2), rng.uniform(-2, 2), 0.1),
                        rpy=(0.0, 0.0, rng.uniform(-3, 3)))
    previous = tree[0]
    for node_id in chain:
        g.set_transform(previous, node_id, xyz=(0.1, 0.0, 0.01), rpy=(0.01, 0.02, 0.03))
        previous = node_id
    n_transforms = n_nodes - 1
    timings["set_transform_add"] = (time.perf_counter() - t0) / n_transforms

    t0 = time.perf_counter()
    n_text = n_edges - n_transforms
    added = 0
    while added < n_text:
        s, t = rng.choice(ids), rng.choice(ids)
        if not g.has_edge(s, t, c := rng.choice(CONTENTS)):
            g.add_edge(s, t, c)
            added += 1
    timings["add_edge_build"] = (time.perf_counter() - t0) / max(n_text, 1)
    return g, timings


def per_call(fn: Callable[[], Any], n: int) -> float:
    """Mean microseconds per call over a tight loop."""
    gc.disable()
    try:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        return (time.perf_counter() - t0) / n * 1e6
    finally:
        gc.enable()


def single_calls(prepare: Callable[[int], Any], fn: Callable[[], Any], n: int) -> dict[str, float]:
    """Time ``fn`` alone, ``n`` times, each after an untimed ``prepare(i)``."""
    samples = []
    clock = time.perf_counter_ns
    gc.disable()
    try:
        for i in range(n):
            prepare(i)
            t0 = clock()
            fn()
            samples.append((clock() - t0) / 1000)
    finally:
        gc.enable()
    samples.sort()
    return {"mean": statistics.fmean(samples), "median": samples[len(samples) // 2],
            "p99": samples[min(len(samples) - 1, int(len(samples) * 0.99))]}


def run(n_nodes: int, n_edges: int, deep: int, repeat: int, seed: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    g, build_timings = build(n_nodes, n_edges, deep, seed)
    build_s = time.perf_counter() - t0
    assert len(g.nodes()) == n_nodes and len(g.edges()) == n_edges
    results: dict[str, Any] = {
        "graph": {"nodes": n_nodes, "edges": n_edges, "transforms": len(g.edges(kind="transform")),
                  "deep_chain_links": deep},
    }
    t0 = time.perf_counter()
    baseline = kg.Graph(frame_cache=False)
    kg.graph_from_dict(g.to_dict(), baseline)
    load_s = time.perf_counter() - t0

    tree_size = n_nodes - deep
    # A leaf of the 4-ary tree, its sibling, its parent's sibling: 2- and 3-link chains.
    leaf = tree_size - 1
    parent = (leaf - 1) // FANOUT
    grandparent = (parent - 1) // FANOUT
    sibling = leaf - 1 if (leaf - 1 - 1) // FANOUT == parent else leaf + 1
    uncle = next(i for i in range(1, tree_size) if (i - 1) // FANOUT == grandparent and i != parent)
    short2 = (f"n{leaf}", f"n{sibling}")  # leaf -> parent -> sibling
    short3 = (f"n{leaf}", f"n{uncle}")  # leaf -> parent -> grandparent -> uncle
    assert len(g.frame_path(*short2)) == 3 and len(g.frame_path(*short3)) == 4
    deep_pair = (f"n{n_nodes - 1}", "n0")  # the end of the chain to the root
    assert len(g.frame_path(*deep_pair)) == deep + 1

    results["graph"]["short_chains"] = [short2, short3]
    m = {}  # mutations

    # add_edge / remove_edge of new text edges between random existing nodes.
    rng = random.Random(seed + 1)
    pairs: list[tuple[str, str]] = []
    while len(pairs) < repeat:
        s, t = f"n{rng.randrange(n_nodes)}", f"n{rng.randrange(n_nodes)}"
        if not g.has_edge(s, t, "bench"):
            pairs.append((s, t))
    it = iter(pairs)
    m["add_edge"] = per_call(lambda: g.add_edge(*next(it), "bench"), repeat)
    it = iter(pairs)
    m["remove_edge"] = per_call(lambda: g.remove_edge(*next(it), "bench"), repeat)

    # set_transform updating an existing edge (a frame that moves each cycle).
    counter = iter(range(10**9))
    moving = (f"n{parent}", f"n{leaf}")
    m["set_transform_update"] = per_call(
        lambda: g.set_transform(*moving, xyz=(next(counter) * 1e-6, 0.0, 0.0), rpy=(0.0, 0.0, 0.1)), repeat)
    handles = [g.subscribe(lambda e: None, kind="text", content="want_see", source_type="robot"),
               g.subscribe(lambda e: None, kind="transform", target="n1"),
               g.subscribe(lambda e: None, kind="node", type="person")]
    m["set_transform_update_3_subscribers"] = per_call(
        lambda: g.set_transform(*moving, xyz=(next(counter) * 1e-6, 0.0, 0.0), rpy=(0.0, 0.0, 0.1)), repeat)
    for h in handles:
        h.unsubscribe()

    # remove_node of random text-only nodes' worth of edges: take random tree leaves.
    picks = rng.sample(range(tree_size // 2, tree_size - 2), min(repeat // 10, tree_size // 4))
    victims = [f"n{i}" for i in picks if f"n{i}" not in short2 + short3 + moving]
    degree = statistics.fmean(len(g.edges(source=v)) + len(g.edges(target=v)) for v in victims)
    names = iter(victims)
    m["remove_node"] = per_call(lambda: g.remove_node(next(names)), len(victims))
    m["remove_node_mean_edges"] = degree
    results["mutations_us"] = m

    lookups: dict[str, Any] = {}
    top_of = {  # the edge whose update invalidates both ends of each chain
        "short_2_links": (f"n{grandparent}", f"n{parent}"),
        "short_3_links": (f"n{(grandparent - 1) // FANOUT}", f"n{grandparent}"),
        "deep": ("n0", f"n{n_nodes - deep}"),
    }
    for name, pair in (("short_2_links", short2), ("short_3_links", short3), ("deep", deep_pair)):
        edge = top_of[name]
        pose = g.get_transform(*edge)
        for graph, label in ((g, "cached"), (baseline, "uncached_baseline")):
            graph.transform(*pair)  # warm

            def lookup(graph: kg.Graph = graph, pair: tuple[str, str] = pair) -> np.ndarray:
                return graph.transform(*pair)

            lookups[f"{name}.{label}"] = per_call(lookup, repeat * 5)

        def move(i: int, graph: kg.Graph = g, edge: tuple[str, str] = edge,
                 pose: kg.Pose = pose) -> None:
            graph.set_transform(*edge, xyz=(pose.xyz[0] + (i % 2) * 1e-3, *pose.xyz[1:]), rpy=pose.rpy)

        def lookup_cached(pair: tuple[str, str] = pair) -> np.ndarray:
            return g.transform(*pair)

        lookups[f"{name}.after_update"] = single_calls(move, lookup_cached, repeat)
        baseline.set_transform(*edge, pose=g.get_transform(*edge))
    results["transform_us"] = lookups

    # A check, not a timing: after all this traffic the cache still agrees with the
    # composed chains (the baseline was given the same final poses).
    baseline.set_transform(*moving, pose=g.get_transform(*moving))
    for pair in (short2, short3, deep_pair, (f"n{leaf}", deep_pair[0])):
        np.testing.assert_allclose(g.transform(*pair), baseline.transform(*pair), atol=1e-9)

    # A control cycle as the attention server runs it: one frame moves (here the
    # parent of the leaf), then ten stimulus frames are looked up into the leaf.
    others = [f"n{i}" for i in rng.sample(range(1, tree_size), 40) if f"n{i}" in nodes_left(g)][:10]
    cycle_edge = top_of["short_2_links"]
    cycle_pose = g.get_transform(*cycle_edge)
    cycle: dict[str, float] = {}
    for graph, label in ((g, "cached"), (baseline, "uncached_baseline")):
        step = iter(range(10**9))

        def one_cycle(graph: kg.Graph = graph, step=step) -> None:
            graph.set_transform(*cycle_edge, xyz=(cycle_pose.xyz[0] + (next(step) % 2) * 1e-3, *cycle_pose.xyz[1:]),
                                rpy=cycle_pose.rpy)
            for frame in others:
                graph.transform(frame, short2[0])

        cycle[label] = per_call(one_cycle, repeat // 2)
    cycle["lookups_per_cycle"] = len(others)
    results["cycle_us"] = cycle
    results["build"] = {"total_s": build_s, "from_dict_uncached_s": load_s,
                        **{f"{k}_us": v * 1e6 for k, v in build_timings.items()}}
    results["environment"] = {"python": platform.python_version(), "numpy": np.__version__,
                              "machine": platform.machine(), "repeat": repeat, "seed": seed}
    return results


def nodes_left(g: kg.Graph) -> set[str]:
    return {n.id for n in g.nodes()}


def report(r: dict[str, Any]) -> str:
    lines = []
    gr, b = r["graph"], r["build"]
    lines.append(f"graph: {gr['nodes']} nodes, {gr['edges']} edges ({gr['transforms']} transforms, "
                 f"deep chain {gr['deep_chain_links']} links); built in {b['total_s']:.2f} s")
    lines.append(f"  build: add_node {b['add_node_us']:.1f} us, set_transform (new) {b['set_transform_add_us']:.1f} us, "
                 f"add_edge {b['add_edge_build_us']:.1f} us (incl. has_edge check)")
    lines.append("mutations (us per call):")
    for k, v in r["mutations_us"].items():
        if k == "remove_node_mean_edges":
            continue
        note = f"   ({r['mutations_us']['remove_node_mean_edges']:.1f} edges each)" if k == "remove_node" else ""
        lines.append(f"  {k:<36} {v:8.2f}{note}")
    lines.append("transform() lookups (us per call):")
    t = r["transform_us"]
    for name in ("short_2_links", "short_3_links", "deep"):
        label = name if name != "deep" else f"deep ({gr['deep_chain_links']} links)"
        after = t[f"{name}.after_update"]
        lines.append(f"  {label:<20} cached {t[name + '.cached']:7.2f}   after update: median {after['median']:7.2f} "
                     f"p99 {after['p99']:7.2f}   uncached baseline {t[name + '.uncached_baseline']:7.2f}")
    c = r["cycle_us"]
    lines.append(f"control cycle (1 set_transform + {c['lookups_per_cycle']} lookups through the moved frame): "
                 f"cached {c['cached']:.1f} us, uncached baseline {c['uncached_baseline']:.1f} us")
    e = r["environment"]
    lines.append(f"python {e['python']}, numpy {e['numpy']}, {e['machine']}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--nodes", type=int, default=10_000)
    parser.add_argument("--edges", type=int, default=50_000)
    parser.add_argument("--deep", type=int, default=100, help="links in the deep chain")
    parser.add_argument("--repeat", type=int, default=2000, help="operations per measurement")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    if args.edges < args.nodes - 1 or args.deep >= args.nodes // 2:
        parser.error("need edges >= nodes - 1 (the frame tree) and deep < nodes / 2")
    results = run(args.nodes, args.edges, args.deep, args.repeat, args.seed)
    print(json.dumps(results) if args.json else report(results))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
