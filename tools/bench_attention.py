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
3. Random scenes (attention.trials.random_scenes: 1-3 tables at random poses, some
   straddling the pan limits): the max unattended time of the points in reach for the
   paper, round-robin and coverage policies, the scene's lower bound and the exhaustive
   oracle's best schedule (attention.trials.oracle); the issue's aims: coverage within
   1.05 x the oracle and never worse than round-robin or the paper policy, the bound at
   least 0.85 x the oracle and below every dwelling policy's max.
4. Pursuit: a person pacing across 1.5 m (and 1.2 m) ahead at 1 m/s, each dwelling policy
   with and without pursuit: the tracking error (angle between the camera axis and the
   person over the dwells). Aim: mean under 0.03 rad at 1.5 m. ``--dynamics ideal,motor``
   runs it on each emulator model (``motor`` carries the ``camera`` load, as the test
   suites' motor run does).

    python tools/bench_attention.py [--json] [--sections scenes,planning,random,pursuit]
        [--duration S] [--jobs N] [--trials N] [--seeds N] [--random-duration S]
        [--dynamics ideal,motor]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from attention.kinematics import HeadModel  # noqa: E402
from attention.movetime import MoveTimeModel  # noqa: E402
from attention.policies import Context, HeadState, PointView  # noqa: E402
from attention.policies.coverage import CoveragePolicy  # noqa: E402
from attention.trials.experiments import POLICIES, SCENES, run_grid, table_rows  # noqa: E402
from attention.trials.random_trials import DWELLING, pursuit_trial, random_trial  # noqa: E402
from attention.trials.scenario_file import bundled_scenarios, load_scenario  # noqa: E402

SIZES = (10, 30, 60, 200)
SECTIONS = ("scenes", "planning", "random", "pursuit")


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


def _ratio(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None or b <= 0 else round(a / b, 3)


def random_scenes(seeds: int, duration: float) -> dict:
    rows = []
    wall0 = time.perf_counter()
    for seed in range(seeds):
        r = random_trial(seed, duration=duration)
        m = {p: r["policies"][p]["max_s"] for p in DWELLING}
        rows.append({"seed": seed, "points": r["points"], "unreachable": len(r["unreachable"]),
                     **{f"{p}_max_s": round(m[p], 3) for p in DWELLING},
                     "lower_bound_s": None if r["lower_bound_s"] is None
                     else round(r["lower_bound_s"], 3),
                     "oracle_s": round(r["oracle_s"], 3),
                     "coverage_over_oracle": _ratio(m["coverage"], r["oracle_s"]),
                     "bound_over_oracle": _ratio(r["lower_bound_s"], r["oracle_s"]),
                     "coverage_not_worse": m["coverage"] <= min(m["paper"], m["round-robin"]) + 1e-9,
                     "bound_below_all": r["lower_bound_s"] is not None
                     and all(r["lower_bound_s"] <= v + 1e-9 for v in m.values())})
    cov = [r["coverage_over_oracle"] for r in rows]
    bnd = [r["bound_over_oracle"] for r in rows if r["bound_over_oracle"] is not None]
    aims = {"coverage_over_oracle_max": max(cov), "within_1_05_oracle": max(cov) <= 1.05,
            "bound_over_oracle_min": min(bnd) if bnd else None,
            "bound_0_85_oracle": bool(bnd) and min(bnd) >= 0.85,
            "coverage_never_worse": all(r["coverage_not_worse"] for r in rows),
            "bound_below_every_max": all(r["bound_below_all"] for r in rows)}
    return {"duration_s": duration, "wall_s": round(time.perf_counter() - wall0, 1),
            "rows": rows, "aims": aims}


# The load each model carries in the pursuit section (the test suites' choice).
PURSUIT_LOAD = {"ideal": None, "motor": "camera"}


def pursuit(duration: float, models: Sequence[str] = ("ideal",)) -> dict:
    rows = []
    for dynamics in models:
        for distance in (1.5, 1.2):
            for policy in DWELLING:
                rows.append(pursuit_row(policy, distance, duration, dynamics))
    # A model on which no dwell on the person happened has no tracking error: it misses.
    at = {m: max((math.inf if r["pursuit"]["mean_rad"] is None else r["pursuit"]["mean_rad"])
                 for r in rows if r["distance_m"] == 1.5 and r["dynamics"] == m)
          for m in models}
    worst = max(at.values())
    return {"duration_s": duration, "rows": rows,
            "aims": {"mean_at_1_5_m_max": worst if math.isfinite(worst) else None,
                     "by_dynamics": {m: v if math.isfinite(v) else None for m, v in at.items()},
                     "under_0_03_rad": worst < 0.03}}


def pursuit_row(policy: str, distance: float, duration: float, dynamics: str) -> dict:
    r = pursuit_trial(policy, distance=distance, duration=duration, dynamics=dynamics,
                      load=PURSUIT_LOAD[dynamics])
    row: dict[str, Any] = {"policy": policy, "distance_m": distance, "speed_m_s": 1.0,
                           "dynamics": dynamics}
    for key in ("pursuit", "no_pursuit"):
        t = r[key]["tracking_error_rad"]
        row[key] = {"mean_rad": None if t is None else round(t["mean"], 4),
                    "max_rad": None if t is None else round(t["max"], 4),
                    "max_unattended_s": round(r[key]["max_s"], 3)}
    return row


def print_random(rd: dict) -> None:
    print(f"random scenes: {rd['duration_s']:g} s trials, 1-3 tables ({rd['wall_s']:.1f} s wall)")
    print(f"  {'seed':>4} {'pts':>4} {'out':>4} {'paper':>7} {'r-robin':>7} {'cover':>7} "
          f"{'bound':>7} {'oracle':>7} {'cov/orc':>7} {'bnd/orc':>7} {'cov<=':>5}")
    for r in rd["rows"]:
        lb = "-" if r["lower_bound_s"] is None else f"{r['lower_bound_s']:.2f}"
        bo = "-" if r["bound_over_oracle"] is None else f"{r['bound_over_oracle']:.3f}"
        print(f"  {r['seed']:4d} {r['points']:4d} {r['unreachable']:4d} "
              f"{r['paper_max_s']:7.2f} {r['round-robin_max_s']:7.2f} "
              f"{r['coverage_max_s']:7.2f} {lb:>7} {r['oracle_s']:7.2f} "
              f"{r['coverage_over_oracle']:7.3f} {bo:>7} "
              f"{'yes' if r['coverage_not_worse'] else 'NO':>5}")
    a = rd["aims"]
    print(f"  coverage / oracle max {a['coverage_over_oracle_max']:.3f} "
          f"({'met' if a['within_1_05_oracle'] else 'MISSED'}: <= 1.05); bound / oracle min "
          f"{a['bound_over_oracle_min']} ({'met' if a['bound_0_85_oracle'] else 'MISSED'}: "
          f">= 0.85); coverage never worse than paper, round-robin: "
          f"{'met' if a['coverage_never_worse'] else 'MISSED'}; bound below every max: "
          f"{'met' if a['bound_below_every_max'] else 'MISSED'}")


def print_pursuit(pu: dict) -> None:
    print(f"pursuit: a person pacing across at 1 m/s, {pu['duration_s']:g} s trials; tracking "
          f"error (rad, mean / max over the dwells), max unattended (s)")
    print(f"  {'model':<6} {'policy':<12} {'dist m':>6} {'pursuit':>17} {'max un':>7} "
          f"{'no pursuit':>17} {'max un':>7}")
    for r in pu["rows"]:
        def te(d):
            return "-" if d["mean_rad"] is None else f"{d['mean_rad']:.4f} / {d['max_rad']:.3f}"
        print(f"  {r['dynamics']:<6} {r['policy']:<12} {r['distance_m']:6.1f} "
              f"{te(r['pursuit']):>17} "
              f"{r['pursuit']['max_unattended_s']:7.2f} {te(r['no_pursuit']):>17} "
              f"{r['no_pursuit']['max_unattended_s']:7.2f}")
    a = pu["aims"]
    for m, v in a["by_dynamics"].items():
        print(f"  {m}: mean at 1.5 m at most {'-' if v is None else f'{v:.4f}'} rad "
              f"({'met' if v is not None and v < 0.03 else 'MISSED'}: < 0.03)")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds per trial (default: the scenarios' 120 s)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes for the trials")
    ap.add_argument("--trials", type=int, default=30, help="planning trials per size")
    ap.add_argument("--sections", default=",".join(SECTIONS),
                    help=f"comma-separated, of {', '.join(SECTIONS)} (default: all)")
    ap.add_argument("--seeds", type=int, default=6, help="random scenes (seeds 0..N-1)")
    ap.add_argument("--random-duration", type=float, default=60.0,
                    help="simulated seconds per random-scene and pursuit trial")
    ap.add_argument("--dynamics", default="ideal",
                    help="comma-separated emulator models of the pursuit section, of "
                         f"{', '.join(PURSUIT_LOAD)} (default: ideal)")
    args = ap.parse_args()
    models = [x.strip() for x in args.dynamics.split(",") if x.strip()]
    wrong = [x for x in models if x not in PURSUIT_LOAD]
    if wrong or not models:
        ap.error(f"--dynamics: unknown {', '.join(wrong) or '(none given)'}; "
                 f"allowed: {', '.join(PURSUIT_LOAD)}")
    sections = [x.strip() for x in args.sections.split(",") if x.strip()]
    bad = [x for x in sections if x not in SECTIONS]
    if bad or not sections:
        ap.error(f"--sections: unknown {', '.join(bad) or '(none given)'}; "
                 f"allowed: {', '.join(SECTIONS)}")
    if args.seeds < 1 or not args.random_duration > 0:
        ap.error("--seeds must be >= 1 and --random-duration > 0")
    result: dict = {"aims": {}}
    if "scenes" in sections:
        result["scenes"] = sc = scenes(args.duration, args.jobs)
        result["aims"].update(sc["aims"])
    if "planning" in sections:
        result["planning"] = pl = planning(args.trials)
        p60 = next(p for p in pl if p["points"] == 60)
        replan60 = max(p60["replan_add_ms"]["median"], p60["replan_remove_ms"]["median"])
        result["aims"]["replan_60_points"] = {"median_ms": replan60, "under_5_ms": replan60 < 5.0}
    if "random" in sections:
        result["random"] = rd = random_scenes(args.seeds, args.random_duration)
        result["aims"]["random"] = rd["aims"]
    if "pursuit" in sections:
        result["pursuit"] = pu = pursuit(args.random_duration, models)
        result["aims"]["pursuit"] = pu["aims"]
    if args.json:
        print(json.dumps(result))
        return 0
    if "scenes" in sections:
        print_scenes(result["scenes"])
    if "planning" in sections:
        print_planning(result["planning"], result["aims"]["replan_60_points"]["median_ms"])
    if "random" in sections:
        print_random(result["random"])
    if "pursuit" in sections:
        print_pursuit(result["pursuit"])
    return 0


def print_scenes(sc: dict) -> None:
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


def print_planning(pl: list, replan60: float) -> None:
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


if __name__ == "__main__":
    sys.exit(main())
