"""``neck simulate``: run an attention scenario on the emulated head in simulated time.

    neck simulate SCENARIO [--policy NAME[,NAME...]] [--duration S] [--head NAME|FILE]
                  [--json] [--dynamics {ideal,motor}] [--load {horn,camera}]
                  [--plot DIR] [--record PATH] [--view [MODE] [--speed X]]

SCENARIO is a scenario file or a bundled scene's name; the ``--policy`` names come from
the policy registry, several separated by commas (one trial each, one summary each: with
``--json`` one JSON object a line). ``--plot DIR`` draws the demo's figures for the scene
and these policies into DIR. ``--record`` and ``--view`` (one policy) record the trial
and show it live (:mod:`neck_cli.capture`); ``--speed`` paces it for the view. ``--head``
runs the scene on a preset head (``tiago``) or a head file instead of its own. A bad
scenario or argument, or a missing optional extra, exits 2 before anything runs. There
is no seed: a trial is deterministic (simulated clock, no noise, ties broken by arrival
order), so a seed would change nothing. Off the ideal model, the summary names the model
and its load (``dynamics``, ``load``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

from neck_cli.capture import Capture, add_capture_options, check_capture
from neck_cli.common import add_dynamics_options, dynamics_problem, scenario_arg
from neck_cli.exits import EXIT_OK, EXIT_USAGE


def register(subparsers: argparse._SubParsersAction) -> None:
    from attention.policies import policy_names

    p = subparsers.add_parser(
        "simulate",
        help="run an attention scenario on the emulated head in simulated time",
        description="Run a scenario (TOML) through the whole stack - graph, clients, attention "
                    "server, Neck, emulated servos - on a simulated clock, and report the "
                    "paper's metrics.")
    p.add_argument("scenario", metavar="SCENARIO", type=scenario_arg,
                   help="scenario file, or a bundled scene: exp1, exp2_one_table, "
                        "exp2_two_tables, exp2_three_tables")
    p.add_argument("--policy", type=policies_arg, default=["paper"], metavar="NAME[,NAME...]",
                   help=f"selection policy, or several separated by commas: "
                        f"{', '.join(policy_names())} (default: paper)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds (default: the scenario's duration)")
    p.add_argument("--head", metavar="NAME|FILE", default=None,
                   help="run on this head instead of the scenario's: a preset (default, "
                        "tiago) or a head file")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (one a line for several policies)")
    p.add_argument("--plot", metavar="DIR",
                   help="draw the demo's figures of this scene and these policies into DIR")
    add_dynamics_options(p)
    add_capture_options(p, view=True, speed=True)
    p.set_defaults(func=run_simulate, _parser=p)


def policies_arg(text: str) -> list[str]:
    """``paper,coverage`` -> the registered policy names, each once, in order."""
    from attention.policies import policy_names

    names = [n.strip() for n in text.split(",")]
    known = policy_names()
    if "" in names:
        raise argparse.ArgumentTypeError(
            f"empty policy name in {text!r}: give NAME or NAME,NAME,... of {', '.join(known)}")
    bad = [n for n in names if n not in known]
    if bad:
        raise argparse.ArgumentTypeError(
            f"unknown policy {', '.join(bad) or repr(text)}; known: {', '.join(known)}")
    return list(dict.fromkeys(names))


def summary_reporters() -> list:
    """What ``neck simulate`` and ``neck run`` add to the trial's summary, the same for both
    (issue 8): the scene's lower bound (``lower_bound_s``, ``lower_bound``, ``bound_ratio``)."""
    from attention.trials.bounds import lower_bound_reporter

    return [lower_bound_reporter]


def run_simulate(args: argparse.Namespace) -> int:
    from attention.trials.scenario_file import ScenarioError, load_scenario, scenario_path

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        print(f"neck simulate: --duration must be a positive number of seconds, "
              f"got {args.duration}", file=sys.stderr)
        return EXIT_USAGE
    problem = check_capture(args)
    if problem is None and len(args.policy) > 1 and (args.record or args.view):
        problem = "--record and --view follow one trial: give one --policy"
    if problem is None and args.plot is not None:
        problem = check_plot_dir(args.plot)
        problem = problem and f"--plot: {problem}"
    if problem:
        print(f"neck simulate: {problem}", file=sys.stderr)
        return EXIT_USAGE
    problem = dynamics_problem(args)
    if problem:
        print(f"neck simulate: {problem}", file=sys.stderr)
        return EXIT_USAGE
    try:
        scenario = load_scenario(scenario_path(args.scenario))
    except ScenarioError as exc:
        print(f"neck simulate: bad scenario: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.head is not None:
        from dataclasses import replace

        from neck_driver.errors import ConfigError
        from neck_driver.presets import load_head

        try:
            scenario = replace(scenario, head=load_head(args.head))
        except ConfigError as exc:
            print(f"neck simulate: bad --head: {exc}", file=sys.stderr)
            return EXIT_USAGE
    runs: dict[tuple[str, str], dict[str, Any]] = {}
    code = EXIT_OK
    for policy in args.policy:
        result, policy_obj, capture = _trial(args, scenario, policy)
        summary = result.summary()
        if args.dynamics != "ideal":
            # Only off the default: the default summary has the keys of ``neck run``'s.
            summary["dynamics"] = args.dynamics
            summary["load"] = args.load or "horn"
        if args.json:
            print(json.dumps(summary, sort_keys=False), flush=True)
        else:
            print(format_summary(summary), flush=True)
        if args.plot is not None:
            from attention.trials.experiments import plan_data, run_entry

            runs[(scenario.name, policy)] = run_entry(
                scenario.name, policy, summary, result.report, result.t0,
                plan_data(policy_obj), result.wall_s)
        if capture is not None:
            code = max(code, capture.finish(
                result.t_end, end_data(result.t0, result.t_end, summary, policy_obj)))
    if args.plot is not None:
        from attention.trials.experiments import results_for, scene_picture
        from attention.trials.figures import write_figures

        results = results_for(runs, {scenario.name: scene_picture(scenario)}, dwell=1.0,
                              seed=0, dynamics=args.dynamics, load=args.load)
        for path in write_figures(results, args.plot):
            print(f"neck simulate: wrote {path}", file=sys.stderr)
    return code


def check_plot_dir(path: str) -> str | None:
    """What is wrong with ``--plot DIR`` (a file in the way, no parent directory), or None."""
    from pathlib import Path

    p = Path(path)
    if p.exists() and not p.is_dir():
        return f"{p} exists and is not a directory"
    if not p.exists() and not p.parent.is_dir():
        return f"{p.parent} is not a directory"
    return None


def _trial(args: argparse.Namespace, scenario: Any, policy: str) -> tuple[Any, Any, Any]:
    """One trial of ``policy``, recorded and viewed as the flags ask."""
    from attention.kinematics import HeadModel
    from attention.policies import make_policy
    from attention.trials.simulate import dynamics_options, simulate

    policy_obj = make_policy(policy)
    listeners: list[Any] = []
    hooks: list[Any] = []
    capture = None
    if args.record or args.view:
        from attention.trials.experiments import scene_picture
        from neck_driver.clock import SimClock

        config = scenario.head_config()
        capture = Capture(args, "simulate", config, simulated=True, now=SimClock().now(),
                          start=start_data(scenario, policy, 0, 1.0, 0.025, 0.05,
                                           args.duration or scenario.duration,
                                           picture=scene_picture(scenario)))
        from recording.attention_feed import ScenarioWatch

        listeners.append(capture.attention_feed(HeadModel.from_config(config)))
        hooks.append(ScenarioWatch(scenario, capture.put))
        pacer = capture.pacer(args.speed)
        if pacer is not None:
            hooks.append(pacer)
    try:
        result = simulate(scenario, policy_obj, duration=args.duration,
                          record_timeline=args.plot is not None, reporters=summary_reporters(),
                          listeners=listeners, hooks=hooks,
                          servo_options=dynamics_options(args.dynamics, args.load))
    except BaseException:       # Ctrl-C, a signal, an error: what was recorded is kept
        if capture is not None:
            capture.finish(0.0, None, wait_view=False)
        raise
    return result, policy_obj, capture


def start_data(scenario: Any, policy: str, seed: int, dwell: float, tick: float,
               settle_velocity: float, duration: float, **more: Any) -> dict[str, Any]:
    """The START description of an attention run (docs/recording.md)."""
    return {"scenario": scenario.name, "policy": policy, "seed": seed, "dwell_s": dwell,
            "tick_s": tick, "settle_velocity": settle_velocity, "moving": scenario.moving,
            "duration_s": duration, **more}


# The summary keys that the replay computes again from the recorded samples and events;
# every other key of a run's summary goes into END as it is.
_DERIVED = ("scenario", "policy", "duration_s", "points", "attended", "unattended_s",
            "unattended_observed_s", "unattended_in_reach_max_s", "epoch_times_s",
            "epoch_rotation_rad", "fovea_fraction", "observed_fraction", "rotation_rad",
            "tracking_error_rad", "unreachable", "unreachable_reasons", "ignored", "watchdog",
            "per_point_max_s",
            "per_point_max_observed_s", "cycles", "samples", "tick_s", "dwell_s", "seed",
            "moving", "wall_s")


def end_data(t0: float | None, t_end: float | None, summary: dict[str, Any],
             policy: Any = None) -> dict[str, Any]:
    """The END description of an attention run (docs/recording.md): the metrics' interval
    on the run's clock, what the summary says that no sample holds, a planner's plan."""
    from attention.trials.experiments import plan_data

    return {"t0": t0, "t": t_end, "duration_s": summary["duration_s"],
            "wall_s": summary["wall_s"], "cycles": summary["cycles"],
            "points_ever_unreachable": summary["unreachable"],
            "extra": {k: v for k, v in summary.items() if k not in _DERIVED},
            "plan": plan_data(policy) if policy is not None else None}


def format_summary(s: dict) -> str:
    u, o = s["unattended_s"], s["unattended_observed_s"]
    epochs = s["epoch_times_s"]
    ep = (f"{len(epochs)} complete, mean {sum(epochs) / len(epochs):.1f} s, "
          f"max {max(epochs):.1f} s") if epochs else "none complete"
    lines = [
        f"scenario {s['scenario']}  policy {s['policy']}  "
        f"{s['duration_s']:.0f} s simulated in {s['wall_s']:.2f} s"
        + (f"  ({s['dynamics']} dynamics{', ' + s['load'] if s.get('load') else ''})"
           if "dynamics" in s else ""),
        f"  points held (most at once)  {s['points']}",
        f"  attend events               {s['attended']}",
        f"  unattended (seen)  s        max {u['max']:6.2f}  mean {u['mean']:6.2f}  "
        f"median {u['median']:6.2f}",
        f"  unattended (observed)  s    max {o['max']:6.2f}  mean {o['mean']:6.2f}  "
        f"median {o['median']:6.2f}",
        f"  epochs                      {ep}",
        f"  time with a point in fovea  {100 * s['fovea_fraction']:.1f} %",
        f"  neck rotation               {s['rotation_rad']:.1f} rad",
    ]
    track = s.get("tracking_error_rad")
    if track is not None:
        lines.append(f"  tracking error (moving)     mean {track['mean']:.3f}  "
                     f"max {track['max']:.3f} rad")
    if s.get("lower_bound_s") is not None:
        ratio = s.get("bound_ratio")  # null for a bound of 0 s (one point, say)
        lines.append(f"  lower bound of max (dwell)  {s['lower_bound_s']:.2f} s  "
                     f"(max / bound {'-' if ratio is None else f'{ratio:.2f}'})")
    if s["unreachable"]:
        lines.append(f"  unreachable points          {', '.join(s['unreachable'])}")
    for e in s.get("ignored", []):
        lines.append(f"  ignored want_see            {e['node']} ({e['type']}): {e['reason']}")
    if s.get("watchdog"):
        lines.append(f"  watchdog (head late)        {s['watchdog']}")
    return "\n".join(lines)
