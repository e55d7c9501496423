"""The attention client base class and the registry of clients by stimulus type.

An :class:`AttentionClient` for one stimulus type watches the graph through subscriptions
(never by polling) and keeps the sink's points in step with it. An instance is *active*
while a ``want_see`` text edge goes from a node of type ``robot`` to it and its frame
resolves to that robot's frame; then the client sends its points, stamped in the
instance's own frame (so a transform update needs nothing: the server resolves points
every cycle), and when it stops being active removes exactly that instance. A new
stimulus type is a small subclass with ``type_name`` and ``points``, decorated with
:func:`register_client`. Clients never talk to the head.

A client whose graph callback raises is disabled alone: logged on ``attention.clients``
with its type and name, unsubscribed, its points taken out of the sink, ``on_error``
told.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Mapping, Sequence
from typing import Any, ClassVar, cast

from ..points import XYZ, AttentionPoint, PointSink, make_points
from ..registry import Registry

__all__ = ["AttentionClient", "CLIENTS", "register_client", "make_clients", "WANT_SEE", "ROBOT_TYPE",
           "robots_wanting"]

WANT_SEE = "want_see"
ROBOT_TYPE = "robot"

logger = logging.getLogger("attention.clients")


def _xyzs(points: Sequence[Sequence[float]]) -> list[XYZ]:
    # The point records check the length when they are made.
    return [cast(XYZ, tuple(map(float, p))) for p in points]



def robots_wanting(graph: Any, target: str) -> list[str]:
    """The robot nodes (type ``robot``) with a ``want_see`` edge to ``target``."""
    if not graph.has_node(target):
        return []
    out = []
    for e in graph.edges(target=target, kind="text", content=WANT_SEE):
        try:
            if graph.get_node(e.source).type == ROBOT_TYPE:
                out.append(e.source)
        except KeyError:     # the source went while we looked
            continue
    return out

class AttentionClient:
    """Keeps the points of every active instance of ``type_name`` in a sink."""

    type_name: ClassVar[str] = ""
    points: ClassVar[tuple[tuple[float, float, float], ...]] = ()

    def __init__(self, graph: Any, sink: PointSink, *, clock: Any = None,
                 points: Sequence[Sequence[float]] | None = None,
                 instance_points: Mapping[str, Sequence[Sequence[float]]] | None = None,
                 on_error: Callable[[AttentionClient, BaseException], None] | None = None):
        if not self.type_name:
            raise TypeError(f"{type(self).__name__} has no type_name")
        self.graph = graph
        self.sink = sink
        self.clock = clock
        self._points = _xyzs(points if points is not None else self.points)
        if not self._points:
            raise ValueError(f"the {self.type_name} client needs at least one point")
        self._instance_points = {k: _xyzs(v) for k, v in (instance_points or {}).items()}
        self._lock = threading.RLock()
        self._wanted: set[str] = set()     # instances with a want_see edge seen
        self.active: set[str] = set()      # instances whose points the sink holds
        self.on_error = on_error
        self.disabled = False
        self.error: BaseException | None = None
        self._subs: list[Any] = []
        for callback, kwargs in (
                (self._on_transform, dict(kind="transform", action=("added", "removed"))),
                (self._on_node, dict(kind="node", type=self.type_name, action="removed")),
                # Last, with replay: the current want_see edges arrive as "added" events.
                (self._on_want, dict(kind="text", content=WANT_SEE, target_type=self.type_name,
                                     replay=True))):
            sub = graph.subscribe(self._guarded(callback), **kwargs)
            if self.disabled:  # the replay already failed
                sub.unsubscribe()
                break
            self._subs.append(sub)

    @property
    def name(self) -> str:
        return f"{self.type_name} client ({type(self).__name__})"

    def _guarded(self, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        def deliver(event: Any) -> None:
            if self.disabled:
                return
            try:
                callback(event)
            except Exception as exc:
                self._fail(exc, event)
        deliver.__qualname__ = f"{type(self).__name__}.{callback.__name__}"
        return deliver

    def _fail(self, exc: Exception, event: Any) -> None:
        self.disabled, self.error = True, exc
        logger.error("the %s raised %s on %s: %s; the client is disabled", self.name,
                     type(exc).__name__, event, exc, exc_info=exc)
        try:
            self.close(remove_points=True)
        except Exception:
            logger.exception("closing the disabled %s failed", self.name)
        if self.on_error is not None:
            self.on_error(self, exc)

    # -- what to send -----------------------------------------------------------

    def points_for(self, instance: str) -> list[tuple[float, float, float]]:
        """The instance's points in its own frame (a per-instance list overrides the type's)."""
        return self._instance_points.get(instance, self._points)

    # -- graph events -----------------------------------------------------------

    def _on_want(self, event: Any) -> None:
        instance = event.edge.target
        with self._lock:
            if event.action == "added":
                self._wanted.add(instance)
            self._refresh(instance)

    def _on_transform(self, event: Any) -> None:
        # A chain can appear or break anywhere above an instance: recheck them all.
        with self._lock:
            for instance in sorted(self._wanted | self.active):
                self._refresh(instance)

    def _on_node(self, event: Any) -> None:
        with self._lock:
            self._wanted.discard(event.node.id)
            self._refresh(event.node.id)

    def should_be_active(self, instance: str) -> bool:
        g = self.graph
        try:
            if g.get_node(instance).type != self.type_name:
                return False
        except KeyError:
            return False
        return any(g.can_transform(instance, robot) for robot in robots_wanting(g, instance))

    def _refresh(self, instance: str) -> None:
        want = self.should_be_active(instance)
        if not want and not robots_wanting(self.graph, instance):
            self._wanted.discard(instance)
        if want and instance not in self.active:
            stamp = self.clock.now() if self.clock is not None else 0.0
            self.active.add(instance)
            self.sink.add_points(self.make(instance, stamp))
        elif not want and instance in self.active:
            self.active.discard(instance)
            self.sink.remove_points(self.type_name, instance)

    def make(self, instance: str, stamp: float = 0.0) -> list[AttentionPoint]:
        return make_points(self.type_name, instance, instance, self.points_for(instance), stamp)

    # -- lifecycle --------------------------------------------------------------

    def close(self, *, remove_points: bool = True) -> None:
        """Unsubscribe; by default also take this client's points out of the sink."""
        for sub in self._subs:
            sub.unsubscribe()
        self._subs = []
        with self._lock:
            if remove_points:
                for instance in sorted(self.active):
                    self.sink.remove_points(self.type_name, instance)
            self.active.clear()
            self._wanted.clear()

    def __enter__(self) -> AttentionClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


CLIENTS: Registry[type[AttentionClient]] = Registry("client", "type_name")


def register_client(cls: type[AttentionClient]) -> type[AttentionClient]:
    """Class decorator: the client for stimulus type ``cls.type_name``."""
    return CLIENTS.register(cls)


def make_clients(graph: Any, sink: PointSink, *, clock: Any = None,
                 points: Mapping[str, Sequence[Sequence[float]]] | None = None,
                 types: Sequence[str] | None = None,
                 on_error: Callable[[AttentionClient, BaseException], None] | None = None
                 ) -> list[AttentionClient]:
    """One client per registered type (or per name in ``types``), with per-type point
    lists from ``points`` (a scenario's ``[clients.TYPE] points``); ``on_error`` is told
    of a client that disabled itself."""
    points = points or {}
    names = list(CLIENTS) if types is None else list(types)
    out = []
    for name in names:
        out.append(CLIENTS.lookup(name)(graph, sink, clock=clock, points=points.get(name),
                                        on_error=on_error))
    return out
