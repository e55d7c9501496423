"""The figure of the reproduction: which claim holds under which one change, per head.

:func:`write_sensitivity_figure` draws, for every head of a
:func:`attention.trials.reproduction.run_reproduction` result, two grids - the text's
policies under the baseline and each change, and the code's policies under theirs - a
cell green where the claim holds, red where it fails, marked ``+`` where the change made
a failing claim hold and ``x`` where it broke one that held. matplotlib is imported
lazily with the Agg backend.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["write_sensitivity_figure"]

_HOLD, _FAIL = "#4c9a5b", "#c8504b"


def _panel(ax: Any, entry: dict[str, Any], variants: list[dict[str, Any]], roles: str,
           title: str) -> None:
    import numpy as np

    suffix = ".code" if roles == "code" else ""
    base = {c["id"]: c["holds"] for c in entry["baseline"]["claims"]
            if c["id"].endswith(suffix) and (suffix or not c["id"].endswith(".code"))}
    ids = list(base)
    cols = [("baseline", base)] + [
        (v["key"], {c["id"]: c["holds"] for c in entry["variants"][v["key"]]["claims"]})
        for v in variants if v["roles"] == roles and v["key"] in entry["variants"]]
    grid = np.full((len(ids), len(cols)), np.nan)
    for j, (_key, holds) in enumerate(cols):
        for i, cid in enumerate(ids):
            if cid in holds:
                grid[i, j] = 1.0 if holds[cid] else 0.0
    from matplotlib.colors import ListedColormap

    ax.imshow(np.ma.masked_invalid(grid), cmap=ListedColormap([_FAIL, _HOLD]), vmin=0, vmax=1,
              aspect="auto")
    for j, (_key, holds) in enumerate(cols):
        for i, cid in enumerate(ids):
            if j and cid in holds and holds[cid] != base[cid]:
                ax.text(j, i, "+" if holds[cid] else "x", ha="center", va="center",
                        color="white", fontsize=11, fontweight="bold")
    ax.set_xticks(range(len(cols)), [k for k, _ in cols], rotation=60, ha="right",
                  fontsize=8)
    ax.set_yticks(range(len(ids)), [cid.removesuffix(".code") for cid in ids], fontsize=8)
    ax.set_xticks(np.arange(-0.5, len(cols)), minor=True)
    ax.set_yticks(np.arange(-0.5, len(ids)), minor=True)
    ax.grid(which="minor", color="white", lw=1.5)
    ax.tick_params(which="minor", length=0)
    ax.set_title(title, fontsize=10)


def write_sensitivity_figure(result: dict[str, Any], path: str | Path) -> Path:
    """One row per head: the text's policies, then the code's. Returns the path."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    heads = list(result["heads"])
    variants = result["variants"]
    n_text = 1 + sum(v["roles"] == "text" for v in variants)
    n_code = 1 + sum(v["roles"] == "code" for v in variants)
    fig, axes = plt.subplots(len(heads), 2, figsize=(15, 5.2 * len(heads)), squeeze=False,
                             gridspec_kw={"width_ratios": [n_text, n_code + 3]})
    for row, head in zip(axes, heads):
        entry = result["heads"][head]
        _panel(row[0], entry, variants, "text",
               f"head {head}: the text's policies")
        _panel(row[1], entry, variants, "code",
               f"head {head}: the code's (*-code)")
    fig.suptitle("The paper's claims under one change at a time (green: holds, red: fails; "
                 "+ the change made it hold, x it broke it)", fontsize=11)
    fig.tight_layout()
    out = Path(path)
    fig.savefig(out, dpi=72)
    plt.close(fig)
    return out
