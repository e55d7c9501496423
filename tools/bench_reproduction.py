#!/usr/bin/env python3
"""The reproduction of the paper's section 5, claim by claim, on both heads: every number of
docs/reproduction.md.

For each head (the demo head ``default`` and ``tiago``, the paper's robot): the baseline
grid - experiment 1 and experiment 2's three scenes, 2 min each, with the paper's three
policies as its text describes them and as its published code ran them - and then one
change at a time (attention.trials.reproduction.VARIANTS), each rerunning only the
policies it touches. Prints every claim (what the paper says, what we measure, whether it
holds) and, for each claim, the changes that make it hold or fail.

    python tools/bench_reproduction.py [--json] [--markdown] [--figure PNG]
                                       [--heads default,tiago] [--jobs N] [--duration S]
                                       [--variants K,...] [--from SAVED.json]

``--json`` prints the whole result (the baseline runs, every variant's claims) as one JSON
object; ``--markdown`` the tables of docs/reproduction.md; ``--figure`` writes the
sensitivity figure (docs/reproduction_sensitivity.png). About 400 trials of 2 minutes of
simulated time: a few minutes on 2 free cores (``--jobs 2``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from attention.trials.reproduction import VARIANTS, fixes, run_reproduction  # noqa: E402


def _claims_table(result: dict, suffix: str) -> list[str]:
    heads = list(result["heads"])
    head_cols = "".join(f" {h}: ours | holds |" for h in heads)
    lines = [f"| claim | source | the paper says |{head_cols}",
             "|---|---|---|" + "---|---|" * len(heads)]
    by_head = {h: {c["id"]: c for c in result["heads"][h]["baseline"]["claims"]}
               for h in heads}
    first = by_head[heads[0]]
    for cid, c in first.items():
        if cid.endswith(".code") != bool(suffix):
            continue
        cells = ""
        for h in heads:
            mine = by_head[h].get(cid)
            cells += (f" {mine['ours']} | {'yes' if mine['holds'] else '**no**'} |"
                      if mine else " - | - |")
        lines.append(f"| `{cid.removesuffix('.code')}` | {c['source']} | {c['paper']} |{cells}")
    return lines


def _fixes_table(result: dict) -> list[str]:
    heads = list(result["heads"])
    labels = {v["key"]: v["label"] for v in result["variants"]}
    lines = ["| claim | " + " | ".join(f"{h}: baseline, made to hold by / broken by"
                                         for h in heads) + " |",
             "|---|" + "---|" * len(heads)]
    per_head = {h: fixes(result["heads"][h]) for h in heads}
    base = {h: {c["id"]: c["holds"] for c in result["heads"][h]["baseline"]["claims"]}
            for h in heads}
    for cid in per_head[heads[0]]:
        cells = []
        for h in heads:
            f = per_head[h].get(cid, {"fixed_by": [], "broken_by": []})
            held = base[h].get(cid)
            if held:
                what = "holds; broken by " + (", ".join(f"`{k}`" for k in f["broken_by"])
                                              or "none")
            else:
                what = "**fails**; holds with " + (", ".join(
                    f"`{k}` ({labels[k]})" for k in f["fixed_by"]) or "no single change")
            cells.append(what)
        lines.append(f"| `{cid}` | " + " | ".join(cells) + " |")
    return lines


def markdown(result: dict) -> str:
    out = ["### The paper's text (policies `paper`, `round-robin`, `scan`)", ""]
    out += _claims_table(result, "")
    out += ["", "### Its code (policies `paper-code`, `round-robin-code`, `scan-code`)", ""]
    out += _claims_table(result, ".code")
    out += ["", "### One change at a time", ""]
    out += ["| change | factor | what |", "|---|---|---|"]
    out += [f"| `{v['key']}` | {v['factor']} | {v['label']} |" for v in result["variants"]]
    out += [""] + _fixes_table(result)
    return "\n".join(out)


def text(result: dict) -> str:
    lines = []
    for head, entry in result["heads"].items():
        lines.append(f"== head {head}")
        for c in entry["baseline"]["claims"]:
            lines.append(f"  {'holds' if c['holds'] else 'FAILS':<6} {c['id']:<38} {c['ours']}")
        lines.append("  changes:")
        for cid, f in fixes(entry).items():
            if f["fixed_by"] or f["broken_by"]:
                lines.append(f"    {cid:<38} holds with: {', '.join(f['fixed_by']) or '-'};"
                             f" fails with: {', '.join(f['broken_by']) or '-'}")
    lines.append(f"({result['trials']} trials in {result['wall_s']:.0f} s)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", action="store_true", help="print the whole result as JSON")
    ap.add_argument("--markdown", action="store_true", help="print docs/reproduction.md's tables")
    ap.add_argument("--figure", metavar="PNG", help="write the sensitivity figure here")
    ap.add_argument("--heads", default="default,tiago",
                    help="comma-separated presets (default: default,tiago)")
    ap.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    ap.add_argument("--duration", type=float, default=None,
                    help="simulated seconds per trial (default: the scenes' 120 s)")
    ap.add_argument("--variants", default=None,
                    help="comma-separated variant keys (default: all)")
    ap.add_argument("--from", dest="source", metavar="JSON", default=None,
                    help="print or draw a result saved by --json instead of running")
    args = ap.parse_args(argv)
    if args.source:
        try:
            saved = json.loads(Path(args.source).read_text())
        except (OSError, ValueError) as exc:
            ap.error(f"--from {args.source}: not a saved result ({exc})")
        return _output(saved, args)
    heads = [h for h in args.heads.split(",") if h]
    variants = VARIANTS
    if args.variants:
        keys = args.variants.split(",")
        unknown = sorted(set(keys) - {v.key for v in VARIANTS})
        if unknown:
            ap.error(f"unknown variants {', '.join(unknown)}; known: "
                     f"{', '.join(v.key for v in VARIANTS)}")
        variants = tuple(v for v in VARIANTS if v.key in keys)
    t0 = time.perf_counter()

    def progress(done: int, total: int, run: dict) -> None:
        if done % 25 == 0 or done == total:
            print(f"  {done}/{total} trials ({time.perf_counter() - t0:.0f} s)",
                  file=sys.stderr, flush=True)

    count = [0]

    def counted(done: int, total: int, run: dict) -> None:
        count[0] = total
        progress(done, total, run)

    result = run_reproduction(heads, variants, duration=args.duration, jobs=args.jobs,
                              progress=counted)
    result["trials"] = count[0]
    return _output(result, args)


def _output(result: dict, args: argparse.Namespace) -> int:
    if args.figure:
        from attention.trials.reproduction_figure import write_sensitivity_figure

        write_sensitivity_figure(result, args.figure)
    if args.json:
        print(json.dumps(result, allow_nan=False))
    elif args.markdown:
        print(markdown(result))
    else:
        print(text(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
