"""Part (c) of the lower bound (`bound`): a cycle through pairwise incompatible points whose
boxes shrink to the points that share their dwells. The proof is in `bound`'s docstring."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np

from .coverwalk import gap_times
from .tour import all_pairs_paths, held_karp

__all__ = ["ASSIGNMENTS", "shared_cycle_bound", "walk_bound"]


#: Most assignments of the points compatible with several members of S that part (c) tries.
ASSIGNMENTS = 256


def shared_cycle_bound(witness: Sequence[int], lo: np.ndarray, hi: np.ndarray,
                       compat: np.ndarray, w: np.ndarray, metric, dwell: float,
                       group_box: Any = None) -> float:
    """Part (c) of the theorem for the independent set S (see the module docstring)."""
    S = np.asarray(witness, dtype=int)
    k = len(S)
    if k > 12:
        return 0.0
    cs = compat[:, S].copy()
    cs[S] = False
    options = [np.flatnonzero(row) for row in cs]
    # Y: the points compatible with one member of S, then those with several, as long as
    # their assignments stay few enough to try them all (the rest are left out).
    singles = [y for y in range(len(lo)) if len(options[y]) == 1]
    Y = list(singles)
    count = 1
    for y in sorted((y for y in range(len(lo)) if len(options[y]) > 1),
                    key=lambda y: len(options[y])):
        if count * len(options[y]) > ASSIGNMENTS:
            break
        count *= len(options[y])
        Y.append(y)
    # More points constrain case (i) more but give case (ii) more starts: try both sets.
    return max(_shared(S, Y, options, lo, hi, w, metric, dwell, group_box) for Y in
               ([singles, Y] if len(Y) > len(singles) else [Y]))


def _shared(S: np.ndarray, Y: list[int], options: list[np.ndarray], lo: np.ndarray,
            hi: np.ndarray, w: np.ndarray, metric, dwell: float, group_box: Any) -> float:
    k = len(S)
    # Case (ii): some y's last crediting dwell is not one of S's: |S| dwells in the gap.
    cyc = held_karp(w[np.ix_(S, S)])[0]
    starts = [cyc]
    for v in Y[:64]:
        idx = np.r_[[v], S]
        starts.append(walk_bound(w[np.ix_(idx, idx)], np.arange(1, k + 1)))
    if len(Y) > 64:          # starts not examined: the weakest walk (none)
        starts.append(0.0)
    case_two = k * dwell + min(starts)
    # Case (i): every y shares the last dwell of one member of S (one assignment of each
    # y to a compatible member): the cycle runs through the boxes shrunk by the groups
    # and closes into the box of the point whose gap it is.
    case_one = np.inf
    choice = [options[y] for y in Y]
    for assign in itertools.product(*choice):
        slo, shi = lo[S].copy(), hi[S].copy()
        groups: list[list[int]] = [[int(S[j])] for j in range(k)]
        for y, j in zip(Y, assign):
            slo[j] = np.maximum(slo[j], lo[y])
            shi[j] = np.minimum(shi[j], hi[y])
            groups[j].append(int(y))
        if group_box is not None:
            for j, members in enumerate(groups):
                if len(members) > 1:
                    glo, ghi = group_box(members)
                    slo[j], shi[j] = np.maximum(slo[j], glo), np.minimum(shi[j], ghi)
        if np.any(slo > shi + 1e-12):
            continue                      # no dwell credits that group: not this case
        W = gap_times(slo, shi, slo, shi, metric)
        P = all_pairs_paths(W) if k > 1 else np.zeros((1, 1))
        close = np.full((k, k), np.inf)                   # [last b, first a]
        for a, members in enumerate(groups):
            close[:, a] = gap_times(slo, shi, lo[members], hi[members], metric).min(axis=1)
        case_one = min(case_one, float((P + close.T).min()) + (k - 1) * dwell)
        if case_one <= case_two:
            break
    return min(case_one, case_two)


def walk_bound(w: np.ndarray, members: Sequence[int] | np.ndarray) -> float:
    """C(Q) of the theorem: the shortest closed walk under ``w`` from some point's region
    through every region of ``Q`` (``members``) and back (the least over the start)."""
    Q = np.asarray(members, dtype=int)
    if len(Q) == 0:
        return 0.0
    P = all_pairs_paths(w[np.ix_(Q, Q)])
    if len(Q) == 1:
        P = np.zeros((1, 1))
    out = w[:, Q][:, :, None] + P[None] + w[Q, :].T[:, None, :]     # (v, a, b)
    return float(out.min())
