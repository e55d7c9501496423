"""Benchmark: does recording or the live view slow the attention loop? Same run, four ways.

A real-time run of the attention system (``AttentionSystem``, what ``neck run`` runs) on an
emulated head whose servos answer on the wall clock (``FakeBus`` on ``RealClock``), with
the scenario's clients, for ``--duration`` seconds each: without anything, with the
recorder (``--record``: the attention feed into a ``Recorder`` writing an MCAP file), with
the live view (``--view``: a ``LiveView`` drawing into an .rrd file sink, the same logging a
web or native viewer gets), and with both. For each: the loop's state reads per second
(every read is a sample the listeners get), cycles per second, the intervals between reads
(median, 99th percentile, max, ms), the messages written and what was dropped.

    python tools/bench_recording.py [--scenario NAME] [--duration S] [--json]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from attention.kinematics import HeadModel  # noqa: E402
from attention.trials.scenario_file import load_scenario, scenario_path  # noqa: E402
from tools.loop_rate import compare, emulated_neck, print_table, timed_run  # noqa: E402

MODES = ("bare", "record", "view", "record+view")


def one(scenario: Any, mode: str, duration: float, out_dir: Path, n: int) -> dict[str, Any]:
    from recording.attention_feed import AttentionFeed, SceneWatch, head_geometry

    cfg = scenario.head_config()
    recorder = view = None
    with emulated_neck(cfg, f"bench-recording-{os.getpid()}-{n}") as (neck, clock):
        graph = scenario.build_graph()
        sinks: list[Any] = []
        geometry = head_geometry(cfg)
        offset = time.time() - clock.now()
        if "record" in mode:
            from recording.recorder import Recorder

            recorder = Recorder(out_dir / f"{n}-{mode}.mcap", geometry=geometry,
                                stamp_offset_s=offset)
            sinks.append(recorder.record)
        if "view" in mode:
            from recording.live import LiveView
            from recording.rerun_view import open_stream

            view = LiveView(open_stream("file", path=out_dir / f"{n}-{mode}.rrd"), geometry,
                            stamp_offset_s=offset)
            sinks.append(view.put)
        listeners: list[Any] = []
        hooks: list[Any] = []
        if sinks:
            def put(record: Any) -> None:
                for sink in sinks:
                    sink(record)

            listeners.append(AttentionFeed(sinks, HeadModel.from_config(cfg).in_fovea))
            hooks.append(SceneWatch(graph, scenario.robot, put))
        row = timed_run(scenario, graph, neck, clock, duration, listeners, hooks)
    written, dropped = 0, 0
    if recorder is not None:
        stats = recorder.close()
        written += sum(stats.messages.values())
        dropped += stats.dropped_total
    view_dropped = view.close().dropped_total if view is not None else 0
    return {"mode": mode, **row, "messages_written": written, "recorder_dropped": dropped,
            "view_dropped": view_dropped}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="exp2_three_tables")
    ap.add_argument("--duration", type=float, default=10.0, help="seconds per mode")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    scenario = load_scenario(scenario_path(args.scenario))
    with tempfile.TemporaryDirectory() as tmp:
        rows = [one(scenario, mode, args.duration, Path(tmp), n)
                for n, mode in enumerate(MODES)]
    result = compare(args.scenario, args.duration, rows)
    if args.json:
        print(json.dumps(result))
        return 0
    print_table(result, f"{'written':>8} {'dropped':>8}",
                lambda r: f"{r['messages_written']:8d} "
                          f"{r['recorder_dropped'] + r['view_dropped']:8d}")
    return 0
    print(f"{args.scenario}, {args.duration:.0f} s real time per mode, load average "
          f"{result['load_avg'][0]:.1f} on {result['cpus']} cores")
    print(f"{'mode':<12} {'reads/s':>8} {'vs bare':>8} {'cycles/s':>9} {'gap p50':>8} "
          f"{'p99':>7} {'max':>7} {'written':>8} {'dropped':>8}")
    for r in rows:
        g = r["read_gap_ms"]
        print(f"{r['mode']:<12} {r['reads_per_s']:8.1f} {r['reads_vs_bare']:8.3f} "
              f"{r['cycles_per_s']:9.2f} {g['median']:7.1f}  {g['p99']:6.1f} {g['max']:7.1f} "
              f"{r['messages_written']:8d} {r['recorder_dropped'] + r['view_dropped']:8d}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
