#!/usr/bin/env python3
"""Benchmark of the attention policies on the paper's scenes, and of the coverage policy's
planning time.

1. Every bundled scene with every policy (the whole stack on fake:// in simulated time, the
   trials of `neck demo`): max unattended time (seen and observed), mean epoch time, neck
   rotation, and the ratio of the max to the scene's lower bound (attention.trials.bounds).
   The issue's aims, checked on two and three tables: the coverage policy's max unattended
   time at most a third of the paper policy's, and within 1.5 x the lower bound.
2. Planning time of the coverage policy (`CoveragePolicy.select`: the planner's update and
   the next fixation, through the camera's exact fovea test) for 10, 30, 60 and 200 random
   points in front of the paper's head: the first plan (a full build), a steady selection
   (nothing changed), and a re-plan after one point is added or removed (incremental repair
   plus the choice of the cycle a newcomer joins). Aim: re-planning 60 points under 5 ms.
   Timings are wall clock on a shared machine: medians and maxima of many trials.

    python tools/bench_attention.py [--json] [--duration S] [--jobs N] [--trials N]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from attention.kinematics import HeadModel  # noqa: E402
from attention.movetime import MoveTimeModel  # noqa: E402
from attention.policies import Context, HeadState, PointView  # noqa: E402
from attention.policies.coverage import CoveragePolicy  # noqa: E402
from attention.trials.experiments import POLICIES, SCENES, run_grid, table_rows  # noqa: E402
from attention.trials.scenario_file import bundled_scenarios, load_scenario  # noqa: E402

SIZES = (10, 30, 60, 200)


def ms(seconds: float) -> float:
    return round(1000.0 * seconds, 3)


def scenes(duration: float | None, jobs: int) -> dict:
    results = run_grid(SCENES, POLICIES, duration=duration, jobs=jobs)
    def rnd(v, digits=3):
        return None if v is None else round(v, digits)

    rows = []
    for r in table_rows(results):
        rows.append({"scene": r["scene"], "policy": r["policy"], "points": r["points"],
                     "max_seen_s": rnd(r["seen_max"]), "max_observed_s": rnd(r["observed_max"]),
                     "epoch_mean_s": rnd(r["epoch_mean_s"]),
                     "rotation_rad": rnd(r["rotation_rad"], 2),
                     "lower_bound_s": rnd(r["lower_bound_s"]),
                     "max_over_bound": rnd(r["max_over_bound"])})
    by = {(r["scene"], r["policy"]): r for r in rows}
    aims = {}
    for scene in ("exp2_two_tables", "exp2_three_tables"):
        c, p = by[(scene, "coverage")], by[(scene, "paper")]
        aims[scene] = {
            "coverage_over_paper": round(c["max_seen_s"] / p["max_seen_s"], 3),
            "third_of_paper": c["max_seen_s"] <= p["max_seen_s"] / 3.0,
            "coverage_over_bound": c["max_over_bound"],
            "within_1_5_bound": c["max_over_bound"] is not None and c["max_over_bound"] <= 1.5,
        }
    return {"duration_s": results["duration_s"], "wall_s": round(results["wall_s"], 2),
            "rows": rows, "aims": aims}


def _view(ids, xyz, head):
    aim = head.aim(xyz)
    n = len(ids)
    return PointView(ids=tuple(ids), seq=np.arange(n), epoch=np.zeros(n, dtype=int), xyz=xyz,
                     pan=aim.pan, tilt=aim.tilt, in_fovea=np.zeros(n, dtype=bool))


def random_points(n: int, rng, head) -> np.ndarray:
    """Points 0.8-3.5 m from the pan axis, within +-70 deg of straight ahead, 0.3-1.6 m high,
    all reachable."""
    out = np.zeros((0, 3))
    while len(out) < n:
        r = rng.uniform(0.8, 3.5, 4 * n)
        az = rng.uniform(-1.2, 1.2, 4 * n)
        p = np.column_stack([0.18 + r * np.cos(az), r * np.sin(az), rng.uniform(0.3, 1.6, 4 * n)])
        out = np.vstack([out, p[head.aim(p).reachable]])
    return out[:n]


def planning(trials: int, seed: int = 0) -> list[dict]:
    config = load_scenario(bundled_scenarios()["exp2_one_table"]).head_config()
    head, model = HeadModel.from_config(config), MoveTimeModel.from_config(config)
    rng = np.random.default_rng(seed)
    out = []
    for n in SIZES:
        first, steady, add, remove, fixations, cycle = [], [], [], [], [], []
        for trial in range(trials):
            xyz = random_points(n + 1, rng, head)
            ids = [f"p.{trial}.{k}" for k in range(n + 1)]
            ctx = Context(head, model, 1.0, 0.0)
            state = HeadState(0.0, 0.0)
            pol = CoveragePolicy()
            base = _view(ids[:n], xyz[:n], head)
            t0 = time.perf_counter()
            pol.select(base, state, ctx)
            first.append(time.perf_counter() - t0)
            fixations.append(len(pol.plan.fixations))
            cycle.append(pol.plan.cycle_time_s)
            ctx.now = 1.5
            t0 = time.perf_counter()
            pol.select(base, state, ctx)
            steady.append(time.perf_counter() - t0)
            ctx.now = 3.0
            grown = _view(ids, xyz, head)
            t0 = time.perf_counter()
            pol.select(grown, state, ctx)
            add.append(time.perf_counter() - t0)
            ctx.now = 4.5
            t0 = time.perf_counter()
            pol.select(_view(ids[1:], xyz[1:], head), state, ctx)
            remove.append(time.perf_counter() - t0)
        out.append({
            "points": n, "trials": trials,
            "fixations_median": statistics.median(fixations),
            "cycle_s_median": round(statistics.median(cycle), 3),
            "first_plan_ms": {"median": ms(statistics.median(first)), "max": ms(max(first))},
            "steady_select_ms": {"median": ms(statistics.median(steady)), "max": ms(max(steady))},
            "replan_add_ms": {"median": ms(statistics.median(add)), "max": ms(max(add))},
            "replan_remove_ms": {"median": ms(statistics.median(remove)), "max": ms(max(remove))},
        })
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds per trial (default: the scenarios' 120 s)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for the trials")
    ap.add_argument("--trials", type=int, default=30, help="planning trials per size")
    args = ap.parse_args()
    sc = scenes(args.duration, args.jobs)
    pl = planning(args.trials)
    p60 = next(p for p in pl if p["points"] == 60)
    replan60 = max(p60["replan_add_ms"]["median"], p60["replan_remove_ms"]["median"])
    result = {"scenes": sc, "planning": pl,
              "aims": dict(sc["aims"], replan_60_points={"median_ms": replan60,
                                                        "under_5_ms": replan60 < 5.0})}
    if args.json:
        print(json.dumps(result))
        return 0
    print(f"scenes: {sc['duration_s']:g} s trials, whole stack on fake:// "
          f"({sc['wall_s']:.1f} s wall)")
    print(f"  {'scene':<18} {'policy':<12} {'max seen':>9} {'max obs':>8} {'epoch':>7} "
          f"{'rotation':>9} {'bound':>7} {'max/bound':>9}")
    for r in sc["rows"]:
        ep = "-" if r["epoch_mean_s"] is None else f"{r['epoch_mean_s']:.2f}"
        lb = "-" if r["lower_bound_s"] is None else f"{r['lower_bound_s']:.2f}"
        rat = "-" if r["max_over_bound"] is None else f"{r['max_over_bound']:.2f}"
        print(f"  {r['scene']:<18} {r['policy']:<12} {r['max_seen_s']:9.2f} "
              f"{r['max_observed_s']:8.2f} {ep:>7} {r['rotation_rad']:9.1f} {lb:>7} {rat:>9}")
    print("aims (coverage, seen max):")
    for scene, a in sc["aims"].items():
        ratio = "-" if a["coverage_over_bound"] is None else f"{a['coverage_over_bound']:.3f}"
        print(f"  {scene:<18} {a['coverage_over_paper']:.3f} of the paper's "
              f"({'met' if a['third_of_paper'] else 'MISSED'}: <= 1/3), "
              f"{ratio} x the bound ({'met' if a['within_1_5_bound'] else 'MISSED'}: <= 1.5)")
    print("coverage planning (CoveragePolicy.select, camera fovea test), ms median / max:")
    print(f"  {'points':>6} {'fix':>4} {'cycle s':>8} {'first plan':>14} {'steady':>14} "
          f"{'add one':>14} {'remove one':>14}")
    for p in pl:
        def mm(d):
            return f"{d['median']:6.2f} /{d['max']:6.2f}"
        print(f"  {p['points']:6d} {p['fixations_median']:4.0f} {p['cycle_s_median']:8.2f} "
              f"{mm(p['first_plan_ms']):>14} {mm(p['steady_select_ms']):>14} "
              f"{mm(p['replan_add_ms']):>14} {mm(p['replan_remove_ms']):>14}")
    print(f"  re-plan 60 points: median {replan60:.2f} ms "
          f"({'met' if replan60 < 5.0 else 'MISSED'}: < 5 ms)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
