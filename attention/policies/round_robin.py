"""Round robin: the paper's baseline that visits points in epoch order, then arrival order.

:class:`RoundRobinPolicy` is the paper's operator <' with the same rule-3 walk and dwell as
the paper's policy; it ignores head movement entirely, which is the point of the baseline.
"""

from __future__ import annotations

from .base import Context, Decision, HeadState, PointView, Policy, epoch_order, register
from .paper import decide

__all__ = ["RoundRobinPolicy"]


@register
class RoundRobinPolicy(Policy):
    name = "round-robin"

    def __init__(self, fovea_rule: bool = True):
        self.fovea_rule = fovea_rule

    def select(self, view: PointView, state: HeadState, ctx: Context) -> Decision:
        return decide(view, epoch_order(view, view.seq), self.fovea_rule)
