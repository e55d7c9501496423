"""``want_see`` edges that give no attention point, said out loud.

A ``want_see`` from a robot to a node of a type no client handles (``door``, or ``Person``
for ``person``: types are exact), or to a node whose frame has no transform to that robot,
yields no point. :class:`IgnoredTargets` watches the graph for such edges, logs a warning
once per node (naming it, its type and the known types, or the missing transform) and
keeps the list the run's summary reports as ``ignored`` (``node``, ``type``, ``reason``):
every node that was ignored and never got points during the run. It only watches: the
clients decide what gets points.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Sequence
from typing import Any

from .clients import ROBOT_TYPE, WANT_SEE

__all__ = ["IgnoredTargets", "UNKNOWN_TYPE", "NO_TRANSFORM"]

logger = logging.getLogger("attention.clients")

UNKNOWN_TYPE = "unknown type"
NO_TRANSFORM = "no transform to the robot"


class IgnoredTargets:
    """The ``want_see`` targets of ``graph`` that no client of ``types`` turns into points."""

    def __init__(self, graph: Any, types: Sequence[str]):
        self.graph = graph
        self.types = tuple(sorted(types))
        self._lock = threading.RLock()
        self._now: dict[str, dict[str, str]] = {}       # node -> entry, ignored at present
        self._ever: dict[str, dict[str, str]] = {}      # node -> first entry
        self._served: set[str] = set()                  # got points at some time
        self._subs = [
            graph.subscribe(self._on_change, kind="node"),
            graph.subscribe(self._on_change, kind="transform", action=("added", "removed")),
            graph.subscribe(self._on_change, kind="text", content=WANT_SEE, replay=True),
        ]

    def _on_change(self, event: Any) -> None:
        with self._lock:
            self._refresh()

    def _wanted(self) -> list[tuple[str, str]]:
        """(target, robot) of every want_see from a robot node."""
        g = self.graph
        out = []
        for e in g.edges(kind="text", content=WANT_SEE):
            try:
                if g.get_node(e.source).type == ROBOT_TYPE:
                    out.append((e.target, e.source))
            except KeyError:
                continue
        return out

    def _refresh(self) -> None:
        g = self.graph
        now: dict[str, dict[str, str]] = {}
        for target, robot in self._wanted():
            try:
                node_type = g.get_node(target).type
            except KeyError:
                continue
            if node_type not in self.types:
                near = [t for t in self.types if t.lower() == node_type.lower()]
                hint = f"; did you mean {near[0]!r}?" if near else ""
                entry = {"node": target, "type": node_type,
                         "reason": f"{UNKNOWN_TYPE} (known: {', '.join(self.types)}){hint}"}
            elif not g.can_transform(target, robot):
                entry = {"node": target, "type": node_type,
                         "reason": f"{NO_TRANSFORM} {robot!r}"}
            else:
                self._served.add(target)
                continue
            if target in now:
                continue
            now[target] = entry
            if target not in self._ever:
                self._ever[target] = entry
                logger.warning("want_see %r -> %r (type %r) gives no point: %s", robot, target,
                               node_type, entry["reason"])
        self._now = now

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
