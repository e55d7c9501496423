"""The paper's experiments on the emulated head: the grid of runs behind ``neck demo``.

:func:`run_grid` runs every scene x policy trial (:func:`run_one`: one
:func:`attention.trials.simulate.simulate` with the scene's lower bound and the series the
figures need), :func:`table_rows` gives the numbers of the paper's Table 1. Results are
plain JSON-ready data: ``{"schema", "duration_s", "dwell_s", "seed", "dynamics", "load",
"scenes": {scene: {"points", "lower_bound_s", "lower_bound", "picture", "policies":
{policy: run}}}}``, a run
holding its ``summary`` (without the per-point maps), ``series``, ``epochs`` and, for
``coverage``, its final ``plan``, and ``counts`` (:mod:`attention.trials.counting`: the
same run counted as fovea entries and as the published code's log). ``head`` replaces
every scene's head file (``--head``). With ``jobs > 1`` trials run in a process pool
(:func:`attention.trials.pool.run_tasks`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from .pool import run_tasks

__all__ = ["SCENES", "POLICIES", "run_one", "run_grid", "run_entry", "results_for",
           "fovea_curve", "table_rows", "scene_picture", "scene_phase_list", "plan_data"]

#: The paper's scenes (experiment 1, then experiment 2 with one, two and three tables).
SCENES = ("exp1", "exp2_one_table", "exp2_two_tables", "exp2_three_tables")
#: The paper's policy, its two baselines, ours, and the paper's three as its code ran them.
POLICIES = ("paper", "round-robin", "scan", "coverage", "paper-code", "round-robin-code",
            "scan-code")
#: Resolution of the series kept for the figures (seconds).
SERIES_STEP_S = 0.25

Progress = Callable[[int, int, dict[str, Any]], None]


def fovea_curve(timeline: Sequence[tuple], t0: float, step: float = SERIES_STEP_S
                ) -> dict[str, list[float]]:
    """The cumulative fraction of time with at least one point seen, on a regular grid.

    ``timeline`` holds the metrics' samples ``(t, any_seen, pan, tilt, rotation)``; each
    sample's state holds until the next (as :mod:`attention.metrics` counts it). Returns
    ``{"t", "fovea_fraction", "pan", "tilt", "rotation"}`` at ``t0 + step, t0 + 2 step ...``
    (times relative to ``t0``)."""
    if len(timeline) < 2:
        return {"t": [], "fovea_fraction": [], "pan": [], "tilt": [], "rotation": []}
    arr = np.array([(s[0], float(s[1]), s[2], s[3], s[4]) for s in timeline], dtype=float)
    t, seen = arr[:, 0] - t0, arr[:, 1]
    seen_time = np.concatenate([[0.0], np.cumsum(np.diff(t) * seen[:-1])])
    grid = np.arange(step, t[-1] + 1e-9, step)
    frac = np.interp(grid, t, seen_time) / grid
    # The head's pose: the last sample at or before each grid time (zero-order hold).
    at = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    return {"t": grid.round(6).tolist(), "fovea_fraction": frac.round(6).tolist(),
            "pan": arr[at, 2].round(5).tolist(), "tilt": arr[at, 3].round(5).tolist(),
            "rotation": arr[at, 4].round(5).tolist()}


def plan_data(policy: Any) -> dict[str, Any] | None:
    """A planning policy's final plan as plain data (the scene figure draws its tour)."""
    plan = getattr(policy, "plan", None)
    if plan is None:
        return None
    return {"cycle_time_s": plan.cycle_time_s, "dwell_s": plan.dwell_s,
            "legs_s": list(plan.legs_s), "unreachable": list(plan.unreachable),
            "fixations": [{"key": f.key, "pose": list(f.pose), "points": list(f.point_ids),
                           "holds": list(f.holds)} for f in plan.fixations]}


def run_entry(scene: str, policy: str, summary: dict[str, Any], report: Any, t0: float,
              plan: dict[str, Any] | None, wall_s: float) -> dict[str, Any]:
    """A run of the results (the module docstring's shape) from a trial's summary and its
    metrics report recorded with a timeline (a simulation's, or a recording's replay)."""
    summary = dict(summary)
    for k in ("per_point_max_s", "per_point_max_observed_s"):
        summary.pop(k, None)
    epochs = [{k: float(v) - (t0 if k in ("start", "end") else 0.0) for k, v in e.items()}
              for e in report.epochs]
    return {"scene": scene, "policy": policy, "summary": summary,
            "series": fovea_curve(report.timeline, t0), "epochs": epochs, "plan": plan,
            "wall_s": wall_s}


def run_one(scene: str, policy: str, duration: float | None = None, seed: int = 0,
            dwell: float = 1.0, head: Any = None, dynamics: str = "ideal",
            load: str | None = None, *, scenario: Any = None,
            policy_options: dict[str, Any] | None = None, bound: bool = True,
            **options: Any) -> dict[str, Any]:
    """One trial of a bundled scene (or a scenario path) with a policy by name, both
    joints on the emulator model ``dynamics`` carrying ``load``.

    ``head`` (a ``HeadConfig``) replaces the scene's head; ``scenario`` is run instead of
    loading ``scene`` (which then only names it); ``policy_options`` go to the policy;
    ``bound=False`` skips the scene's lower bound; ``options`` go to
    :func:`attention.trials.simulate.simulate` (``listeners``, ``hooks``, ``reporters``
    added to the lower bound's). The run's full summary is in ``full_summary``."""
    from ..policies import make_policy
    from .bounds import lower_bound_reporter
    from .counting import count_listeners, counts
    from .scenario_file import bundled_scenarios, load_scenario
    from .simulate import dynamics_options, simulate

    if scenario is None:
        scenario = load_scenario(bundled_scenarios().get(scene, scene))
    if head is not None:
        scenario = replace(scenario, head=head)
    pol = make_policy(policy, **(policy_options or {}))
    logs = count_listeners(scenario.head_config())
    reporters = [*([lower_bound_reporter] if bound else []), *options.pop("reporters", ())]
    listeners = [*logs.values(), *options.pop("listeners", ())]
    result = simulate(scenario, pol, duration=duration, seed=seed, dwell=dwell,
                      record_timeline=True, reporters=reporters, listeners=listeners,
                      servo_options=dynamics_options(dynamics, load), **options)
    assert result.t0 is not None
    summary = result.summary()
    run = run_entry(scene, policy, summary, result.report, result.t0, plan_data(pol),
                    result.wall_s)
    run["counts"] = counts(logs)
    run["full_summary"] = summary
    return run


def scene_picture(scene: Any, head: Any = None) -> dict[str, Any]:
    """What the scene pictures draw: the head, the tables (the frames placed in the robot
    frame) and the points of the scene's largest phase, in the robot frame, with their
    target poses; ``static``: the scene has no events; ``phases``: the scene's phases
    (start, end relative to the start, and their point counts). ``scene`` is a bundled
    scene's name, a scenario path or a loaded scenario."""
    from ..kinematics import HeadModel
    from .bounds import scene_phases
    from .scenario import Scenario
    from .scenario_file import bundled_scenarios, load_scenario

    scenario = (scene if isinstance(scene, Scenario)
                else load_scenario(bundled_scenarios().get(scene, scene)))
    if head is not None:
        scenario = replace(scenario, head=head)
    config = scenario.head_config()
    head = HeadModel.from_config(config)
    phases = scene_phases(scenario)
    big = max(phases, key=lambda p: len(p.ids)) if phases else None
    ids = list(big.ids) if big else []
    xyz = big.xyz if big else np.zeros((0, 3))
    aim = head.aim(xyz) if len(xyz) else None
    frames = sorted({e.target: e.xyz for e in scenario.edges
                     if e.is_transform and e.xyz is not None}.items())
    return {
        "static": not scenario.events, "ids": ids, "xyz": np.round(xyz, 6).tolist(),
        "pan": [] if aim is None else np.round(aim.pan, 6).tolist(),
        "tilt": [] if aim is None else np.round(aim.tilt, 6).tolist(),
        "frames": [{"id": f, "xyz": list(p)} for f, p in frames],
        "pan_axis": list(head.pan_axis),
        "fovea_half_angles": list(head.fovea_half_angles),
        "pan_limits": list(head.pan_limits), "tilt_limits": list(head.tilt_limits),
        "phases": [{"start": ph.start_s, "end": ph.end_s, "points": len(ph.ids)}
                   for ph in phases],
    }


def scene_phase_list(scene: str, head: Any = None, duration: float | None = None,
                     scenario: Any = None) -> list[dict[str, Any]]:
    """The scene's static phases as ``[{"start_s", "end_s", "points"}]`` (the claims
    tell experiment 1's one-table epochs from its two-table ones by them)."""
    from .bounds import scene_phases
    from .scenario_file import bundled_scenarios, load_scenario

    if scenario is None:
        scenario = load_scenario(bundled_scenarios().get(scene, scene))
    if head is not None:
        scenario = replace(scenario, head=head)
    return [{"start_s": p.start_s, "end_s": p.end_s, "points": len(p.ids)}
            for p in scene_phases(scenario, duration)]


def _job(args: tuple) -> dict[str, Any]:
    return run_one(*args)


def run_grid(scenes: Sequence[str] = SCENES, policies: Sequence[str] = POLICIES, *,
             duration: float | None = None, seed: int = 0, dwell: float = 1.0, jobs: int = 1,
             head: Any = None, progress: Progress | None = None, dynamics: str = "ideal",
             load: str | None = None) -> dict[str, Any]:
    """Every scene x policy trial; see the module docstring for the result's shape.

    ``progress(done, total, run)`` is called as each trial finishes (in completion order;
    the results are put back in grid order)."""
    from .simulate import dynamics_options

    dynamics_options(dynamics, load)   # a bad name fails here, not in a worker
    tasks = [(scene, policy, duration, seed, dwell, head, dynamics, load)
             for scene in scenes for policy in policies]
    total = len(tasks)
    runs: dict[tuple[str, str], dict[str, Any]] = {}
    wall0 = time.perf_counter()

    def done(run: dict[str, Any]) -> None:
        runs[(run["scene"], run["policy"])] = run
        if progress is not None:
            progress(len(runs), total, run)

    run_tasks(_job, tasks, jobs, done)

    ordered = {(s, p): runs[(s, p)] for s in scenes for p in policies}
    for run in ordered.values():
        run.pop("full_summary", None)
    out = results_for(ordered, {scene: scene_picture(scene, head) for scene in scenes},
                      dwell=dwell, seed=seed, dynamics=dynamics, load=load)
    for scene, entry in out["scenes"].items():
        entry["phases"] = scene_phase_list(scene, head, out["duration_s"])
    out["wall_s"] = time.perf_counter() - wall0
    return out


def results_for(runs: dict[tuple[str, str], dict[str, Any]], pictures: dict[str, Any], *,
                dwell: float, seed: int, dynamics: str = "ideal", load: str | None = None
                ) -> dict[str, Any]:
    """The results (the module docstring's shape) of ``runs`` keyed (scene, policy), in
    the order of ``pictures`` (scene -> :func:`scene_picture`) and of the runs, on the
    emulator model ``dynamics`` carrying ``load``."""
    out: dict[str, Any] = {"schema": 1, "duration_s": None, "dwell_s": dwell, "seed": seed,
                           "dynamics": dynamics, "load": load, "scenes": {}}
    for scene, picture in pictures.items():
        entry: dict[str, Any] = {"policies": {}}
        for (sc, policy), run in runs.items():
            if sc != scene:
                continue
            s = run["summary"]
            entry.setdefault("points", s["points"])
            entry.setdefault("lower_bound_s", s.get("lower_bound_s"))
            entry.setdefault("lower_bound", s.get("lower_bound"))
            out["duration_s"] = s["duration_s"] if out["duration_s"] is None else out["duration_s"]
            entry["policies"][policy] = run
        entry["picture"] = picture
        out["scenes"][scene] = entry
    return out


def table_rows(results: dict[str, Any]) -> list[dict[str, Any]]:
    """One row per scene and policy: the paper's Table 1 (unattended mean, median and max,
    seen and observed, and points attended) plus the lower bound and max / bound."""
    rows = []
    for scene, entry in results["scenes"].items():
        lb = entry.get("lower_bound_s")
        for policy, run in entry["policies"].items():
            s = run["summary"]
            u, o = s["unattended_s"], s["unattended_observed_s"]
            rows.append({
                "scene": scene, "policy": policy, "points": s["points"],
                "seen_mean": u["mean"], "seen_median": u["median"], "seen_max": u["max"],
                "observed_mean": o["mean"], "observed_median": o["median"],
                "observed_max": o["max"], "attended": s["attended"], "lower_bound_s": lb,
                "max_over_bound": (u["max"] / lb) if lb else None,
                "epoch_mean_s": (float(np.mean(s["epoch_times_s"]))
                                 if s["epoch_times_s"] else None),
                "rotation_rad": s["rotation_rad"], "fovea_fraction": s["fovea_fraction"],
            })
    return rows
