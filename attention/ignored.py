"""``want_see`` edges that give no attention point, said out loud.

A ``want_see`` from a robot to a node of a type no client handles (``door``, or ``Person``
for ``person``: types are exact), or to a node whose frame has no transform to that robot,
yields no point. :class:`IgnoredTargets` watches the graph for such edges, logs a warning
once per node (naming it, its type and the known types, or the missing transform) and
keeps the list the run's summary reports as ``ignored`` (``node``, ``type``, ``reason``):
every node that was ignored and never got points during the run. It only watches: the
clients decide what gets points.

Its ``listeners`` (:class:`attention.server.ServerListener`) hear ``on_ignored`` each time
a target becomes ignored (or its reason changes) and ``on_served`` when a target gives
points: the first time, and again after being ignored - together what a recording needs to
rebuild the list. They are called on the thread that changed the graph, ``t`` from
``clock`` (0 without one).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from typing import Any

from .clients import WANT_SEE, robots_wanting
from .server.listeners import ServerListener, emit

__all__ = ["IgnoredTargets", "UNKNOWN_TYPE", "NO_TRANSFORM"]

logger = logging.getLogger("attention.clients")

UNKNOWN_TYPE = "unknown type"
NO_TRANSFORM = "no transform to the robot"


class IgnoredTargets:
    """The ``want_see`` targets of ``graph`` that no client of ``types`` turns into points."""

    def __init__(self, graph: Any, types: Sequence[str], *,
                 listeners: Sequence[ServerListener] = (), clock: Any = None):
        self.graph = graph
        self.types = tuple(sorted(types))
        # A list given is used as it is (a server's registry: one appended later hears).
        self.listeners = listeners if isinstance(listeners, list) else list(listeners)
        self.clock = clock
        self._lock = threading.RLock()
        self._now: dict[str, dict[str, str]] = {}       # node -> entry, ignored at present
        self._ever: dict[str, dict[str, str]] = {}      # node -> first entry
        self._served: set[str] = set()                  # got points at some time
        self._subs = [
            graph.subscribe(self._on_node, kind="node"),
            graph.subscribe(self._on_transform, kind="transform", action=("added", "removed")),
            graph.subscribe(self._on_want, kind="text", content=WANT_SEE, replay=True),
        ]

    # Each event rechecks only the targets it can change: a want_see or a node its own,
    # a transform appearing or going every target (rare next to the others).

    def _on_want(self, event: Any) -> None:
        with self._lock:
            self._check(event.edge.target)

    def _on_node(self, event: Any) -> None:
        with self._lock:
            self._check(event.node.id)

    def _on_transform(self, event: Any) -> None:
        with self._lock:
            for target in sorted(set(self._now) | self._served):
                self._check(target)

    def _now_t(self) -> float:
        return float(self.clock.now()) if self.clock is not None else 0.0

    def _check(self, target: str) -> None:
        before = self._now.pop(target, None)
        robots = robots_wanting(self.graph, target)
        if not robots:
            return
        g = self.graph
        node_type = g.get_node(target).type
        if node_type not in self.types:
            near = [t for t in self.types if t.lower() == node_type.lower()]
            hint = f"; did you mean {near[0]!r}?" if near else ""
            entry = {"node": target, "type": node_type,
                     "reason": f"{UNKNOWN_TYPE} (known: {', '.join(self.types)}){hint}"}
        elif not any(g.can_transform(target, robot) for robot in robots):
            entry = {"node": target, "type": node_type,
                     "reason": f"{NO_TRANSFORM} {robots[0]!r}"}
        else:
            if before is not None or target not in self._served:
                self._served.add(target)
                emit(self.listeners, "on_served", target, self._now_t())
            return
        self._now[target] = entry
        if entry != before:
            emit(self.listeners, "on_ignored", target, node_type, entry["reason"],
                 self._now_t())
        if target not in self._ever:
            self._ever[target] = entry
            logger.warning("want_see %r -> %r (type %r) gives no point: %s", robots[0],
                           target, node_type, entry["reason"])

    @property
    def ignored(self) -> list[dict[str, str]]:
        """Every node ignored during the run that never got points (first reason)."""
        with self._lock:
            return [dict(e) for node, e in sorted(self._ever.items())
                    if node not in self._served]

    @property
    def current(self) -> dict[str, dict[str, str]]:
        """The nodes ignored at present."""
        with self._lock:
            return {k: dict(v) for k, v in self._now.items()}

    def close(self) -> None:
        for sub in self._subs:
            sub.unsubscribe()
        self._subs = []
