"""attention.planning: the planning core of the coverage policy, and the attention lower bound.

Pure and fast: numpy arrays and callables in, plans and numbers out; nothing here knows
the server, the head or the graph. :class:`CoveragePlanner` is what the ``coverage``
policy wraps; :func:`lower_bound` is the theorem behind ``neck simulate --json``'s
``lower_bound_s``. Modules: ``metric`` (the move-time metric and its proof), ``fovea``
(the covers convention, regions, limits), ``setcover``, ``fixations``, ``tour``,
``repair``, ``slide``, ``cursor`` (the fairness walk), ``extents``, ``aim``, ``plan`` (the
result records), ``planner``, ``bound`` (the lower bound and its proof).
"""

from .bound import LowerBound, lower_bound
from .fixations import FixationSet, plan_fixations
from .fovea import BoxFovea, JointLimits, as_limits, box_covers, probe_extents
from .metric import ProfileMetric, axis_time, move_time_matrix
from .planner import CoveragePlanner, Fixation, Plan, Target
from .tour import cycle_cost, held_karp, held_karp_path, solve_tour

__all__ = [
    "BoxFovea", "CoveragePlanner", "Fixation", "FixationSet", "JointLimits", "LowerBound", "Plan",
    "ProfileMetric", "Target", "as_limits", "axis_time", "box_covers", "cycle_cost",
    "held_karp", "held_karp_path", "lower_bound", "move_time_matrix", "plan_fixations",
    "probe_extents", "solve_tour",
]
