"""Our graph on ros2_knowledge_graph's ``graph_update``, both ways, on a thread of its own.

:class:`GraphBridge` declares the topic's publisher and subscription on a
:class:`neck_ros2.session.Ros2Session` node, subscribes to the graph's changes, and runs
:class:`neck_ros2.graph_sync.GraphProtocol` on its one thread: Zenoh's callbacks and the
graph's subscribers only queue, so neither a flood from the ROS side nor a slow graph
blocks anyone else. Everything that arrives is checked before it is decoded: a payload of
at most :data:`MAX_PAYLOAD_BYTES` with a CDR header and an rmw_zenoh attachment (what an
rmw_zenoh subscriber demands), then decoded by rosbags; a sample that fails is dropped,
counted (``counts["rejected"]``) and logged at most once a minute per sender.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from typing import Any

from kg import GraphBase
from kg.replicated.throttle import LogThrottle

from . import kg_msgs as km
from . import wire
from .graph_sync import GraphProtocol

__all__ = ["GraphBridge", "MAX_PAYLOAD_BYTES", "TOPIC", "PUB_QOS", "SUB_QOS"]

logger = logging.getLogger("neck_ros2")

TOPIC = "graph_update"
# ros2_knowledge_graph's own: rclcpp::QoS(1000).reliable() out, QoS(100).reliable() in.
PUB_QOS = wire.QoS(depth=1000)
SUB_QOS = wire.QoS(depth=100)
# A SYNC of a 20,000-element graph is some 4 MB of CDR; a larger sample is refused unread.
MAX_PAYLOAD_BYTES = 8 * 1024 * 1024
QUEUE = 10_000           # samples and graph events waiting for the bridge's thread
TICK_S = 0.02


class GraphBridge:
    """``graph`` on ``graph_update`` as participant ``graph_id`` (default: the node's name
    and the time in ns, as ros2_knowledge_graph names its own). ``ty`` builds and
    decodes the messages (:func:`neck_ros2.kg_msgs.register` is applied to it)."""

    def __init__(self, session: Any, node: wire.NodeId, ty: Any, graph: GraphBase, *,
                 graph_id: str | None = None):
        km.register(ty)
        self.ty = ty
        self.graph = graph
        self._log = LogThrottle(logger)
        self.protocol = GraphProtocol(ty, graph, graph_id or f"{node.name}{time.time_ns()}",
                                      wall_ns=time.time_ns, throttle=self._log)
        self._queue: queue.Queue[tuple[str, Any]] = queue.Queue(QUEUE)
        self._stop = threading.Event()
        type_hash = ty.type_hash(km.GRAPH_UPDATE)
        self._publisher = session.publisher(node, TOPIC, km.GRAPH_UPDATE, type_hash, PUB_QOS)
        self.endpoint = session.subscription(node, TOPIC, km.GRAPH_UPDATE, type_hash,
                                             self._on_sample, SUB_QOS)
        self._sub = graph.subscribe(self._on_event)
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="ros2-graph", daemon=True)
        self._thread.start()

    @property
    def counts(self) -> dict[str, int]:
        return dict(self.protocol.counts)

    @property
    def graph_id(self) -> str:
        return self.protocol.graph_id

    # -- called on other threads: queue only --------------------------------------------

    def _on_sample(self, payload: bytes, attachment: bytes | None, key: str) -> None:
        self._put(("sample", (payload, attachment, key)))

    def _on_event(self, event: Any) -> None:
        self._put(("event", event))

    def _put(self, item: tuple[str, Any]) -> None:
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.protocol.counts["rejected"] += 1
            self._log.warn("bridge", "graph_update dropped",
                           f"{QUEUE} items already wait for the bridge")

    # -- the bridge's thread ---------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._send(self.protocol.start(time.monotonic()))
            while not self._stop.is_set():
                try:
                    kind, item = self._queue.get(timeout=TICK_S)
                except queue.Empty:
                    kind, item = "", None
                events = []
                while kind:
                    if kind == "event":
                        events.append(item)
                    else:
                        if events:    # in order: our changes before the sample after them
                            self._send(self.protocol.local_events(events))
                            events = []
                        self._sample(*item)
                    try:
                        kind, item = self._queue.get_nowait()
                    except queue.Empty:
                        kind = ""
                if events:
                    self._send(self.protocol.local_events(events))
                self._send(self.protocol.tick(time.monotonic()))
        except BaseException as exc:   # a bug: kept, reported by check_health()
            self.error = exc
            logger.exception("the ROS 2 graph bridge stopped")

    def _sample(self, payload: bytes, attachment: bytes | None, key: str) -> None:
        msg = self.decode(payload, attachment, key)
        if msg is not None:
            self._send(self.protocol.incoming(msg))

    def decode(self, payload: bytes, attachment: bytes | None, key: str) -> Any:
        """The ``GraphUpdate`` of one sample, or None (counted, logged) if it is not one."""
        sender = key
        try:
            if attachment is None:
                raise wire.WireError("no attachment", where="attachment")
            att, _ = wire.decode_attachment(attachment)
            sender = att.gid.hex()
            if len(payload) > MAX_PAYLOAD_BYTES:
                raise wire.WireError(f"{len(payload)} bytes, more than {MAX_PAYLOAD_BYTES}",
                                     where="payload")
            wire.check_payload(payload)
            return self.ty.deserialize(payload, km.GRAPH_UPDATE)
        except Exception as exc:   # rosbags raises several kinds on malformed CDR
            self.protocol.counts["rejected"] += 1
            self._log.warn(sender, "graph_update rejected", f"{type(exc).__name__}: {exc}")
            return None

    def _send(self, msgs: list[Any]) -> None:
        for msg in msgs:
            self._publisher.put(self.ty.serialize(msg))

    # -- life ------------------------------------------------------------------------------

    def check_health(self) -> None:
        """Raise what stopped the bridge's thread, if something did."""
        if self.error is not None:
            raise RuntimeError(f"the ROS 2 graph bridge stopped: {self.error!r}") from self.error

    def close(self) -> None:
        self._sub.unsubscribe()
        self._stop.set()
        self._thread.join()
