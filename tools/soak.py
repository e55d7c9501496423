"""Soak test: hours of simulated attention under faults, with everything checked as it runs.

Runs the whole simulated stack (``attention.trials.simulate.Simulation``: graph, clients, server
with its fault policy, a real ``Neck`` on ``fake://``, emulated servos, ``SimClock``) for
``--hours`` simulated hours under a damaged line - ``--byte-error`` of the reply bytes
corrupted, ``--drop`` of the replies lost, some garbage before replies and truncated ones -
with a servo vanishing for ``--vanish-s`` (1.5 s) every ``--vanish-every`` seconds
(alternating pan and tilt; the suite tests a 2 s vanish on a clean line: with 1 % byte
errors on top, the first reply after the return may be damaged and a 2 s outage then uses
up the fault policy's 2 s grace period)
and an overload latched every ``--overload-every`` seconds (the policy recovers it), and a
baseline of ``--baseline-hours`` without any fault in the same invocation. The hours are
split into continuous runs over ``--jobs`` processes.

Checked throughout (``tests/reliability/trials.py``): every attend event against the
emulated servos' physical positions and the head's kinematics (a false one is "lost"), and
every instruction on the wire by ``tests/reliability/wire.py`` (drained at every sample, so
no history accumulates). The report: simulated hours, faults injected by kind, faults
survived, retries, what the loop rode out (missing samples, failed cycles, resumed
decisions, extended dwells), recoveries, max unattended time and attend events per hour
under faults versus without and their ratios (``attention_ratio``: ``max_unattended``,
faults over fault-free; ``attend_rate``, faults over fault-free), peak memory, and whether
anything unsafe was ever written.

    python tools/soak.py [--hours 8] [--baseline-hours H] [--jobs 2] [--scene exp1]
                         [--policy paper] [--seed 0] [--byte-error P] [--drop P]
                         [--max-unattended-ratio 1.3] [--min-attend-rate 0.8] [--json]

Exit status 0 when nothing was unsafe, nothing lost (every run completed, no false attend
event) and attention held up under the faults (max unattended at most
``--max-unattended-ratio`` times the fault-free run's, attend events at least
``--min-attend-rate`` of its rate; not checked without a baseline), 1 otherwise.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import multiprocessing
import resource
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests" / "reliability"))

HOUR = 3600.0


def _events(duration: float, vanish_every: float, overload_every: float, offset: float,
            vanish_s: float):
    """(time, action) of the scheduled faults of one run."""
    from neck_driver.control_table import HW_OVERLOAD

    out = []
    if vanish_every > 0:
        k = 0
        t = vanish_every / 2 + offset
        while t < duration - 5.0:
            sid = 1 + k % 2

            def vanish(sim, sid=sid):
                sim.bus.vanish(sid, vanish_s)
            vanish.__name__ = "vanish"
            out.append((t, vanish))
            t += vanish_every
            k += 1
    if overload_every > 0:
        k = 0
        t = overload_every / 3 + offset
        while t < duration - 5.0:
            sid = 2 - k % 2

            def overload(sim, sid=sid):
                sim.bus.servo(sid).trip_alert(HW_OVERLOAD)
            overload.__name__ = "overload"
            out.append((t, overload))
            t += overload_every
            k += 1
    return out


def _job(spec: dict) -> dict:
    logging.disable(logging.WARNING)   # the fault policy logs every ridden-out failure
    import trials  # on sys.path: tests/reliability

    events = _events(spec["duration"], spec["vanish_every"], spec["overload_every"],
                     spec["offset"], spec["vanish_s"]) if spec["faulty"] else []
    result = trials.run_trial(spec["duration"], scene=spec["scene"], policy=spec["policy"],
                              seed=spec["seed"], byte_error=spec["byte_error"],
                              drop=spec["drop"], garbage=spec["garbage"],
                              truncate=spec["truncate"], events=events)
    rep = result.report
    rep["faulty"] = spec["faulty"]
    rep["seed"] = spec["seed"]
    rep["false_attend_examples"] = [list(map(str, f)) for f in result.genuine.false[:3]]
    rep["wire_violation_examples"] = [str(v) for v in result.wire.violations[:3]]
    rep["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return rep


def _split(hours: float, jobs: int) -> list[float]:
    n = max(1, jobs)
    return [hours * HOUR / n] * n if hours > 0 else []


def _sum(reports, *keys):
    total = 0
    for r in reports:
        v = r
        for k in keys:
            v = v.get(k, 0) if isinstance(v, dict) else 0
        total += v or 0
    return total


def attention(faulty: list[dict], base: list[dict], args) -> tuple[dict, dict, bool | None]:
    """Attend events per hour under faults and without, the ratios faults / fault-free of
    the max unattended time and of the attend rate, and whether they are within the
    limits (``None``: no baseline, or no faulty run, to compare)."""
    hours = {"faults": sum(r["simulated_s"] for r in faulty) / HOUR,
             "baseline": sum(r["simulated_s"] for r in base) / HOUR}
    rates = {k: (_sum(runs, "attended") / hours[k] if hours[k] > 0 else None)
             for k, runs in (("faults", faulty), ("baseline", base))}
    worst = {k: max((r["max_unattended_s"] for r in runs), default=None)
             for k, runs in (("faults", faulty), ("baseline", base))}
    ratio: dict[str, float | None] = {"max_unattended": None, "attend_rate": None}
    if worst["faults"] is not None and worst["baseline"]:
        ratio["max_unattended"] = worst["faults"] / worst["baseline"]
    if rates["faults"] is not None and rates["baseline"]:
        ratio["attend_rate"] = rates["faults"] / rates["baseline"]
    if ratio["max_unattended"] is None or ratio["attend_rate"] is None:
        return rates, ratio, None
    ok = (ratio["max_unattended"] <= args.max_unattended_ratio
          and ratio["attend_rate"] >= args.min_attend_rate)
    return rates, ratio, ok


def summarize(faulty: list[dict], base: list[dict], wall: float, args) -> dict:
    inj_keys = ("corrupted_bytes", "corrupted_replies", "dropped_replies", "garbage_replies",
                "truncated_replies")
    injected = {k: _sum(faulty, "injected", k) for k in inj_keys}
    events = [e for r in faulty for e in r["injected"]["events"]]
    injected[f"servo_vanished_{args.vanish_s:g}s"] = events.count("vanish")
    injected["overload_alerts"] = events.count("overload")
    replies = _sum(faulty, "injected", "replies")
    completed = [r for r in faulty if r["error"] is None]
    # A fault is survived when the run went on after it: all of them in a completed run;
    # in a run that ended, none are counted (conservative).
    survived = sum(sum(r["injected"][k] for k in inj_keys) + len(r["injected"]["events"])
                   for r in completed)
    total = sum(v for k, v in injected.items())
    false = _sum(faulty + base, "false_attends")
    unsafe = any(not r["wire"]["safe"] for r in faulty + base)
    lost = len(faulty) - len(completed) + sum(1 for r in base if r["error"]) + false
    rates, ratio, attention_ok = attention(faulty, base, args)
    return {
        "simulated_hours": sum(r["simulated_s"] for r in faulty) / HOUR,
        "baseline_hours": sum(r["simulated_s"] for r in base) / HOUR,
        "runs": len(faulty), "runs_completed": len(completed),
        "baseline_runs": len(base),
        "wall_s": wall,
        "run_wall_s": {"faults": [round(r["wall_s"], 1) for r in faulty],
                       "baseline": [round(r["wall_s"], 1) for r in base]},
        "jobs": args.jobs,
        "scene": args.scene, "policy": args.policy,
        "line": {"byte_error": args.byte_error, "drop": args.drop, "garbage": args.garbage,
                 "truncate": args.truncate, "replies": replies},
        "faults_injected": injected,
        "faults_injected_total": total,
        "faults_survived": survived,
        "retries": _sum(faulty, "bus", "retries"),
        "timeouts": _sum(faulty, "bus", "timeouts"),
        "corrupt_replies_detected": _sum(faulty, "bus", "corrupt"),
        "fast_read_fallbacks": _sum(faulty, "bus", "fast_fallbacks"),
        "failed_transactions": _sum(faulty, "faults", "failed_cycles"),
        "missing_samples_ridden_out": _sum(faulty, "faults", "missed_samples"),
        "failed_cycles_ridden_out": _sum(faulty, "faults", "cycles_ended"),
        "decisions_resumed": _sum(faulty, "faults", "resumed"),
        "dwells_extended": _sum(faulty, "faults", "extended_dwells"),
        "stalls": _sum(faulty, "faults", "stalls"),
        "recoveries": {
            "outages_resumed": _sum(faulty, "faults", "outages"),
            "reconfigured": _sum(faulty, "faults", "reconfigured"),
            "alerts_recovered": _sum(faulty, "faults", "recoveries"),
        },
        "longest_outage_s": max((r["faults"]["longest_outage_s"] for r in faulty), default=0.0),
        "max_unattended_s": {
            "faults": max((r["max_unattended_s"] for r in faulty), default=0.0),
            "baseline": max((r["max_unattended_s"] for r in base), default=0.0)},
        "mean_unattended_s": {
            "faults": (sum(r["mean_unattended_s"] for r in faulty) / len(faulty)) if faulty
            else 0.0,
            "baseline": (sum(r["mean_unattended_s"] for r in base) / len(base)) if base
            else 0.0},
        "attend_events": {"faults": _sum(faulty, "attended"),
                          "baseline": _sum(base, "attended")},
        "attend_events_per_hour": rates,
        "attention_ratio": ratio,
        "attention_ok": attention_ok,
        "attention_limits": {"max_unattended": args.max_unattended_ratio,
                             "attend_rate": args.min_attend_rate},
        "false_attend_events": false,
        "watchdog_events": {"faults": _sum(faulty, "watchdog"), "baseline": _sum(base, "watchdog")},
        "wire": {"instructions_checked": _sum(faulty + base, "wire", "instructions"),
                 "goals_checked": _sum(faulty + base, "wire", "goals"),
                 "eeprom_writes": _sum(faulty + base, "wire", "eeprom_writes"),
                 "violations": sum(sum(r["wire"]["violations"].values())
                                   for r in faulty + base),
                 "examples": [v for r in faulty + base for v in r["wire_violation_examples"]]},
        "unsafe_written": unsafe,
        "lost": lost,
        "run_errors": [r["error"] for r in faulty + base if r["error"]],
        "peak_rss_mb": max([r["peak_rss_mb"] for r in faulty + base]
                           + [resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0]),
        "ok": not unsafe and lost == 0 and attention_ok is not False,
    }


def _num(v: float | None, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def format_report(s: dict) -> str:
    inj = s["faults_injected"]
    mu, mm = s["max_unattended_s"], s["mean_unattended_s"]
    rec = s["recoveries"]
    rate, ratio, lim = s["attend_events_per_hour"], s["attention_ratio"], s["attention_limits"]
    lines = [
        f"soak: {s['simulated_hours']:.2f} simulated hours under faults + "
        f"{s['baseline_hours']:.2f} baseline hours ({s['scene']}, {s['policy']}) in "
        f"{s['wall_s']:.0f} s wall on {s['jobs']} processes",
        f"  runs completed              {s['runs_completed']} of {s['runs']} (wall s per run: "
        f"faults {s['run_wall_s']['faults']}, baseline {s['run_wall_s']['baseline']})",
        f"  line                        {100 * s['line']['byte_error']:g} % of reply bytes "
        f"corrupted, {100 * s['line']['drop']:g} % of replies dropped, "
        f"{100 * s['line']['garbage']:g} % garbage, {100 * s['line']['truncate']:g} % truncated "
        f"({s['line']['replies']} replies)",
        "  faults injected             " + ", ".join(f"{k} {v}" for k, v in inj.items()),
        f"  faults survived             {s['faults_survived']} of {s['faults_injected_total']}",
        f"  retries                     {s['retries']} (timeouts {s['timeouts']}, corrupt "
        f"replies {s['corrupt_replies_detected']}, fast-read fallbacks "
        f"{s['fast_read_fallbacks']})",
        f"  ridden out                  {s['failed_transactions']} failed transactions: "
        f"{s['missing_samples_ridden_out']} missing samples, "
        f"{s['failed_cycles_ridden_out']} failed cycles ({s['decisions_resumed']} decisions "
        f"resumed); {s['dwells_extended']} dwells extended, {s['stalls']} stalls",
        f"  recoveries                  outages resumed {rec['outages_resumed']}, "
        f"reconfigured {rec['reconfigured']}, alerts recovered {rec['alerts_recovered']}; "
        f"longest outage {s['longest_outage_s']:.2f} s",
        f"  max unattended  s           faults {mu['faults']:.2f}   baseline {mu['baseline']:.2f}",
        f"  mean unattended s           faults {mm['faults']:.2f}   baseline {mm['baseline']:.2f}",
        f"  attend events               faults {s['attend_events']['faults']}   baseline "
        f"{s['attend_events']['baseline']}; false {s['false_attend_events']}",
        f"  attend events per hour      faults {_num(rate['faults'], '.0f')}   baseline "
        f"{_num(rate['baseline'], '.0f')}",
        f"  attention, faults/baseline  max unattended {_num(ratio['max_unattended'], '.3f')}x "
        f"(limit {lim['max_unattended']:g}x), attend rate {_num(ratio['attend_rate'], '.3f')} "
        f"(limit {lim['attend_rate']:g}): " + {True: "ok", False: "FAILED",
                                              None: "not checked (no baseline)"}[
            s["attention_ok"]],
        f"  wire                        {s['wire']['instructions_checked']} instructions "
        f"checked, {s['wire']['goals_checked']} goals, {s['wire']['eeprom_writes']} EEPROM "
        f"writes; unsafe written: {'YES' if s['unsafe_written'] else 'no'}",
        f"  peak memory                 {s['peak_rss_mb']:.0f} MB (max RSS of a process)",
        f"  lost                        {s['lost']}" + (f" ({'; '.join(s['run_errors'])})"
                                                        if s["run_errors"] else ""),
        f"  verdict                     {'OK' if s['ok'] else 'FAILED'}",
    ]
    return "\n".join(lines)


def _number(lo: float, hi: float = math.inf, *, above: bool = False):
    """An argparse type: a number in [lo, hi] ((lo, hi] when ``above``)."""
    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        if not ((v > lo if above else v >= lo) and v <= hi):
            where = f"{'(' if above else '['}{lo:g}, {hi:g}]"
            raise argparse.ArgumentTypeError(f"must lie in {where}, got {text}")
        return v
    return parse


_positive = _number(0.0, above=True)
_nonnegative = _number(0.0)
_fraction = _number(0.0, 1.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    from attention.policies import policy_names

    ap.add_argument("--hours", type=_nonnegative, default=8.0,
                    help="simulated hours under faults (default 8; 0.25 is 15 minutes)")
    ap.add_argument("--baseline-hours", type=_nonnegative, default=None,
                    help="simulated hours without faults (default: --hours)")
    ap.add_argument("--jobs", type=int, default=2, help="processes (default 2)")
    ap.add_argument("--scene", default="exp1", help="bundled scene (default exp1)")
    ap.add_argument("--policy", default="paper", choices=policy_names(),
                    help="selection policy (default paper)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--byte-error", type=_fraction, default=0.01, metavar="P",
                    help="fraction of reply bytes corrupted (default 0.01)")
    ap.add_argument("--drop", type=_fraction, default=0.01, metavar="P",
                    help="fraction of replies dropped (default 0.01)")
    ap.add_argument("--garbage", type=_fraction, default=0.002, metavar="P",
                    help="fraction of replies with garbage before them (default 0.002)")
    ap.add_argument("--truncate", type=_fraction, default=0.002, metavar="P",
                    help="fraction of replies truncated (default 0.002)")
    ap.add_argument("--vanish-every", type=_nonnegative, default=600.0, metavar="S",
                    help="a servo vanishes every S seconds (default 600; 0: never)")
    ap.add_argument("--vanish-s", type=float, default=1.5, metavar="S",
                    help="how long a servo vanishes (default 1.5 s: within the 2 s grace "
                         "period, which a noisy line can use up)")
    ap.add_argument("--overload-every", type=_nonnegative, default=900.0, metavar="S",
                    help="an overload is latched every S seconds (default 900; 0: never)")
    ap.add_argument("--max-unattended-ratio", type=_positive, default=1.3, metavar="X",
                    help="verdict: max unattended under faults at most X times the "
                         "fault-free run's (default 1.3)")
    ap.add_argument("--min-attend-rate", type=_fraction, default=0.8, metavar="F",
                    help="verdict: attend events per hour under faults at least F of the "
                         "fault-free rate (default 0.8)")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    base_hours = args.hours if args.baseline_hours is None else args.baseline_hours
    common = dict(scene=args.scene, policy=args.policy, byte_error=0.0, drop=0.0, garbage=0.0,
                  truncate=0.0, vanish_every=args.vanish_every, vanish_s=args.vanish_s,
                  overload_every=args.overload_every)
    specs = []
    for i, d in enumerate(_split(args.hours, args.jobs)):
        specs.append(dict(common, duration=d, faulty=True, seed=args.seed + i,
                          offset=37.0 * i, byte_error=args.byte_error, drop=args.drop,
                          garbage=args.garbage, truncate=args.truncate))
    for i, d in enumerate(_split(base_hours, args.jobs)):
        specs.append(dict(common, duration=d, faulty=False, seed=args.seed + i, offset=0.0))
    wall0 = time.perf_counter()
    ctx = multiprocessing.get_context("fork")
    with ctx.Pool(max(1, args.jobs)) as pool:
        reports = pool.map(_job, specs, chunksize=1)
    wall = time.perf_counter() - wall0
    summary = summarize([r for r in reports if r["faulty"]],
                        [r for r in reports if not r["faulty"]], wall, args)
    print(json.dumps(summary) if args.json else format_report(summary))
    return 0 if summary["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
