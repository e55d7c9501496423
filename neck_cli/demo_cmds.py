"""``neck demo``: the paper's experiments on the emulated head; a table in the shape of its
Table 1, the paper's claims checked one by one, the figures and ``results.json``.

    neck demo [--out DIR] [--duration S | --quick] [--jobs N] [--head NAME|FILE]
              [--dynamics {ideal,motor}] [--load {horn,camera}]

An ``--out`` that cannot be a writable directory, or a ``--head`` that is neither a preset
nor a valid head file, is exit 2, checked before any trial runs.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import textwrap
import time
from pathlib import Path
from typing import Any

from neck_cli.common import add_dynamics_options, dynamics_problem
from neck_cli.exits import EXIT_FAIL, EXIT_OK, EXIT_USAGE

QUICK_S = 12.0

_SCENE_LABEL = {
    "exp1": "experiment 1: two tables, table 2's want_see off/on every 30 s",
    "exp2_one_table": "experiment 2: one table",
    "exp2_two_tables": "experiment 2: two tables",
    "exp2_three_tables": "experiment 2: three tables",
}


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo",
        help="run the paper's experiments on the emulated head; print Table 1, write figures",
        description="Run experiment 1 and experiment 2 (one, two and three tables) of the paper "
                    "with the paper, round-robin, scan and coverage policies on the emulated "
                    "head in simulated time; print a table in the shape of the paper's Table 1 "
                    "with the lower bound of each scene, and write the figures (PNG) and the "
                    "numbers (results.json) into a directory.")
    p.add_argument("--out", metavar="DIR", default="neck-demo",
                   help="output directory (default: ./neck-demo)")
    length = p.add_mutually_exclusive_group()
    length.add_argument("--duration", type=float, metavar="S",
                        help="simulated seconds per trial (default: the scenarios' 120 s)")
    length.add_argument("--quick", action="store_true",
                        help=f"{QUICK_S:g} s trials: a smoke test of the whole pipeline")
    p.add_argument("--jobs", type=int, default=2, metavar="N",
                   help="worker processes for the trials (default 2; 1: in this process)")
    p.add_argument("--head", metavar="NAME|FILE", default=None,
                   help="the head every scene runs on: a preset (default, tiago: the paper's "
                        "robot) or a head file (default: the scenes' own, the demo head)")
    add_dynamics_options(p)
    p.set_defaults(func=run_demo)


def _fmt(v: Any, width: int, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-".rjust(width)
    if isinstance(v, int):
        return str(v).rjust(width)
    return f"{v:{width}.{digits}f}"


def _max(v: Any, duration: float | None) -> str:
    """A max unattended time; "never" when it is the whole trial (some point was never
    seen or observed, so its interval ran from the start to the end)."""
    if isinstance(v, (int, float)) and duration and v >= duration - 1e-6:
        return f"{'never':>8}"
    return _fmt(v, 8)


def format_table(results: dict[str, Any], rows: list[dict[str, Any]]) -> str:
    dur = results.get("duration_s")
    lines = [
        f"Table 1 (the paper's shape): time a point stays unattended, in seconds, "
        f"{dur:g} s trials, dwell {results['dwell_s']:g} s"
        + (f", {results['dynamics']} dynamics" if results.get("dynamics") else "")
        + (f" ({results['load']})" if results.get("load") else ""),
        "  seen = in the fovea; observed = in the fovea with the neck settled; attends = "
        "attend events (a point credited, again each round); bound = lower bound on the max "
        "for any schedule;",
        f"  never = some point was never seen or observed: unattended the whole {dur:g} s",
        "",
        f"  {'policy':<13}{'seen:':>7}{'mean':>7}{'median':>8}{'max':>8}"
        f"{'observed:':>11}{'mean':>7}{'median':>8}{'max':>8}"
        f"{'attends':>10}{'bound':>8}{'max/bound':>11}",
    ]
    scene = None
    for r in rows:
        if r["scene"] != scene:
            scene = r["scene"]
            label = _SCENE_LABEL.get(scene, scene)
            lines.append(f"{scene} - {label} ({r['points']} points at most)")
        lines.append(
            f"  {r['policy']:<13}{'':>7}{_fmt(r['seen_mean'], 7)}{_fmt(r['seen_median'], 8)}"
            f"{_max(r['seen_max'], dur)}{'':>11}{_fmt(r['observed_mean'], 7)}"
            f"{_fmt(r['observed_median'], 8)}{_max(r['observed_max'], dur)}"
            f"{_fmt(r['attended'], 10)}{_fmt(r['lower_bound_s'], 8)}"
            f"{_fmt(r['max_over_bound'], 11)}")
    lines += ["", "Coverage vs the paper's policy (max unattended, seen):"]
    by = {(r["scene"], r["policy"]): r for r in rows}
    for s in results["scenes"]:
        c, p = by.get((s, "coverage")), by.get((s, "paper"))
        if c and p and p["seen_max"] > 0:
            lines.append(f"  {s:<19} {c['seen_max']:6.2f} s vs {p['seen_max']:6.2f} s  "
                         f"= {c['seen_max'] / p['seen_max']:.2f} of the paper's")
    lines += ["",
              "The bound is for dwell-credited attention (a rest of one dwell with the point in "
              "the fovea); 'seen' also",
              "counts points passing through the fovea during moves, so a max can come out a "
              "little below it. exp1's bound",
              "is the largest of its static phases' bounds (20, 10, 20, 10 points)."]
    return "\n".join(lines)


def claims_of(results: dict[str, Any]) -> list[dict[str, Any]]:
    """The paper's claims on these runs: as its text's policies, then as its code's."""
    from attention.trials.claims import CODE_ROLES, compute_claims

    return compute_claims(results) + compute_claims(results, CODE_ROLES)


def format_claims(claims: list[dict[str, Any]]) -> str:
    lines = ["The paper's claims (section 5), checked on these runs "
             "(docs/reproduction.md: each rule, and why one fails):"]
    for c in claims:
        lines.append(f"  {'holds' if c['holds'] else 'FAILS':<6} {c['id']:<38} {c['source']}")
        for what in ("paper", "ours"):
            lines.append(textwrap.fill(f"{what + ':':<6} {c[what]}", width=100,
                                       initial_indent=" " * 9, subsequent_indent=" " * 16))
    held = sum(c["holds"] for c in claims)
    lines.append(f"  {held} of {len(claims)} hold")
    return "\n".join(lines)


def _out_problem(out: Path) -> str | None:
    """Why ``out`` cannot be the output directory, or None: it, or else its nearest existing
    parent (where it would be created), must be a writable directory."""
    if out.exists() and not out.is_dir():
        return f"{out} exists and is not a directory"
    at = out
    while not at.exists():
        if at.parent == at:
            break
        at = at.parent
    if not at.is_dir():
        return f"{at} is not a directory, so {out} cannot be created in it"
    if not os.access(at, os.W_OK | os.X_OK):
        return f"{at} is not writable"
    return None


def run_demo(args: argparse.Namespace) -> int:
    from attention.trials.experiments import run_grid, table_rows

    duration = QUICK_S if args.quick else args.duration
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        print(f"neck demo: --duration must be a positive number of seconds, got {duration}",
              file=sys.stderr)
        return EXIT_USAGE
    if args.jobs < 1:
        print(f"neck demo: --jobs must be >= 1, got {args.jobs}", file=sys.stderr)
        return EXIT_USAGE
    problem = dynamics_problem(args)
    if problem:
        print(f"neck demo: {problem}", file=sys.stderr)
        return EXIT_USAGE
    load = args.load or ("horn" if args.dynamics == "motor" else None)
    head = None
    if args.head is not None:
        from neck_driver.errors import ConfigError
        from neck_driver.presets import load_head

        try:
            head = load_head(args.head)
        except ConfigError as exc:
            print(f"neck demo: bad --head: {exc}", file=sys.stderr)
            return EXIT_USAGE
    out = Path(args.out)
    problem = _out_problem(out)
    if problem:
        print(f"neck demo: --out must be a directory (existing or to be created) that can be "
              f"written: {problem}", file=sys.stderr)
        return EXIT_USAGE
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        print(f"neck demo: cannot create {out}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_FAIL
    jobs = max(1, min(args.jobs, os.cpu_count() or 1))
    t0 = time.perf_counter()
    from attention.trials.experiments import POLICIES, SCENES

    print(f"neck demo: {len(POLICIES) * len(SCENES)} trials "
          f"({'scenario length' if duration is None else f'{duration:g} s'} simulated each) "
          f"on {jobs} process{'es' if jobs > 1 else ''}"
          f"{'' if args.head is None else f', head {args.head}'} ...", file=sys.stderr)

    def progress(done: int, total: int, run: dict[str, Any]) -> None:
        s = run["summary"]
        print(f"  [{done:2d}/{total}] {run['scene']:<18} {run['policy']:<12} "
              f"{s['duration_s']:5.0f} s simulated in {run['wall_s']:4.1f} s   "
              f"max unattended {s['unattended_s']['max']:5.1f} s   "
              f"(elapsed {time.perf_counter() - t0:4.1f} s)", file=sys.stderr, flush=True)

    results = run_grid(duration=duration, jobs=jobs, head=head, progress=progress,
                       dynamics=args.dynamics, load=load)
    rows = table_rows(results)
    results["head"] = args.head or "scenes"
    results["table"] = rows
    results["claims"] = claims_of(results)
    results["figures"] = []
    results["wall_s"] = time.perf_counter() - t0
    # The table and every number first: no result is lost to a drawing that fails.
    print(format_table(results, rows))
    print()
    print(format_claims(results["claims"]))
    print()
    if not _write_results(results, out):
        return EXIT_FAIL
    print("  figures ...", file=sys.stderr, flush=True)
    try:
        from attention.trials.figures import write_figures

        figures = write_figures(results, out)
    except ImportError as exc:
        print(f"neck demo: cannot draw the figures ({exc}); install the package's "
              f"dependencies (pip install -e .). The table is above and every number is in "
              f"{out / 'results.json'}", file=sys.stderr)
        return EXIT_FAIL
    except OSError as exc:
        print(f"neck demo: cannot write the figures into {out}: {exc.strerror or exc}; every "
              f"number is in {out / 'results.json'}", file=sys.stderr)
        return EXIT_FAIL
    results["figures"] = [p.name for p in figures]
    results["wall_s"] = time.perf_counter() - t0
    if not _write_results(results, out):
        return EXIT_FAIL
    print(f"Wrote {out / 'results.json'} and {len(figures)} figures in {out}/: "
          + ", ".join(p.name for p in figures))
    print(f"({results['wall_s']:.1f} s wall time)")
    return EXIT_OK


def _write_results(results: dict[str, Any], out: Path) -> bool:
    from neck_driver.files import atomic_write_text

    try:
        atomic_write_text(out / "results.json",
                          json.dumps(results, indent=1, allow_nan=False) + "\n")
    except OSError as exc:
        print(f"neck demo: cannot write into {out}: {exc.strerror or exc}", file=sys.stderr)
        return False
    return True
