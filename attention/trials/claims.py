"""The quantitative and comparative claims of the paper's section 5, checked on our runs.

:func:`compute_claims` reads a grid of runs (the shape of
:func:`attention.trials.experiments.run_grid`) and returns one record per claim:
``{"id", "source", "text", "paper", "ours", "holds", "rule", "values", "policies"}`` -
what the paper says (its words), what we measured (from the runs, never typed in),
whether it holds by the stated ``rule``, and the numbers behind it. A claim whose runs are
missing from the grid is left out; one whose runs hold no data (no epoch completed, say)
does not hold. The words "much", "by far" and "significantly" are read as a ratio of at
least :data:`MUCH`, "around" as within :data:`AROUND` of the value, "virtually all" as
:data:`VIRTUALLY_ALL` of the cases; ``values`` has the raw ratios for any other reading.

Figures 6-8 are experiment 1's (``exp1``: an epoch belongs to the one- or two-table
phase it ends in; epochs a removal cut short are left out), Table 1 experiment 2's
(every ``exp2_*`` scene of the grid: a claim holds when it holds in each). ``roles`` maps
the paper's three policies to the runs that play them: the text's (:data:`TEXT_ROLES`)
or its code's (:data:`CODE_ROLES`, ids suffixed ``.code``). ``counting`` says what Table 1
counts: ``"credits"`` (attend events as the server credits them, unattended = out of the
fovea), ``"entries"`` (a point entering the fovea is an attend event), ``"code-log"``
(the published code's log: comebacks into the whole image after more than 1 s) or
``"credit-gaps"`` (credits, and the unattended time is the gap between two credits).
"""

from __future__ import annotations

import statistics
from collections.abc import Callable
from typing import Any

__all__ = ["AROUND", "CODE_ROLES", "COUNTINGS", "MUCH", "TEXT_ROLES", "VIRTUALLY_ALL",
           "compute_claims", "phase_epochs"]

MUCH = 1.25
AROUND = 0.25
VIRTUALLY_ALL = 0.9
FOVEA_POINTS = 0.10          # "significantly worse" share of time: 10 percentage points
TEXT_ROLES = {"paper": "paper", "rr": "round-robin", "scan": "scan"}
CODE_ROLES = {"paper": "paper-code", "rr": "round-robin-code", "scan": "scan-code"}
COUNTINGS = ("credits", "entries", "code-log", "credit-gaps")
EXP1 = "exp1"
ROLES = ("paper", "rr", "scan")

Runs = dict[str, dict[str, Any]]


def _fmt(v: float | None, unit: str = "s") -> str:
    return "-" if v is None else f"{v:.1f}{(' ' + unit) if unit else ''}"


def _median(v: list[float]) -> float | None:
    return statistics.median(v) if v else None


def phase_epochs(entry: dict[str, Any], run: dict[str, Any]) -> dict[str, list[dict]]:
    """``{"one": [...], "two": [...]}``: the run's epochs that end in a phase with the
    fewest (one table) or the most points (two tables) of the scene - where Fig. 7 marks
    them - leaving out those ended by a removal (at a phase's end: cut short, not done)."""
    phases = [p for p in entry.get("phases") or [] if p["points"] > 0]
    out: dict[str, list[dict]] = {"one": [], "two": []}
    if not phases:
        return out
    lo, hi = min(p["points"] for p in phases), max(p["points"] for p in phases)
    for e in run["epochs"]:
        for p in phases:
            if p["start_s"] + 1e-6 < e["end"] < p["end_s"] - 1e-6:
                if p["points"] == lo:
                    out["one"].append(e)
                elif p["points"] == hi:
                    out["two"].append(e)
    return out


class _Grid:
    """The runs of one grid as the claims read them."""

    def __init__(self, results: dict[str, Any], roles: dict[str, str], counting: str):
        if counting not in COUNTINGS:
            raise ValueError(f"counting must be one of {', '.join(COUNTINGS)}, got {counting!r}")
        self.scenes = results["scenes"]
        self.roles = roles
        self.counting = counting
        self.exp2 = [s for s in self.scenes if s.startswith("exp2")]

    def run(self, scene: str, role: str) -> dict[str, Any] | None:
        entry = self.scenes.get(scene)
        return None if entry is None else entry["policies"].get(self.roles[role])

    def summary(self, scene: str, role: str) -> dict[str, Any]:
        run = self.run(scene, role)
        assert run is not None          # compute_claims checked
        return run["summary"]

    def all_epochs(self, scene: str, role: str) -> list[dict[str, float]]:
        run = self.run(scene, role)
        assert run is not None
        return run["epochs"]

    def has(self, scenes: list[str], roles: tuple[str, ...]) -> bool:
        return bool(scenes) and all(self.run(s, r) is not None for s in scenes for r in roles)

    def table1(self, scene: str, role: str) -> dict[str, float]:
        run = self.run(scene, role)
        assert run is not None
        s, c = run["summary"], run.get("counts") or {}
        if self.counting == "code-log":
            u = c["code_log_unattended_s"]
            return {"mean": u["mean"], "median": u["median"], "max": u["max"],
                    "attends": c["code_log_entries"]}
        u = c["credit_gap_s"] if self.counting == "credit-gaps" else s["unattended_s"]
        attends = c["fovea_entries"] if self.counting == "entries" else s["attended"]
        return {"mean": u["mean"], "median": u["median"], "max": u["max"], "attends": attends}

    def epochs(self, role: str, phase: str) -> list[float]:
        run = self.run(EXP1, role)
        assert run is not None
        return [e["time"] for e in phase_epochs(self.scenes[EXP1], run)[phase]]


def _claim(cid: str, source: str, text: str, paper: str, rule: str, ours: str, holds: bool,
           values: dict[str, Any]) -> dict[str, Any]:
    return {"id": cid, "source": source, "text": text, "paper": paper, "ours": ours,
            "holds": bool(holds), "rule": rule, "values": values}


def _label(scene: str) -> str:
    return {"exp2_one_table": "1 table", "exp2_two_tables": "2 tables",
            "exp2_three_tables": "3 tables"}.get(scene, scene)


# -- Figures 6-8 (experiment 1) --------------------------------------------------------------

def _fig6(g: _Grid) -> dict[str, Any]:
    f = {r: g.summary(EXP1, r)["fovea_fraction"] for r in ROLES}
    gap = min(f["paper"], f["rr"]) - f["scan"]
    return _claim(
        "fig6_scan_worst_fovea", "Fig. 6",
        "As expected, the Scan approach is significantly worse than the others.",
        "scan has the lowest share of time with a point in the fovea, by far",
        f"scan's share at least {100 * FOVEA_POINTS:.0f} points below each other's",
        f"scan {100 * f['scan']:.0f} %, paper {100 * f['paper']:.0f} %, round robin "
        f"{100 * f['rr']:.0f} %", gap >= FOVEA_POINTS, {"fovea_fraction": f, "gap": gap})


def _fig7_one(g: _Grid) -> dict[str, Any]:
    ep = g.epochs("paper", "one")
    med = _median(ep)
    ok = med is not None and abs(med - 5.0) <= AROUND * 5.0
    ours = (f"median {med:.1f} s over {len(ep)} epochs ({min(ep):.1f}-{max(ep):.1f} s)"
            if ep else "no epoch completed within a one-table phase")
    return _claim(
        "fig7_one_table_about_5s", "Fig. 7",
        "The system proposed shows times of around 5 s when there is only one table active.",
        "about 5 s per epoch with one table",
        f"median epoch within {100 * AROUND:.0f} % of 5 s", ours, ok,
        {"epochs_s": ep, "median_s": med})


def _fig7_two(g: _Grid) -> dict[str, Any]:
    ep = g.epochs("paper", "two")
    over = [e for e in ep if e > 15.0]
    ours = (f"{len(over)} of {len(ep)} epochs over 15 s"
            + (f" ({', '.join(f'{e:.1f}' for e in over)} s)" if over else "")
            if ep else "no epoch completed within a two-table phase")
    return _claim(
        "fig7_two_tables_over_15s_once", "Fig. 7",
        "In the case of two tables, the time only exceeds 15 s once.",
        "one epoch over 15 s with two tables",
        "at most one two-table epoch over 15 s (and at least one epoch)", ours,
        bool(ep) and len(over) <= 1, {"epochs_s": ep, "over_15s": len(over)})


def _fig7_rr(g: _Grid) -> dict[str, Any]:
    ratios, over, n = {}, 0, 0
    for phase in ("one", "two"):
        mine, theirs = g.epochs("paper", phase), g.epochs("rr", phase)
        m = _median(mine)
        if m is None or not theirs:
            continue
        ratios[phase] = statistics.median(theirs) / m
        over += sum(1 for e in theirs if e > 2.0 * m)
        n += len(theirs)
    share = over / n if n else None
    ours = ("; ".join(f"{'one table' if k == 'one' else 'two tables'}: "
                      f"{v:.2f} x the paper's median" for k, v in ratios.items())
            + (f"; {over} of {n} round-robin epochs over twice it" if n else "")) \
        or "no epochs to compare"
    return _claim(
        "fig7_round_robin_double", "Fig. 7",
        "The Round Robin method takes more than double the time in virtually all epochs.",
        "round robin's epochs over 2 x the paper policy's, nearly always",
        f"at least {100 * VIRTUALLY_ALL:.0f} % of round-robin epochs over twice the paper "
        f"policy's median epoch of the same phase", ours,
        share is not None and share >= VIRTUALLY_ALL,
        {"median_ratio": ratios, "share_over_double": share})


def _fig7_scan(g: _Grid) -> dict[str, Any]:
    med = {r: _median([e["time"] for e in g.all_epochs(EXP1, r)]) for r in ROLES}
    s, p, r = med["scan"], med["paper"], med["rr"]
    ok = s is not None and p is not None and r is not None and s >= MUCH * max(p, r)
    return _claim(
        "fig7_scan_much_slower", "Fig. 7",
        "In any case, these results are much better than those of the Scan method.",
        "the paper policy's and round robin's epochs much shorter than scan's",
        f"scan's median epoch at least {MUCH} x each other's",
        f"median epoch: scan {_fmt(med['scan'])}, paper {_fmt(med['paper'])}, round robin "
        f"{_fmt(med['rr'])}", ok, {"median_epoch_s": med})


def _fig8(g: _Grid) -> dict[str, Any]:
    med = {r: _median([e["rotation"] for e in g.all_epochs(EXP1, r)]) for r in ROLES}
    s, p, r = med["scan"], med["paper"], med["rr"]
    ok = s is not None and p is not None and r is not None and MUCH * p <= min(r, s)
    return _claim(
        "fig8_paper_least_rotation", "Fig. 8",
        "The proposed system is also, by far, the one that preserves the most energy to "
        "complete each epoch.",
        "the paper policy turns the neck least per epoch, by far",
        f"the others' median rotation per epoch at least {MUCH} x the paper policy's",
        f"median per epoch: paper {_fmt(med['paper'], 'rad')}, round robin "
        f"{_fmt(med['rr'], 'rad')}, scan {_fmt(med['scan'], 'rad')}", ok,
        {"median_epoch_rotation_rad": med})


# -- Table 1 (experiment 2) and the conclusion ------------------------------------------------

def _per_scene(g: _Grid, test: Callable[[dict, dict, dict], bool],
               show: Callable[[dict, dict, dict], str]) -> tuple[bool, str, dict]:
    ok, parts, values = True, [], {}
    for s in g.exp2:
        p, r, c = (g.table1(s, role) for role in ("paper", "rr", "scan"))
        values[s] = {"paper": p, "rr": r, "scan": c}
        ok = ok and test(p, r, c)
        parts.append(f"{_label(s)}: {show(p, r, c)}")
    return ok, "; ".join(parts), values


def _t1_rr_best(g: _Grid) -> dict[str, Any]:
    ok, ours, values = _per_scene(
        g, lambda p, r, c: all(r[k] <= min(p[k], c[k]) for k in ("mean", "median")),
        lambda p, r, c: f"mean {r['mean']:.1f}/{p['mean']:.1f}/{c['mean']:.1f}, median "
                        f"{r['median']:.1f}/{p['median']:.1f}/{c['median']:.1f} s")
    return _claim(
        "table1_rr_best_mean_median", "Table 1",
        "The Round Robin algorithm yields the best times in the mean and the median.",
        "round robin has the lowest mean and median unattended time",
        "round robin's mean and median at most the paper policy's and scan's, each scene",
        f"round robin/paper/scan {ours}", ok, values)


def _t1_rr_more(g: _Grid) -> dict[str, Any]:
    ok, ours, values = _per_scene(g, lambda p, r, c: r["attends"] > p["attends"],
                                  lambda p, r, c: f"{r['attends']} vs {p['attends']}")
    return _claim(
        "table1_rr_more_points", "Table 1",
        "Also, more points are served in the 2 min that each trial lasts. [...] although it "
        "deals with fewer points during these 2 min.",
        "round robin attends more points than the paper policy",
        "round robin's attend events more than the paper policy's, each scene",
        f"round robin vs paper {ours}", ok, values)


def _t1_similar(g: _Grid) -> dict[str, Any]:
    def close(a: float, b: float) -> bool:
        return b > 0 and 1.0 / MUCH <= a / b <= MUCH

    ok, ours, values = _per_scene(
        g, lambda p, r, c: close(r["mean"], p["mean"]) and close(r["median"], p["median"]),
        lambda p, r, c: f"mean {r['mean']:.1f} vs {p['mean']:.1f}, median "
                        f"{r['median']:.1f} vs {p['median']:.1f} s")
    return _claim(
        "table1_rr_similar_to_paper", "Table 1",
        "The numbers are very similar to the algorithm that optimizes attention.",
        "round robin's mean and median close to the paper policy's",
        f"round robin's mean and median within a factor {MUCH} of the paper policy's, "
        f"each scene", f"round robin vs paper {ours}", ok, values)


def _t1_rr_max(g: _Grid) -> dict[str, Any]:
    ok, ours, values = _per_scene(g, lambda p, r, c: r["max"] >= MUCH * p["max"],
                                  lambda p, r, c: f"{r['max']:.1f} vs {p['max']:.1f} s")
    return _claim(
        "table1_rr_max_much_longer", "Table 1",
        "Still, the maximum time a point has waited to be observed is much longer with the "
        "Round Robin algorithm.",
        "round robin's max unattended time much longer than the paper policy's",
        f"round robin's max at least {MUCH} x the paper policy's, each scene",
        f"max round robin vs paper {ours}", ok, values)


def _t1_scan(g: _Grid) -> dict[str, Any]:
    ok, ours, values = _per_scene(
        g, lambda p, r, c: all(c[k] >= max(p[k], r[k]) for k in ("mean", "median", "max")),
        lambda p, r, c: f"scan {c['mean']:.1f}/{c['median']:.1f}/{c['max']:.1f} vs paper "
                        f"{p['mean']:.1f}/{p['median']:.1f}/{p['max']:.1f}, round robin "
                        f"{r['mean']:.1f}/{r['median']:.1f}/{r['max']:.1f}")
    return _claim(
        "table1_scan_worst", "Table 1",
        "The scan algorithm, which is the baseline in this work, has the worst statistics.",
        "scan has the worst mean, median and max",
        "scan's mean, median and max at least the others', each scene",
        f"mean/median/max {ours} s", ok, values)


def _best_max(g: _Grid) -> dict[str, Any]:
    ok, ours, values = _per_scene(g, lambda p, r, c: p["max"] < min(r["max"], c["max"]),
                                  lambda p, r, c: f"paper {p['max']:.1f}, round robin "
                                                  f"{r['max']:.1f}, scan {c['max']:.1f} s")
    return _claim(
        "paper_best_max", "Sec. 6 (Table 1)",
        "We have shown that our approach improves the other methods according to the "
        "maximum time, which is the main factor in this problem and has been highlighted "
        "in Table 1.",
        "the paper policy has the shortest max unattended time",
        "the paper policy's max below round robin's and scan's, each scene",
        f"max {ours}", ok, values)


_EXP1_CLAIMS = (_fig6, _fig7_one, _fig7_two, _fig7_rr, _fig7_scan, _fig8)
_EXP2_CLAIMS = (_t1_rr_best, _t1_rr_more, _t1_similar, _t1_rr_max, _t1_scan, _best_max)


def compute_claims(results: dict[str, Any], roles: dict[str, str] | None = None,
                   counting: str = "credits") -> list[dict[str, Any]]:
    """Every claim the grid has the runs for (see the module docstring)."""
    roles = TEXT_ROLES if roles is None else roles
    g = _Grid(results, roles, counting)
    suffix = "" if roles == TEXT_ROLES else ".code" if roles == CODE_ROLES else ".custom"
    out = []
    if g.has([EXP1], ROLES):
        out += [c(g) for c in _EXP1_CLAIMS]
    if g.has(g.exp2, ROLES):
        out += [c(g) for c in _EXP2_CLAIMS]
    for c in out:
        c["id"] += suffix
        c["policies"] = dict(roles)
        c["counting"] = counting
    return out
