"""Benchmark of the attention server: whole trials, and the cost of one server cycle.

1. Wall time of a 120 s simulated trial of every bundled scene with every policy (the
   whole stack: graph, clients, server, real Neck on fake://, emulated servos, SimClock).
2. The cost of one server cycle's computation - recompute every point's robot-frame
   position from the graph, its pan/tilt, the fovea test from the measured pose, and the
   policy's selection - for 30, 300 and 3,000 points (3, 30, 300 tables), against a naive
   per-point Python baseline doing the same work in the same run: one graph lookup per
   point, scalar closed-form kinematics and fovea test, a Python min over (epoch, cost).
   The bus read of the state is not part of it (it is the driver's cost, once per cycle).

    python tools/bench_attention_server.py [--json] [--repeat N] [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from attention.clients import TABLE_POINTS, TableClient  # noqa: E402
from attention.kinematics import HeadModel  # noqa: E402
from attention.policies import policy_names  # noqa: E402
from attention.server import AttentionServer  # noqa: E402
from attention.trials.scenario_file import bundled_scenarios  # noqa: E402
from attention.trials.simulate import build_fake_neck, simulate  # noqa: E402
from kg import Graph  # noqa: E402
from neck_driver import profile  # noqa: E402
from neck_driver.clock import SimClock  # noqa: E402
from neck_driver.config import default_config  # noqa: E402
from neck_driver.fake import unregister_bus  # noqa: E402


def trials(policies: list[str], duration: float) -> list[dict]:
    out = []
    for name, path in bundled_scenarios().items():
        for policy in policies:
            r = simulate(path, policy, duration=duration)
            s = r.summary()
            out.append({"scenario": name, "policy": policy, "wall_s": s["wall_s"],
                        "simulated_s": duration, "cycles": s["cycles"], "samples": s["samples"],
                        "unattended_s": s["unattended_s"],
                        "unattended_observed_s": s["unattended_observed_s"],
                        "attended": s["attended"], "fovea_fraction": s["fovea_fraction"],
                        "rotation_rad": s["rotation_rad"]})
    return out


def tables_graph(n_tables: int, seed: int = 0) -> Graph:
    """Tables on a grid ahead of the robot, slightly shuffled: all points reachable."""
    rng = np.random.default_rng(seed)
    g = Graph()
    g.add_node("robot", "robot")
    g.add_node("room", "room")
    g.set_transform("robot", "room", xyz=(0.0, 0.0, 0.0))
    for k in range(n_tables):
        name = f"t{k}"
        g.add_node(name, "table")
        # Tables hang under a room frame: lookups chain two edges, as with a map frame.
        g.set_transform("room", name, xyz=(float(rng.uniform(1.2, 4.0)), float(rng.uniform(-3, 3)), 0.0),
                        rpy=(0.0, 0.0, float(rng.uniform(-math.pi, math.pi))))
        g.add_edge("robot", name, "want_see")
    return g


def naive_cycle(graph, points, head: HeadModel, cfg, pan0: float, tilt0: float, epochs):
    """Per-point Python: graph lookup, scalar kinematics, fovea test and a min."""
    p0, t, c = head.pan_axis, head.tilt_offset, head.camera_offset
    th, tv = head.fovea_tangents
    cam = head.camera_position(pan0, tilt0)
    rot = head.camera_rotation(pan0, tilt0)
    vp, ap, vt, at = (cfg.pan.max_velocity, cfg.pan.max_acceleration, cfg.tilt.max_velocity,
                      cfg.tilt.max_acceleration)
    best, best_key = None, None
    for k, p in enumerate(points):
        m = graph.transform(p.frame, "robot")
        x = m[0, 0] * p.xyz[0] + m[0, 1] * p.xyz[1] + m[0, 2] * p.xyz[2] + m[0, 3]
        y = m[1, 0] * p.xyz[0] + m[1, 1] * p.xyz[1] + m[1, 2] * p.xyz[2] + m[1, 3]
        z = m[2, 0] * p.xyz[0] + m[2, 1] * p.xyz[1] + m[2, 2] * p.xyz[2] + m[2, 3]
        qx, qy, qz = x - p0[0], y - p0[1], z - p0[2]
        rho = math.hypot(qx, qy)
        e = t[1] + c[1]
        if rho < abs(e):
            continue
        pan = math.atan2(qy, qx) - math.asin(e / rho)
        h = math.sqrt(rho * rho - e * e)
        ux, uz = h - t[0], qz - t[2]
        r = math.hypot(ux, uz)
        if r < abs(c[2]):
            continue
        tilt = math.atan2(uz, ux) - math.asin(c[2] / r)
        if not (cfg.pan.min <= pan <= cfg.pan.max and cfg.tilt.min <= tilt <= cfg.tilt.max):
            continue
        dx, dy, dz = x - cam[0], y - cam[1], z - cam[2]
        vx = rot[0, 0] * dx + rot[1, 0] * dy + rot[2, 0] * dz
        vy = rot[0, 1] * dx + rot[1, 1] * dy + rot[2, 1] * dz
        vz = rot[0, 2] * dx + rot[1, 2] * dy + rot[2, 2] * dz
        if vx > 0 and abs(vy) <= th * vx and abs(vz) <= tv * vx:
            continue  # in the fovea: the paper's rule 3 would credit it
        cost = max(profile.move_time(pan - pan0, vp, ap), profile.move_time(tilt - tilt0, vt, at))
        key = (epochs[k], cost, k)
        if best_key is None or key < best_key:
            best, best_key = (pan, tilt), key
    return best


def cycle_cost(n_tables: int, repeat: int) -> dict:
    cfg = default_config()
    clock = SimClock()
    graph = tables_graph(n_tables)
    neck, name = build_fake_neck(cfg, clock)
    try:
        server = AttentionServer(graph, neck, config=cfg, clock=clock, policy="paper")
        client = TableClient(graph, server)
        server.start()
        server.decide()  # warm caches
        t0 = time.perf_counter()
        for _ in range(repeat):
            server.decide()
        ours = (time.perf_counter() - t0) / repeat
        points = [server.store.get(pid) for pid in server.store.ids]
        epochs = server.store.epoch.tolist()
        s = server.state
        assert s is not None                 # start() read the head
        head = server.head
        reps = max(1, repeat // 10)
        t0 = time.perf_counter()
        for _ in range(reps):
            naive_cycle(graph, points, head, cfg, s.pan.position, s.tilt.position, epochs)
        naive = (time.perf_counter() - t0) / reps
        # Same answer as ours?
        decision, view, _ = server.decide()
        nb = naive_cycle(graph, points, head, cfg, s.pan.position, s.tilt.position, epochs)
        same = (nb is not None and decision is not None and decision.pan is not None
                and decision.tilt is not None
                and math.isclose(nb[0], decision.pan, abs_tol=1e-9)
                and math.isclose(nb[1], decision.tilt, abs_tol=1e-9))
        client.close(remove_points=False)
        server.close()
    finally:
        neck.close()
        unregister_bus(name)
    n = n_tables * len(TABLE_POINTS)
    return {"points": n, "frames": n_tables, "cycle_ms": ours * 1e3, "naive_ms": naive * 1e3,
            "speedup": naive / ours, "same_choice": bool(same)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--repeat", type=int, default=200, help="cycles timed per size (default 200)")
    ap.add_argument("--duration", type=float, default=120.0, help="simulated seconds per trial")
    ap.add_argument("--quick", action="store_true", help="20 s trials, fewer repeats")
    args = ap.parse_args(argv)
    duration = 20.0 if args.quick else args.duration
    repeat = 20 if args.quick else args.repeat
    result = {
        "trials": trials(policy_names(), duration),
        "cycle": [cycle_cost(n, max(3, repeat // (1 + n // 30))) for n in (3, 30, 300)],
    }
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"Trials ({duration:.0f} s simulated each):")
    print(f"  {'scenario':20s} {'policy':12s} {'wall s':>7s} {'cycles':>6s} {'max':>6s} {'mean':>6s} {'median':>6s}")
    for t in result["trials"]:
        u = t["unattended_s"]
        print(f"  {t['scenario']:20s} {t['policy']:12s} {t['wall_s']:7.2f} {t['cycles']:6d} "
              f"{u['max']:6.1f} {u['mean']:6.1f} {u['median']:6.1f}")
    print("Server cycle (recompute + select), vectorised vs naive per-point Python:")
    for c in result["cycle"]:
        print(f"  {c['points']:5d} points / {c['frames']:3d} frames: {c['cycle_ms']:8.3f} ms "
              f"vs {c['naive_ms']:8.3f} ms  ({c['speedup']:.1f} x, same choice: {c['same_choice']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
