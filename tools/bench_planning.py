#!/usr/bin/env python3
"""Benchmark of attention.planning: planning time, incremental re-planning, table scenes.

Prints readable numbers, or one JSON object with --json. Numbers:
* full planning time (fixations + tour, a fresh CoveragePlanner.update) for 10, 30, 60 and
  200 random points in a realistic pan/tilt box, with fixations, cycle time, lower bound;
* an incremental re-plan after one point is added / removed with 60 points, against a full
  rebuild of the same points measured in the same run (the aim: under 5 ms);
* the paper's table scenes (1, 2, 3 tables): fixations, cycle time, the coverage tour's
  largest gap (cycle - dwell) and the lower bound, centred fixations and with slack = 1.
Timings are wall clock on a shared machine: compare medians and minima, not maxima.

Scene model: fovea 29 x 22.5 deg full width (the central half of a 58 x 45 deg camera, as a
BoxFovea), v = 2 rad/s and a = 8 rad/s^2 on both joints, dwell 1 s; for the tables a simple
pan/tilt = atan2 of the direction from the camera at (0.18, 0, 1.1) m.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np  # noqa: E402

from attention.planning import BoxFovea, CoveragePlanner, ProfileMetric, lower_bound  # noqa: E402

METRIC = ProfileMetric(2.0, 8.0, 2.0, 8.0)
FOVEA = BoxFovea.from_camera(58.0, 45.0, 0.5)
DWELL = 1.0
LIMITS = ((-1.6, 1.6), (-1.0, 0.3))
CAMERA = np.array([0.18, 0.0, 1.1])
TABLES = [(1.0, 0.0, 0.0), (1.5, 2.0, 0.0), (1.5, -2.0, 0.0)]
TABLE_POINTS = ([(0.5, 0.15, 0.75), (0.5, -0.15, 0.75), (0.0, 0.15, 0.75),
                 (0.0, -0.15, 0.75), (-0.5, 0.15, 0.75), (-0.5, -0.15, 0.75)]
                + [(0.4, 0.6, 1.0), (0.4, -0.6, 1.0), (-0.4, 0.6, 1.0), (-0.4, -0.6, 1.0)])


def random_scene(n: int, rng) -> np.ndarray:
    return np.column_stack([rng.uniform(-1.6, 1.6, n), rng.uniform(-1.0, 0.3, n)])


def ms(seconds: float) -> float:
    return round(1000.0 * seconds, 3)


def timed(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, times


def bench_full(sizes, repeat: int, seed: int):
    rows = []
    rng = np.random.default_rng(seed)
    for n in sizes:
        targets = random_scene(n, rng)
        ids = [f"p.r.{i}" for i in range(n)]

        def plan(ids=ids, targets=targets):
            return CoveragePlanner(METRIC, DWELL, fovea=FOVEA, limits=LIMITS).update(ids, targets)

        p, times = timed(plan, repeat if n <= 60 else max(1, repeat // 3))
        t0 = time.perf_counter()
        lb = lower_bound(targets, FOVEA.half_extents(targets), METRIC, DWELL)
        lb_time = time.perf_counter() - t0
        assert p is not None and lb is not None, "a static scene has a plan and a bound"
        rows.append({"points": n, "fixations": len(p.fixations),
                     "plan_ms_median": ms(statistics.median(times)), "plan_ms_min": ms(min(times)),
                     "plan_ms_max": ms(max(times)),
                     "cycle_s": round(p.cycle_time_s, 3), "max_gap_s": round(p.max_gap_s, 3),
                     "lower_bound_s": round(lb.seconds, 3),
                     "ratio": round(p.max_gap_s / lb.seconds, 3) if lb.seconds else None,
                     "bound_ms": ms(lb_time)})
    return rows


def bench_incremental(n: int, trials: int, seed: int):
    rng = np.random.default_rng(seed)
    targets = random_scene(n, rng)
    ids = [f"p.r.{i}" for i in range(n)]
    planner = CoveragePlanner(METRIC, DWELL, fovea=FOVEA, limits=LIMITS)
    planner.update(ids, targets)
    add, remove, rebuild = [], [], []
    cycles = []
    for t in range(trials):
        new = random_scene(1, rng)
        ids2, t2 = ids + [f"p.new.{t}"], np.vstack([targets, new])
        t0 = time.perf_counter()
        planner.update(ids2, t2)
        add.append(time.perf_counter() - t0)
        assert planner.plan is not None
        repaired = planner.plan.cycle_time_s
        t0 = time.perf_counter()
        fresh = CoveragePlanner(METRIC, DWELL, fovea=FOVEA, limits=LIMITS).update(ids2, t2)
        assert fresh is not None
        rebuild.append(time.perf_counter() - t0)
        cycles.append(repaired / fresh.cycle_time_s)
        drop = int(rng.integers(n))
        keep = [i for i in range(n + 1) if i != drop]
        ids, targets = [ids2[i] for i in keep], t2[keep]
        t0 = time.perf_counter()
        planner.update(ids, targets)
        remove.append(time.perf_counter() - t0)
    return {"points": n, "trials": trials,
            "add_ms_median": ms(statistics.median(add)), "add_ms_max": ms(max(add)),
            "remove_ms_median": ms(statistics.median(remove)),
            "remove_ms_max": ms(max(remove)),
            "rebuild_ms_median": ms(statistics.median(rebuild)),
            "rebuild_ms_min": ms(min(rebuild)),
            "repaired_over_rebuilt_cycle_median": round(statistics.median(cycles), 3),
            "repaired_over_rebuilt_cycle_max": round(max(cycles), 3),
            "fixations_after": len(planner.plan.fixations) if planner.plan else 0}


def table_targets(count: int) -> np.ndarray:
    pts = np.array([np.add(TABLES[t], p) for t in range(count) for p in TABLE_POINTS])
    d = pts - CAMERA
    return np.column_stack([np.arctan2(d[:, 1], d[:, 0]),
                            np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1]))])


def bench_tables():
    rows = []
    for count in (1, 2, 3):
        targets = table_targets(count)
        ids = [f"table.t{t + 1}.{k}" for t in range(count) for k in range(10)]
        (plan, times) = timed(lambda ids=ids, targets=targets: CoveragePlanner(METRIC, DWELL, fovea=FOVEA)
                              .update(ids, targets), 5)
        slid = CoveragePlanner(METRIC, DWELL, fovea=FOVEA, slack=1.0).update(ids, targets)
        lb = lower_bound(targets, FOVEA.half_extents(targets), METRIC, DWELL)
        assert plan is not None and slid is not None and lb is not None, \
            "a static scene has a plan and a bound"
        rows.append({"tables": count, "points": len(ids), "fixations": len(plan.fixations),
                     "cycle_s": round(plan.cycle_time_s, 3),
                     "max_gap_s": round(plan.max_gap_s, 3),
                     "lower_bound_s": round(lb.seconds, 3),
                     "bound_argument": lb.argument, "bound_witness": len(lb.witness),
                     "cover_lb": lb.cover_lb,
                     "ratio": round(plan.max_gap_s / lb.seconds, 3) if lb.seconds else None,
                     "max_gap_slack1_s": round(slid.max_gap_s, 3),
                     "ratio_slack1": round(slid.max_gap_s / lb.seconds, 3) if lb.seconds else None,
                     "plan_ms_median": ms(statistics.median(times))})
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--repeat", type=int, default=9, help="repetitions of each full plan")
    ap.add_argument("--trials", type=int, default=60, help="incremental add/remove trials")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    result = {
        "model": {"fovea_deg": [round(math.degrees(2 * FOVEA.half_pan), 2),
                                round(math.degrees(2 * FOVEA.half_tilt), 2)],
                  "v_rad_s": 2.0, "a_rad_s2": 8.0, "dwell_s": DWELL,
                  "box": {"pan": LIMITS[0], "tilt": LIMITS[1]}},
        "full": bench_full((10, 30, 60, 200), args.repeat, args.seed),
        "incremental": bench_incremental(60, args.trials, args.seed + 1),
        "tables": bench_tables(),
    }
    if args.json:
        print(json.dumps(result))
        return 0
    m = result["model"]
    print(f"model: fovea {m['fovea_deg'][0]} x {m['fovea_deg'][1]} deg, v 2 rad/s, "
          f"a 8 rad/s^2, dwell {DWELL} s")
    print("\nfull planning (fixations + tour), random points in pan +-1.6, tilt -1.0..0.3:")
    print(f"{'points':>7} {'fix':>4} {'plan ms':>9} {'min ms':>8} {'max ms':>8} {'cycle s':>8} "
          f"{'gap s':>7} {'bound s':>8} {'ratio':>6} {'bound ms':>9}")
    for r in result["full"]:
        print(f"{r['points']:>7} {r['fixations']:>4} {r['plan_ms_median']:>9.2f} "
              f"{r['plan_ms_min']:>8.2f} {r['plan_ms_max']:>8.2f} {r['cycle_s']:>8.2f} "
              f"{r['max_gap_s']:>7.2f} "
              f"{r['lower_bound_s']:>8.2f} {r['ratio'] or 0:>6.2f} {r['bound_ms']:>9.2f}")
    r = result["incremental"]
    print(f"\nincremental re-plan, {r['points']} points, {r['trials']} trials:")
    print(f"  add one point:    median {r['add_ms_median']:.3f} ms, max {r['add_ms_max']:.3f} ms")
    print(f"  remove one point: median {r['remove_ms_median']:.3f} ms, "
          f"max {r['remove_ms_max']:.3f} ms")
    print(f"  full rebuild:     median {r['rebuild_ms_median']:.3f} ms, "
          f"min {r['rebuild_ms_min']:.3f} ms (baseline)")
    print(f"  repaired / rebuilt cycle time: median {r['repaired_over_rebuilt_cycle_median']}, "
          f"max {r['repaired_over_rebuilt_cycle_max']}")
    print("\npaper's table scenes (camera at (0.18, 0, 1.1) m):")
    print(f"{'tables':>7} {'points':>7} {'fix':>4} {'cycle s':>8} {'gap s':>7} {'bound s':>8} "
          f"{'ratio':>6} {'argument':>9} {'plan ms':>8}   slack=1: {'gap s':>6} {'ratio':>6}")
    for r in result["tables"]:
        print(f"{r['tables']:>7} {r['points']:>7} {r['fixations']:>4} {r['cycle_s']:>8.2f} "
              f"{r['max_gap_s']:>7.2f} {r['lower_bound_s']:>8.2f} {r['ratio'] or 0:>6.2f} "
              f"{r['bound_argument']:>9} {r['plan_ms_median']:>8.2f}            "
              f"{r['max_gap_slack1_s']:>6.2f} {r['ratio_slack1'] or 0:>6.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
