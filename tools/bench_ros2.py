"""Benchmark: does publishing to ROS 2 slow the attention loop? Same run, three ways.

A real-time run of the attention system (``AttentionSystem``, what ``neck run`` runs) on an
emulated head whose servos answer on the wall clock (``FakeBus`` on ``RealClock``), for
``--duration`` seconds each: without ROS 2 (``bare``); with ``--ros2`` as ``neck run``
wires it (``neck_cli.ros2_opts.head_on_ros2`` on a ``Ros2Node``: the head's topics from
the attention feed, the scene watch and the graph's frames, the graph on
``graph_update``) connected to a Zenoh router in another process, with an observer in a
third process subscribed to every topic (``ros2``); and with ``--ros2`` pointed at a
router that is not there (``ros2-absent``: the ROS side never answers). For each: the
loop's state reads per second, cycles per second, the intervals between reads (median,
99th percentile, max, ms), messages sent, records dropped, samples the observer received.

    python tools/bench_ros2.py [--scenario NAME] [--duration S] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

MODES = ("bare", "ros2", "ros2-absent")


def _zenoh_process(role: str, port: int) -> None:
    """``--serve router|observer PORT``: the other processes of the ``ros2`` mode. The
    observer prints the number of samples it got when stdin closes."""
    import threading

    import zenoh

    conf = zenoh.Config()
    ep = f"tcp/127.0.0.1:{port}"
    for key, value in (("mode", "router" if role == "router" else "client"),
                       ("listen/endpoints", [ep] if role == "router" else []),
                       ("connect/endpoints", [] if role == "router" else [ep]),
                       ("scouting/multicast/enabled", False),
                       ("transport/shared_memory/enabled", False)):
        conf.insert_json5(key, json.dumps(value))
    session = zenoh.open(conf)
    count = [0]
    lock = threading.Lock()

    def got(sample: Any) -> None:
        with lock:
            count[0] += 1

    sub = session.declare_subscriber("0/**", got) if role == "observer" else None
    print("ready", flush=True)
    sys.stdin.read()
    if sub is not None:
        sub.undeclare()
    print(count[0], flush=True)
    session.close()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _start(role: str, port: int) -> subprocess.Popen:
    proc = subprocess.Popen([sys.executable, __file__, "--serve", role, str(port)],
                            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
    return proc


def _stop(proc: subprocess.Popen) -> str:
    out, _ = proc.communicate("", timeout=20)
    return out.strip()


def one(scenario: Any, mode: str, duration: float, n: int) -> dict[str, Any]:
    from tools.loop_rate import emulated_neck, timed_run

    cfg = scenario.head_config()
    port = _free_port()
    router = observer = None
    ros: Any = None
    stats: dict[str, Any] = {}
    try:
        if mode == "ros2":
            router = _start("router", port)
            observer = _start("observer", port)
        with emulated_neck(cfg, f"bench-ros2-{os.getpid()}-{n}") as (neck, clock):
            graph = scenario.build_graph()
            listeners: list[Any] = []
            hooks: list[Any] = []
            if mode != "bare":
                from neck_cli.ros2_opts import head_on_ros2
                from neck_ros2.node import Ros2Node

                ros = Ros2Node("neck", connect=[f"tcp/127.0.0.1:{port}"])
                if mode == "ros2":
                    ros.session.wait_open(10.0)
                # As neck run --ros2 wires it.
                listener, more = head_on_ros2(ros, cfg, graph, scenario.robot,
                                              time.time() - clock.now())
                listeners.append(listener)
                hooks.extend(more)
            row = timed_run(scenario, graph, neck, clock, duration, listeners, hooks)
        if ros is not None:
            stats = ros.close()
    finally:
        received = int(_stop(observer)) if observer is not None else 0
        if router is not None:
            _stop(router)
    topics = stats.get("topics", {})
    return {"mode": mode, **row,
            "messages_sent": sum(topics.get("sent", {}).values()),
            "records_dropped": sum(topics.get("dropped", {}).values()),
            "unsent": sum(topics.get("unsent", {}).values()),
            "observer_received": received, "connected": stats.get("connected")}


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--serve"]:
        _zenoh_process(argv[1], int(argv[2]))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="exp2_three_tables")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per mode")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    from attention.trials.scenario_file import load_scenario, scenario_path
    from tools.loop_rate import compare, print_table

    scenario = load_scenario(scenario_path(args.scenario))
    rows = [one(scenario, mode, args.duration, n) for n, mode in enumerate(MODES)]
    result = compare(args.scenario, args.duration, rows)
    if args.json:
        print(json.dumps(result))
        return 0
    print_table(result, f"{'sent':>7} {'dropped':>8} {'received':>9}",
                lambda r: f"{r['messages_sent']:7d} {r['records_dropped'] + r['unsent']:8d} "
                          f"{r['observer_received']:9d}")
    return 0
    print(f"{args.scenario}, {args.duration:.0f} s real time per mode, load average "
          f"{result['load_avg'][0]:.1f} on {result['cpus']} cores")
    print(f"{'mode':<12} {'reads/s':>8} {'vs bare':>8} {'cycles/s':>9} {'gap p50':>8} "
          f"{'p99':>7} {'max':>7} {'sent':>7} {'dropped':>8} {'received':>9}")
    for r in rows:
        g = r["read_gap_ms"]
        print(f"{r['mode']:<12} {r['reads_per_s']:8.1f} {r['reads_vs_bare']:8.3f} "
              f"{r['cycles_per_s']:9.2f} {g['median']:7.1f}  {g['p99']:6.1f} {g['max']:7.1f} "
              f"{r['messages_sent']:7d} {r['records_dropped'] + r['unsent']:8d} "
              f"{r['observer_received']:9d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
