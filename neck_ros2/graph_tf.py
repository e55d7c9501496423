"""The graph's transform edges on ``/tf``, as ros2_knowledge_graph publishes its TF edges.

:class:`GraphFrames` is a tick hook of the attention server: every ``period_s`` of the
run's clock it hands the graph's transform edges (parent: the edge's source, child: its
target) to its sink as one :class:`recording.records.Transforms`, which the head's
publisher encodes onto ``/tf``. So RViz and tf2 see the scene's frames (tables, persons,
objects) joined to the head's tree at the robot frame. A transform edge whose child is one
of the head's own frames is left out: the head's joints own those. We keep no static flag
(a ``STATICTF`` edge arrives as an ordinary transform), so every frame goes on ``/tf``,
re-sent each period as tf2 listeners forget a frame not heard of for ten seconds.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

__all__ = ["GraphFrames"]


class GraphFrames:
    """Tick hook: the transform edges of ``graph`` to ``put`` every ``period_s``, except
    those whose child is a frame of ``geometry`` (a ``HeadGeometry``) other than the robot's."""

    def __init__(self, graph: Any, geometry: Any, put: Callable[[Any], Any],
                 period_s: float = 1.0):
        self.graph, self.put = graph, put
        self.period_s = float(period_s)
        self._head = {geometry.robot_frame, geometry.pan_frame, geometry.tilt_frame,
                      geometry.camera_frame, geometry.optical_frame}
        self._next = -float("inf")

    def __call__(self, now: float) -> None:
        if now < self._next:
            return
        self._next = now + self.period_s
        from recording.records import Transform, Transforms

        transforms = tuple(
            Transform(e.source, e.target, tuple(e.pose.xyz), tuple(e.pose.as_quat()))
            for e in self.graph.edges(kind="transform") if e.target not in self._head)
        if transforms:
            self.put(Transforms(now, transforms))
