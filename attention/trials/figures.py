"""Figures of the experiments: the paper's Figures 6-8, Table 1 as bars, and scene pictures.

:func:`write_figures` turns the plain results of
:func:`attention.trials.experiments.run_grid` into PNG files in a directory and returns
their paths: ``fig6_fovea_fraction.png`` (cumulative share of time with a point in the
fovea, per scene and policy), ``fig7_epoch_time.png``, ``fig8_epoch_rotation.png``,
``table1_unattended.png`` (max unattended, seen and observed, against the scene's lower
bound, with its value on each bar; a point never observed is a marked bar that does not
set the scale) and ``scene_<name>.png`` for every scene (from above and in pan/tilt, with
the coverage tour and the paper policy's head path; a scene with events is drawn in its
largest phase). A scene whose point set changes (experiment 1's second table going on and
off) has its phases shaded in the time plots. Every figure says what "paper (optimized)"
is. matplotlib is imported lazily with the Agg backend, so nothing needs a display and
importing this module is cheap.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_figures", "POLICY_STYLE"]

POLICY_STYLE = {
    "paper": {"color": "#1f77b4", "marker": "o", "label": "paper (optimized)"},
    "round-robin": {"color": "#ff7f0e", "marker": "s", "label": "round robin"},
    "scan": {"color": "#2ca02c", "marker": "^", "label": "scan"},
    "coverage": {"color": "#d62728", "marker": "D", "label": "coverage (ours)"},
    "paper-code": {"color": "#9467bd", "marker": "v", "label": "paper, as its code"},
    "round-robin-code": {"color": "#8c564b", "marker": "P", "label": "round robin, as its code"},
    "scan-code": {"color": "#7f7f7f", "marker": "X", "label": "scan, as its code"},
}
PAPER_NOTE = ("paper (optimized): the paper's Algorithm 1 - no point twice before every "
              "point once, then the least move time from the measured pose, points already "
              "in the fovea count as attended")
_TITLES = {
    "exp1": "experiment 1: 2 tables, table 2 on/off every 30 s",
    "exp2_one_table": "experiment 2: one table (10 points)",
    "exp2_two_tables": "experiment 2: two tables (20 points)",
    "exp2_three_tables": "experiment 2: three tables (30 points)",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def _style(policy: str) -> dict[str, Any]:
    return POLICY_STYLE.get(policy, {"color": "0.3", "marker": "x", "label": policy})


def _grid(plt, n: int, title: str):
    cols = 2 if n > 1 else 1
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(6.4 * cols, 4.2 * rows), squeeze=False)
    fig.suptitle(title, fontsize=13)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _save(fig, path: Path) -> Path:
    fig.text(0.005, 0.003, PAPER_NOTE, fontsize=7, color="0.35", ha="left", va="bottom")
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    fig.savefig(path, dpi=110)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path


def _shade_phases(ax, entry: dict[str, Any], duration: float | None) -> None:
    """Shade the phases that hold fewer points than the scene's largest (experiment 1's
    second table off) within the trial's ``duration``, labelled with their point count."""
    end = duration if duration is not None else float("inf")
    phases = [ph for ph in entry.get("picture", {}).get("phases", []) if ph["start"] < end]
    most = max((ph["points"] for ph in phases), default=0)
    labelled = False
    for ph in phases:
        if ph["points"] < most:
            ax.axvspan(ph["start"], min(ph["end"], end), color="0.85", alpha=0.6, lw=0,
                       zorder=0,
                       label=None if labelled else f"fewer points ({ph['points']} of {most})")
            labelled = True


def _fig6(plt, results: dict[str, Any], path: Path) -> Path:
    scenes = results["scenes"]
    fig, axes = _grid(plt, len(scenes), "Figure 6: cumulative time with a point in the fovea "
                                        "(marks: end of an epoch)")
    for ax, (scene, entry) in zip(axes, scenes.items()):
        _shade_phases(ax, entry, results.get("duration_s"))
        for policy, run in entry["policies"].items():
            st, s = _style(policy), run["series"]
            t = np.asarray(s.get("t", []))
            f = 100 * np.asarray(s.get("fovea_fraction", []))
            ax.plot(t, f, color=st["color"], label=st["label"], lw=1.6)
            ends = [e["end"] for e in run["epochs"]]
            if len(t) and ends:
                ax.plot(ends, np.interp(ends, t, f), ls="none", marker=st["marker"],
                        color=st["color"], ms=4)
        ax.set_title(_TITLES.get(scene, scene), fontsize=10)
        ax.set_xlabel("time (s)")
        ax.set_ylabel("time with a point in the fovea (%)")
        ax.set_ylim(0, 105)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower right")
    return _save(fig, path)


def _per_epoch(plt, results: dict[str, Any], path: Path, key: str, title: str, ylabel: str
               ) -> Path:
    scenes = results["scenes"]
    fig, axes = _grid(plt, len(scenes), title)
    for ax, (scene, entry) in zip(axes, scenes.items()):
        _shade_phases(ax, entry, results.get("duration_s"))
        for policy, run in entry["policies"].items():
            st = _style(policy)
            ends = [e["end"] for e in run["epochs"]]
            vals = [e[key] for e in run["epochs"]]
            label = st["label"] + ("" if ends else " (no epoch completed)")
            ax.plot(ends, vals, color=st["color"], marker=st["marker"], ms=4, lw=1.3,
                    label=label)
        ax.set_title(_TITLES.get(scene, scene), fontsize=10)
        ax.set_xlabel("time at the end of the epoch (s)")
        ax.set_ylabel(ylabel)
        ax.set_ylim(bottom=0)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def _table1(plt, results: dict[str, Any], path: Path) -> Path:
    scenes = list(results["scenes"])
    policies = list(next(iter(results["scenes"].values()))["policies"])
    fig, ax = plt.subplots(figsize=(10, 4.8))
    width = 0.8 / len(policies)
    x = np.arange(len(scenes))

    def summary(s: str, policy: str) -> dict[str, Any]:
        return results["scenes"][s]["policies"][policy]["summary"]

    # A point never observed (the neck never settled on it) waits the whole trial: such a
    # bar is marked and clipped, so that it does not flatten every other bar.
    never = {(s, p): summary(s, p)["unattended_observed_s"]["max"]
             >= summary(s, p)["duration_s"] - 1e-6 for s in scenes for p in policies}
    finite = [v for s in scenes for p in policies
              for v in (summary(s, p)["unattended_s"]["max"],
                        None if never[s, p] else summary(s, p)["unattended_observed_s"]["max"])
              if v is not None]
    finite += [results["scenes"][s].get("lower_bound_s") or 0.0 for s in scenes]
    top = 1.18 * max(finite, default=1.0) or 1.0
    for j, policy in enumerate(policies):
        st = _style(policy)
        seen = [summary(s, policy)["unattended_s"]["max"] for s in scenes]
        obs = [summary(s, policy)["unattended_observed_s"]["max"] for s in scenes]
        pos = x - 0.4 + width * (j + 0.5)
        shown = [top if never[s, policy] else v for s, v in zip(scenes, obs)]
        bars = ax.bar(pos, shown, width * 0.9, color="none", edgecolor=st["color"], hatch="//",
                      lw=0.8)
        ax.bar_label(bars, labels=["never\nobserved" if never[s, policy] else f"{v:.1f}"
                                   for s, v in zip(scenes, obs)],
                     fontsize=6, padding=1, color=st["color"])
        for b, s in zip(bars, scenes):
            if never[s, policy]:
                b.set_hatch("xx")
        bars = ax.bar(pos, seen, width * 0.9, color=st["color"], label=st["label"])
        ax.bar_label(bars, fmt="%.1f", fontsize=6, label_type="center", color="white")
    for i, s in enumerate(scenes):
        lb = results["scenes"][s].get("lower_bound_s")
        if lb:
            ax.hlines(lb, i - 0.42, i + 0.42, colors="k", linestyles="--", lw=1.2,
                      label="lower bound (any schedule)" if i == 0 else None)
    ax.set_xticks(x, [_TITLES.get(s, s).split(": ", 1)[-1] for s in scenes], fontsize=8)
    ax.set_ylim(0, top * 1.12)
    ax.set_ylabel("max unattended time of a point (s)")
    ax.set_title("Table 1 at a glance: longest time a point waited (filled: seen; hatched: "
                 "observed, neck settled; cross-hatched: never observed)", fontsize=10)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    return _save(fig, path)


def _fovea_box(pan: float, tilt: float, half: tuple[float, float]):
    hp = half[0] / max(np.cos(tilt), 0.2)
    xs = np.degrees([pan - hp, pan + hp, pan + hp, pan - hp, pan - hp])
    lo, hi = tilt - half[1], tilt + half[1]
    ys = np.degrees([lo, lo, hi, hi, lo])
    return xs, ys


def _scene(plt, scene: str, entry: dict[str, Any], path: Path) -> Path:
    pic = entry["picture"]
    cov = entry["policies"].get("coverage")
    plan = cov["plan"] if cov else None
    xyz = np.asarray(pic["xyz"], dtype=float).reshape(-1, 3)
    pan, tilt = np.asarray(pic["pan"]), np.asarray(pic["tilt"])
    ids = pic["ids"]
    owner = {}
    if plan:
        for n, f in enumerate(plan["fixations"]):
            for pid in f["points"]:
                owner[pid] = n
    cmap = plt.get_cmap("tab10")
    colours = [cmap(owner[p] % 10) if p in owner else (0.5, 0.5, 0.5, 1.0) for p in ids]
    fig, (top, cam, ppr) = plt.subplots(1, 3, figsize=(17, 5.4),
                                        gridspec_kw={"width_ratios": [1.0, 1.25, 1.25]})
    n_fix = len(plan["fixations"]) if plan else 0
    title = _TITLES.get(scene, scene)
    if not pic.get("static", True):
        title += f" - drawn with its largest point set ({len(ids)} points)"
    fig.suptitle(f"{title}: coverage tour of {n_fix} fixations, planned cycle "
                 f"{plan['cycle_time_s']:.1f} s" if plan else title, fontsize=12)
    # -- from above -------------------------------------------------------------------
    p0 = pic["pan_axis"]
    for fr in pic["frames"]:
        fx, fy = fr["xyz"][0], fr["xyz"][1]
        top.add_patch(plt.Rectangle((fx - 0.6, fy - 0.3), 1.2, 0.6, color="#c8b48c", alpha=0.5))
        top.annotate(fr["id"], (fx, fy - 0.42), ha="center", fontsize=8)
    top.scatter(xyz[:, 0], xyz[:, 1], c=colours, s=26, zorder=3, edgecolors="k", linewidths=0.4)
    top.plot([0], [0], marker="s", color="k", ms=9)
    top.annotate("robot", (0, -0.25), ha="center", fontsize=8)
    if plan:
        for n, f in enumerate(plan["fixations"]):
            a = f["pose"][0]
            top.plot([p0[0], p0[0] + 3.0 * np.cos(a)], [p0[1], p0[1] + 3.0 * np.sin(a)],
                     color=cmap(n % 10), lw=1, alpha=0.7)
            top.annotate(str(n + 1), (p0[0] + 3.15 * np.cos(a), p0[1] + 3.15 * np.sin(a)),
                         color=cmap(n % 10), fontsize=8, ha="center", va="center")
    top.set_aspect("equal")
    top.set_xlabel("x, forward (m)")
    top.set_ylabel("y, left (m)")
    top.set_title("from above: points (colour: fixation) and gaze per fixation", fontsize=9)
    top.grid(alpha=0.3)
    # -- from the head's side ---------------------------------------------------------
    half = tuple(pic["fovea_half_angles"])
    for ax in (cam, ppr):
        ax.scatter(np.degrees(pan), np.degrees(tilt), c=colours if ax is cam else "k", s=26,
                   zorder=3, edgecolors="k", linewidths=0.4, label="points (aim pose)")
        ax.set_xlabel("pan (deg, + = left)")
        ax.set_ylabel("tilt (deg, + = up)")
        ax.invert_xaxis()   # the camera's view: left of the robot on the left
        ax.grid(alpha=0.3)
    if plan:
        poses = np.array([f["pose"] for f in plan["fixations"]], dtype=float).reshape(-1, 2)
        for n, (a, b) in enumerate(poses):
            xs, ys = _fovea_box(a, b, half)
            cam.plot(xs, ys, color=cmap(n % 10), lw=1.2,
                     label="fovea at a fixation (approx.)" if n == 0 else None)
            # On the box's top edge, not on the points inside it.
            cam.annotate(str(n + 1), (np.degrees(a), max(ys)), color=cmap(n % 10),
                         fontsize=9, fontweight="bold", ha="center", va="bottom",
                         xytext=(0, 2), textcoords="offset points",
                         bbox={"boxstyle": "round,pad=0.1", "fc": "white", "ec": "none",
                               "alpha": 0.8})
        loop = np.vstack([poses, poses[:1]])
        for (a0, b0), (a1, b1) in zip(loop[:-1], loop[1:]):
            cam.annotate("", np.degrees([a1, b1]), np.degrees([a0, b0]),
                         arrowprops={"arrowstyle": "->", "color": "0.25", "lw": 1.1})
        s = cov["series"]
        cam.plot(np.degrees(s.get("pan", [])), np.degrees(s.get("tilt", [])), color="0.6",
                 lw=0.6, alpha=0.6, label="head path (measured)", zorder=1)
    cam.set_title("seen from the head: coverage fixations, fovea boxes, tour 1 -> 2 -> ...",
                  fontsize=9)
    cam.legend(fontsize=7, loc="lower left")
    paper = entry["policies"].get("paper")
    if paper:
        s = paper["series"]
        ppr.plot(np.degrees(s.get("pan", [])), np.degrees(s.get("tilt", [])),
                 color=POLICY_STYLE["paper"]["color"], lw=0.7, alpha=0.7,
                 label="head path (measured)", zorder=1)
        u = paper["summary"]["unattended_s"]["max"]
        ppr.set_title(f"seen from the head: the paper's policy, whole trial "
                      f"(max unattended {u:.1f} s)", fontsize=9)
        ppr.legend(fontsize=7, loc="lower left")
    # The two head-side views share their limits, so they compare at a glance.
    xs = [v for ax in (cam, ppr) for v in ax.get_xlim()]
    ys = [v for ax in (cam, ppr) for v in ax.get_ylim()]
    for ax in (cam, ppr):
        ax.set_xlim(max(xs), min(xs))
        ax.set_ylim(min(ys), max(ys))
    return _save(fig, path)


def write_figures(results: dict[str, Any], out_dir: str | Path) -> list[Path]:
    """Write every figure of the module docstring into ``out_dir``; returns the paths."""
    plt = _plt()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = [
        _fig6(plt, results, out / "fig6_fovea_fraction.png"),
        _per_epoch(plt, results, out / "fig7_epoch_time.png", "time",
                   "Figure 7: time per epoch (every point attended once)", "epoch time (s)"),
        _per_epoch(plt, results, out / "fig8_epoch_rotation.png", "rotation",
                   "Figure 8: neck rotation per epoch", "neck rotation |d pan| + |d tilt| (rad)"),
        _table1(plt, results, out / "table1_unattended.png"),
    ]
    for scene, entry in results["scenes"].items():
        paths.append(_scene(plt, scene, entry, out / f"scene_{scene}.png"))
    return paths
