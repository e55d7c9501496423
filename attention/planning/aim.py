"""Aiming a fixation at moving points: where they will be when the head arrives.

:func:`lead_aim` solves aim = pose + v (move_time(aim) + lead) by fixed-point iteration,
with v the mean velocity of the fixation's points. It contracts when the points are slower
than the head; a few rounds are plenty, and the aim is kept within the joint limits.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .fovea import clamp_to_limits

__all__ = ["lead_aim"]

ROUNDS = 4          # fixed-point rounds at most
TOLERANCE = 1e-4    # rad: the aim moved less than this in a round, done


def lead_aim(pose: np.ndarray, velocity: np.ndarray | None, current: np.ndarray | None,
             mm: Callable[[np.ndarray, np.ndarray], np.ndarray], lead_s: float,
             limits: Any) -> tuple[np.ndarray, float]:
    """The aimed pose and the move time to it from ``current`` (0 when unknown).

    ``pose`` is the fixation's pose, ``velocity`` its points' mean pose velocity (rad/s;
    ``None`` or zero: static), ``mm`` the move-time matrix of the metric."""
    aim = pose.copy()
    eta = 0.0 if current is None else float(mm(current[None], aim[None])[0, 0])
    if velocity is None or current is None or not np.any(velocity):
        return aim, eta
    for _ in range(ROUNDS):
        new = clamp_to_limits(pose + velocity * (eta + lead_s), limits)
        done = np.max(np.abs(new - aim)) < TOLERANCE
        aim = new
        eta = float(mm(current[None], aim[None])[0, 0])
        if done:
            break
    return aim, eta
