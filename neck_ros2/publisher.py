"""The head's records on ROS 2 topics, off the control loop's thread.

:class:`HeadPublisher` is a sink of the records a run makes (:mod:`recording.records`: the
attention feed's joint samples, points, events and goals, the run's description): its
:meth:`~HeadPublisher.put` only queues (a lossy :class:`recording.pipe.Pipe`, so a full
queue drops and counts, never waits). Its own thread encodes each record into the
recording's messages (:class:`recording.topics.Encoder`: ``joint_states`` at every state
read, ``/tf`` with it, ``/tf_static`` once, markers at most ten times a second, events,
goals; the head's topics under the node's namespace, tf's global), serializes them with rosbags and puts them on the session's publishers. So a slow
or absent ROS side costs the loop one queue put per record.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

from . import wire

__all__ = ["HeadPublisher", "topic_qos", "topic_name", "GLOBAL"]


# tf's topics are global by convention (tf2 listens on /tf and /tf_static whatever the
# node's namespace); the head's own topics go under the node's namespace.
GLOBAL = ("/tf", "/tf_static")


def topic_name(topic: Any) -> str:
    """The topic a record table entry is published on, relative to the node's namespace
    unless it is one of tf's."""
    return topic.name if topic.name in GLOBAL else topic.name.lstrip("/")


def topic_qos(topic: Any) -> wire.QoS:
    """A latched topic (``/tf_static``, the run's description) is transient local, depth 1
    (as tf2's static broadcaster); ``/tf`` depth 100 (its broadcaster's); others depth 10."""
    if topic.latched:
        return wire.QoS(durability=wire.TRANSIENT_LOCAL, depth=1)
    return wire.QoS(depth=100 if topic.name == "/tf" else 10)


class HeadPublisher:
    """Publishes the records ``put`` to it on ``session`` as ``node`` (see the module
    docstring). ``geometry`` (:class:`recording.records.HeadGeometry`) names the frames;
    ``joint_names`` what ``joint_states`` calls the records' ``pan`` and ``tilt`` (the
    head file's ``[names]``); ``stamp_offset_s`` maps the run's clock to wall time (0 for
    simulated time)."""

    def __init__(self, session: Any, node: wire.NodeId, ty: Any, geometry: Any, *,
                 joint_names: dict[str, str] | None = None, stamp_offset_s: float = 0.0,
                 maxsize: int = 4096):
        from recording.pipe import Pipe
        from recording.topics import TOPICS, Encoder, Stamper

        self.ty = ty
        self.encoder = Encoder(ty, geometry, stamper=Stamper(stamp_offset_s))
        self._rename = {k: v for k, v in (joint_names or {}).items() if k != v}
        self.publishers = {t.name: session.publisher(node, topic_name(t), t.type,
                                                     ty.type_hash(t.type), topic_qos(t))
                           for t in TOPICS.values()}
        self.sent: Counter[str] = Counter()
        self._pipe = Pipe(self._publish, maxsize=maxsize, name="ros2-publisher")

    def put(self, record: Any) -> bool:
        """Queue ``record``; False if it was dropped (a full queue)."""
        return self._pipe.put(record)

    def _publish(self, record: Any) -> None:
        serialize = self.ty.serialize
        for topic, _, msg in self.encoder.encode(record):
            if self._rename and topic.name == "/joint_states":
                msg.name = [self._rename.get(n, n) for n in msg.name]
            if self.publishers[topic.name].put(serialize(msg)):
                self.sent[topic.name] += 1

    @property
    def stats(self) -> dict[str, Any]:
        """Messages sent per topic, records dropped by the queue (per type), samples
        dropped before the session opened, and what stopped the thread (if anything)."""
        s = self._pipe.stats
        return {"sent": dict(self.sent), "dropped": dict(s.dropped),
                "unsent": {n: p.dropped for n, p in self.publishers.items() if p.dropped},
                "error": None if s.error is None else f"{type(s.error).__name__}: {s.error}"}

    def close(self, timeout: float | None = 5.0) -> dict[str, Any]:
        """Publish what is queued (up to ``timeout``) and stop; returns :attr:`stats`."""
        self._pipe.close(timeout)
        return self.stats
