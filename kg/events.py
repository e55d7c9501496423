"""Change events, subscriber filters and their in-order delivery.

:class:`Event` (one per change), :class:`EventFilter`, :class:`Subscription` (the
unsubscribe handle) and :class:`Dispatcher`, a queue with a single active drainer. The
rule: events are queued under the graph lock, so in the order the changes happened, and
delivered after it is released, never nested inside another callback; a callback that
raises is logged on the ``"kg"`` logger and counted, and delivery goes on. Why so:
docs/design.md, "Knowledge graph".
"""

from __future__ import annotations

import logging
import re
import threading
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

from . import mutations
from .errors import InvalidValue
from .model import TEXT, TRANSFORM, Edge, Node

logger = logging.getLogger("kg")

ACTIONS = ("added", "removed", "updated")
NODE = "node"
EVENT_KINDS = (NODE, TEXT, TRANSFORM)

__all__ = ["Event", "EventFilter", "Subscription", "Dispatcher", "ACTIONS", "EVENT_KINDS", "content_matcher"]


@dataclass(frozen=True, slots=True)
class Event:
    """One change. Exactly one of ``node`` / ``edge`` is set.

    ``old`` is the previous value for ``"updated"`` (a transform set to a new pose).
    ``seq`` numbers the graph's changes (1, 2, ...); a synthetic ``replay`` event
    carries the ``seq`` of the last change its snapshot includes.
    """

    action: str
    node: Node | None = None
    edge: Edge | None = None
    old: Node | Edge | None = None
    seq: int = 0
    replay: bool = False

    @property
    def kind(self) -> str:
        """``"node"``, ``"text"`` or ``"transform"``."""
        return NODE if self.node is not None else self.edge.kind  # type: ignore[union-attr]

    @property
    def item(self) -> Node | Edge:
        return self.node if self.node is not None else self.edge  # type: ignore[return-value]

    def as_mutation(self) -> dict[str, Any]:
        """The mutation dict that replays this event (see :mod:`kg.mutations`)."""
        return mutations.from_event(self)


def content_matcher(content: Any, content_regex: str | None) -> Callable[[str], bool] | None:
    """A predicate on text content: exact string, compiled pattern or regex string.

    Patterns must match the whole content (``re.fullmatch``): ``want_.*`` matches
    ``want_see`` but ``want`` does not.
    """
    if content is not None and content_regex is not None:
        raise InvalidValue("give content or content_regex, not both", where="content_regex")
    if content_regex is not None:
        try:
            content = re.compile(content_regex)
        except (re.error, TypeError) as exc:
            raise InvalidValue(f"invalid regular expression: {exc}", where="content_regex") from None
    if content is None:
        return None
    if isinstance(content, re.Pattern):
        return lambda text: content.fullmatch(text) is not None
    if isinstance(content, str):
        return content.__eq__
    raise InvalidValue(f"content must be a string or a compiled pattern, got {content!r}", where="content")


def _choice(value: Any, allowed: tuple[str, ...], where: str, expand: dict | None = None) -> frozenset | None:
    if value is None:
        return None
    values = [value] if isinstance(value, str) else list(value)
    out: set[str] = set()
    for v in values:
        if expand and v in expand:
            out |= expand[v]
        elif v in allowed:
            out.add(v)
        else:
            raise InvalidValue(f"expected one of {allowed}, got {v!r}", where=where)
    return frozenset(out)


class EventFilter:
    """Which events a subscriber wants. Every filter given must match; a filter the
    event does not carry excludes it (``content=`` only passes text edges, ``type=``
    only node events, ``source_type=`` only edges whose source node has that type).

    Filters are evaluated when the change is made, under the graph lock (so
    ``source_type`` sees a node that the same cascade removes next). ``match`` runs
    there too: keep it quick, and do not mutate the graph from it; if it raises, the
    error is logged and the event is not delivered to that subscriber.
    """

    __slots__ = ("kinds", "actions", "content", "source", "target", "type",
                 "source_type", "target_type", "match")

    def __init__(self, kind: Any = None, content: Any = None, *, content_regex: str | None = None,
                 source: str | None = None, target: str | None = None, type: str | None = None,
                 source_type: str | None = None, target_type: str | None = None,
                 action: Any = None, match: Callable[[Event], bool] | None = None):
        # "edge" is shorthand for both edge kinds.
        self.kinds = _choice(kind, EVENT_KINDS, "kind", {"edge": {TEXT, TRANSFORM}})
        self.actions = _choice(action, ACTIONS, "action")
        self.content = content_matcher(content, content_regex)
        self.source, self.target, self.type = source, target, type
        self.source_type, self.target_type = source_type, target_type
        if match is not None and not callable(match):
            raise InvalidValue(f"match must be callable, got {match!r}", where="match")
        self.match = match

    def matches(self, event: Event, type_of: Callable[[str], str | None]) -> bool:
        """``type_of(node_id)`` gives a node's type at the time of the change."""
        if self.actions is not None and event.action not in self.actions:
            return False
        node, edge = event.node, event.edge
        if node is not None:
            if self.kinds is not None and NODE not in self.kinds:
                return False
            if (self.content is not None or self.source is not None or self.target is not None
                    or self.source_type is not None or self.target_type is not None):
                return False
            if self.type is not None and node.type != self.type:
                return False
        elif edge is not None:  # always: an event holds a node or an edge
            if self.kinds is not None and edge.kind not in self.kinds:
                return False
            if self.type is not None:
                return False
            if self.source is not None and edge.source != self.source:
                return False
            if self.target is not None and edge.target != self.target:
                return False
            if self.content is not None and (edge.kind != TEXT or not self.content(edge.content)):
                return False
            if self.source_type is not None and type_of(edge.source) != self.source_type:
                return False
            if self.target_type is not None and type_of(edge.target) != self.target_type:
                return False
        if self.match is None:
            return True
        try:
            return bool(self.match(event))
        except Exception:
            # It runs inside the mutation; a bug in it must not fail the change.
            logger.exception("kg subscriber filter %r raised on %s", self.match, event)
            return False


class Subscription:
    """The handle ``subscribe()`` returns: call it, or ``.unsubscribe()``, or use it
    as a context manager. Idempotent. Events still queued for it are dropped; a
    callback already running on another thread finishes.
    """

    __slots__ = ("callback", "filter", "active", "errors", "_cancel")

    def __init__(self, callback: Callable[[Event], Any], event_filter: EventFilter,
                 cancel: Callable[[Subscription], None]):
        self.callback = callback
        self.filter = event_filter
        self.active = True
        self.errors = 0  # callbacks that raised
        self._cancel = cancel

    def unsubscribe(self) -> None:
        if self.active:
            self.active = False
            self._cancel(self)

    __call__ = unsubscribe

    def __enter__(self) -> Subscription:
        return self

    def __exit__(self, *exc: object) -> None:
        self.unsubscribe()

    def deliver(self, event: Event) -> None:
        if not self.active:
            return
        try:
            self.callback(event)
        except Exception:
            self.errors += 1
            logger.exception("kg subscriber %r raised on %s", self.callback, event)

    def __repr__(self) -> str:
        state = "active" if self.active else "cancelled"
        return f"<Subscription {self.callback!r} {state}>"


class Dispatcher:
    """FIFO of pending deliveries with a single active drainer (see module docstring)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()  # guards the queue and the drainer; never held in a callback
        self._queue: deque[tuple[Subscription, Event]] = deque()
        self._drainer: threading.Thread | None = None

    def put(self, items: Iterable[tuple[Subscription, Event]]) -> None:
        with self._lock:
            self._queue.extend(items)

    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    def drain(self) -> None:
        lock, queue = self._lock, self._queue
        if not queue:
            # Unlocked peek, safe: whoever queued something after this read drains it.
            return
        me = threading.current_thread()
        with lock:
            if self._drainer is not None or not queue:
                return
            self._drainer = me
        try:
            while True:
                with lock:
                    if not queue:
                        # Checked and released together so a producer that found us
                        # draining cannot leave its events stranded.
                        self._drainer = None
                        return
                    sub, event = queue.popleft()
                sub.deliver(event)
        finally:
            # Only reached with us still registered if a BaseException escaped a callback.
            with lock:
                if self._drainer is me:
                    self._drainer = None
