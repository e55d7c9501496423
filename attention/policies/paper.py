"""The paper's policy: epoch first, then least head movement, fovea counts as attended.

:class:`PaperPolicy` applies the three rules of section 4 (Algorithm 1): (1) a point is not
attended again until every other point was; (2) the next point is the one needing the
least head movement from the *measured* head position - by default the real profile's
move time, ``metric="angle"`` for |d pan| + |d tilt|; (3) a point already in the fovea
counts as attended. Ties go to arrival order.
"""

from __future__ import annotations

import numpy as np

from .base import Context, Decision, HeadState, PointView, Policy, epoch_order, register, rule_three

__all__ = ["PaperPolicy"]


@register
class PaperPolicy(Policy):
    name = "paper"

    def __init__(self, metric: str = "time", fovea_rule: bool = True):
        if metric not in ("time", "angle"):
            raise ValueError(f"metric must be 'time' or 'angle', got {metric!r}")
        self.metric = metric
        self.fovea_rule = fovea_rule

    def cost(self, view: PointView, state: HeadState, ctx: Context) -> np.ndarray:
        if self.metric == "time":
            return ctx.move_time.time(state.pan, state.tilt, view.pan, view.tilt)
        return np.abs(view.pan - state.pan) + np.abs(view.tilt - state.tilt)

    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        order = epoch_order(view, self.cost(view, state, ctx))
        return decide(view, order, self.fovea_rule)


def decide(view: PointView, order: np.ndarray, fovea_rule: bool) -> Decision:
    """The fixation for an ordered list: rule 3 walk, then the first point outside."""
    if fovea_rule:
        credited, target = rule_three(view, order)
    else:
        credited, target = [], int(order[0])
    now = tuple(view.ids[i] for i in credited)
    if target is None:
        # Everything is in the fovea already: stay and dwell.
        return Decision(credit_now=now, note="all in fovea")
    return Decision(float(view.pan[target]), float(view.tilt[target]),
                    targets=(view.ids[target],), credit_now=now)
