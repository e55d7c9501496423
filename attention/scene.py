"""What the attention system needs of a scene it plays, and what its summary says without one.

A :class:`Scene` (``attention.trials.scenario.Scenario`` is one) names the run, the robot
node and per-type point lists, plays its events through a tick hook, and brings the
reporters that add its keys to the summary (the scene's lower bound). The runtime knows a
scene only through this protocol: the caller composes it, so the runtime never imports
the experiment harness.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol

from .planning.bound import NOTE

__all__ = ["Reporter", "Scene", "TickHook", "no_scene_reporter"]

#: ``reporter(run, report)`` -> summary keys; ``run`` has ``scenario``, ``config``, ``dwell``.
Reporter = Callable[[Any, Any], dict[str, Any]]
#: Called with the time at every tick of the server's loop.
TickHook = Callable[[float], None]


class Scene(Protocol):
    @property
    def name(self) -> str: ...
    @property
    def robot(self) -> str:
        """The robot node's id: ``want_see`` edges start there."""
    @property
    def client_points(self) -> Mapping[str, Sequence[tuple[float, float, float]]]:
        """Per stimulus type, the points its client uses instead of its own."""
    @property
    def moving(self) -> bool:
        """Whether any frame moves during the scene (the summary's ``moving``)."""

    def tick_hook(self, graph: Any, t0: float) -> TickHook:
        """A hook that applies the scene's events to ``graph`` at their times from ``t0``."""

    def summary_reporters(self) -> Sequence[Reporter]:
        """The reporters a summary of this scene has by default."""


def no_scene_reporter(run: Any, report: Any) -> dict[str, Any]:
    """Without a scene there is nothing to bound: the lower-bound keys, null."""
    detail = {"choice": "null: no scenario", "note": NOTE, "dwell_s": float(run.dwell),
              "phases": []}
    return {"lower_bound_s": None, "lower_bound": detail, "bound_ratio": None}
