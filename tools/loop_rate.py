"""The loop-rate measurement of the benchmarks that ask whether something off the loop slows
it (``bench_recording.py``, ``bench_ros2.py``).

A real-time run of the attention system on an emulated head whose servos answer on the wall
clock (``FakeBus`` on ``RealClock``); the wall-clock time at which each state read reaches
the listeners gives reads per second and the gaps between reads. Every mode of one
invocation is compared with its first (bare) run, so the machine's load cancels out.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from attention.server import ServerListener
from attention.system import AttentionSystem
from neck_driver.clock import RealClock
from neck_driver.fake import EmulatedServo, FakeBus, register_bus, unregister_bus
from neck_driver.neck import Neck

__all__ = ["emulated_neck", "timed_run", "compare", "print_table"]


class _Reads(ServerListener):
    """When each state read reached the listeners (wall clock)."""

    def __init__(self) -> None:
        self.times: list[float] = []

    def on_sample(self, t: float, state: Any, ids: Any, xyz: Any) -> None:
        self.times.append(time.perf_counter())


@contextmanager
def emulated_neck(cfg: Any, name: str) -> Iterator[tuple[Neck, RealClock]]:
    """A ``Neck`` on emulated servos registered as ``fake://NAME`` on the wall clock; closed
    and unregistered on leaving."""
    clock = RealClock()
    servos = [EmulatedServo(j.id, j.model, baud=cfg.bus.baud) for j in (cfg.pan, cfg.tilt)]
    register_bus(name, FakeBus(servos, clock=clock))
    try:
        neck = Neck.connect(f"fake://{name}", cfg, clock=clock)
        try:
            yield neck, clock
        finally:
            neck.close()
    finally:
        unregister_bus(name)


def timed_run(scenario: Any, graph: Any, neck: Neck, clock: RealClock, duration: float,
              listeners: Sequence[Any] = (), hooks: Sequence[Any] = ()) -> dict[str, Any]:
    """Run the ``paper`` policy for ``duration`` s; the loop's rates and read gaps (ms)."""
    reads = _Reads()
    system = AttentionSystem(graph, neck, scenario.head_config(), "paper", clock,
                             scenario=scenario, listeners=[reads, *listeners],
                             hooks=list(hooks), reporters=())
    wall0 = time.perf_counter()
    summary = system.run(duration)
    wall = time.perf_counter() - wall0
    gaps = np.diff(reads.times) * 1e3 if len(reads.times) > 1 else np.zeros(1)
    return {"wall_s": wall, "reads": len(reads.times),
            "reads_per_s": len(reads.times) / wall, "cycles_per_s": summary["cycles"] / wall,
            "read_gap_ms": {"median": float(np.median(gaps)),
                            "p99": float(np.percentile(gaps, 99)), "max": float(gaps.max())}}


def compare(scenario_name: str, duration: float, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The result of one invocation: each mode's reads per second against the first's."""
    base = rows[0]["reads_per_s"]
    for r in rows:
        r["reads_vs_bare"] = r["reads_per_s"] / base if base else None
    return {"scenario": scenario_name, "duration_s": duration, "cpus": os.cpu_count(),
            "load_avg": list(os.getloadavg()), "modes": rows}


def print_table(result: dict[str, Any], extra_head: str, extra: Any) -> None:
    """The result as a table; ``extra_head`` and ``extra(row)`` give the tool's own columns."""
    print(f"{result['scenario']}, {result['duration_s']:.0f} s real time per mode, load "
          f"average {result['load_avg'][0]:.1f} on {result['cpus']} cores")
    print(f"{'mode':<12} {'reads/s':>8} {'vs bare':>8} {'cycles/s':>9} {'gap p50':>8} "
          f"{'p99':>7} {'max':>7} {extra_head}")
    for r in result["modes"]:
        g = r["read_gap_ms"]
        print(f"{r['mode']:<12} {r['reads_per_s']:8.1f} {r['reads_vs_bare']:8.3f} "
              f"{r['cycles_per_s']:9.2f} {g['median']:7.1f}  {g['p99']:6.1f} {g['max']:7.1f} "
              f"{extra(r)}")
