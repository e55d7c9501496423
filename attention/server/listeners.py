"""The hooks through which metrics, logs and tests follow the attention server.

:class:`ServerListener` names every event (points added and removed, samples, fixations,
moves commanded and their predicted arrivals, dwells, attend events, points going out of
reach and back, watchdog reports, faults, ``want_see`` targets ignored and served);
:func:`emit` is the one way they are called: the server's hooks on the server's thread,
the two of :class:`attention.ignored.IgnoredTargets` on the thread that changed the graph.
The server's ``listeners`` list is the registry: a listener appended mid-run hears the
next event.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

from ..policies import Decision

__all__ = ["ServerListener", "emit"]


class ServerListener:
    """Hooks the server calls; override what you need (all no-ops here)."""

    def on_points_added(self, ids: Sequence[str], t: float) -> None: ...
    def on_points_removed(self, ids: Sequence[str], t: float) -> None: ...
    def on_sample(self, t: float, state: Any, ids: Sequence[str], xyz: np.ndarray) -> None: ...
    def on_attend(self, ids: Sequence[str], t: float, how: str) -> None: ...
    def on_unreachable(self, pid: str, reason: str, t: float) -> None: ...
    def on_reachable(self, pid: str, t: float) -> None:
        """A point reported unreachable is in reach again (it joins the current round)."""
    def on_fixation(self, decision: Decision, t: float) -> None: ...
    def on_move(self, targets: Sequence[str], goal: tuple[float, float], arrival: float,
                t: float) -> None:
        """A move to ``goal`` (pan, tilt) was commanded at ``t`` for ``targets``;
        ``arrival`` is the head's predicted arrival (its servo profile's)."""
    def on_dwell(self, targets: Sequence[str], t: float) -> None:
        """The head arrived for ``targets`` (a moving one is followed) and dwells."""
    def on_dwell_end(self, t: float, credited: bool) -> None:
        """The dwell ended; ``credited``: the readings showed the head in place."""
    def on_watchdog(self, goal: tuple[float, float], state: Any, t: float) -> None: ...
    def on_ignored(self, node: str, node_type: str, reason: str, t: float) -> None:
        """A ``want_see`` target gives no point: ``reason`` starts with "unknown type" or
        "no transform to the robot" (called when it becomes ignored or its reason changes;
        on the thread that changed the graph)."""
    def on_served(self, node: str, t: float) -> None:
        """A ``want_see`` target gives points: the first time, and again after being
        ignored (on the thread that changed the graph)."""
    def on_fault(self, kind: str, info: dict, t: float) -> None:
        """``kind``: "comm" (a failed transaction), "restored", "alert", "recovered",
        "blocked" (points blocked behind a stop the head met, after an overload or
        stalls: ``info["reason"]``), "voltage" (input voltage out of range: a warning)."""


def emit(listeners: Iterable[ServerListener], name: str, *args: Any) -> None:
    """Call hook ``name`` of every listener, in order. A listener's error is not caught
    here: it reaches the server's loop like any other error of a cycle."""
    for listener in listeners:
        getattr(listener, name)(*args)
