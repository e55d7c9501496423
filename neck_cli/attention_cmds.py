"""``neck simulate``: run an attention scenario on the emulated head in simulated time.

    neck simulate SCENARIO [--policy NAME] [--duration S] [--head NAME|FILE] [--json]

SCENARIO is a scenario file or a bundled scene's name; the ``--policy`` choices come from
the policy registry; ``--head`` runs the scene on a preset head (``tiago``) or a head file
instead of its own. A bad scenario or argument exits 2 before anything runs. There is no
seed: a trial is deterministic (simulated clock, no noise, ties broken by arrival order),
so a seed would change nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from neck_cli.common import scenario_arg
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
    p.add_argument("--policy", choices=policy_names(), default="paper",
                   help="selection policy (default: paper)")
    p.add_argument("--duration", type=float, metavar="S",
                   help="simulated seconds (default: the scenario's duration)")
    p.add_argument("--head", metavar="NAME|FILE", default=None,
                   help="run on this head instead of the scenario's: a preset (default, "
                        "tiago) or a head file")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run_simulate)


def summary_reporters() -> list:
    """What ``neck simulate`` and ``neck run`` add to the trial's summary, the same for both
    (issue 8): the scene's lower bound (``lower_bound_s``, ``lower_bound``, ``bound_ratio``)."""
    from attention.trials.bounds import lower_bound_reporter

    return [lower_bound_reporter]


def run_simulate(args: argparse.Namespace) -> int:
    from attention.trials.scenario_file import ScenarioError, load_scenario, scenario_path
    from attention.trials.simulate import simulate

    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        print(f"neck simulate: --duration must be a positive number of seconds, "
              f"got {args.duration}", file=sys.stderr)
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
    result = simulate(scenario, args.policy, duration=args.duration,
                      reporters=summary_reporters())
    summary = result.summary()
    if args.json:
        print(json.dumps(summary, sort_keys=False))
    else:
        print(format_summary(summary))
    return EXIT_OK


def format_summary(s: dict) -> str:
    u, o = s["unattended_s"], s["unattended_observed_s"]
    epochs = s["epoch_times_s"]
    ep = (f"{len(epochs)} complete, mean {sum(epochs) / len(epochs):.1f} s, "
          f"max {max(epochs):.1f} s") if epochs else "none complete"
    lines = [
        f"scenario {s['scenario']}  policy {s['policy']}  "
        f"{s['duration_s']:.0f} s simulated in {s['wall_s']:.2f} s",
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
