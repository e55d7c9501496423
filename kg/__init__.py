"""kg: the knowledge graph that carries the robot's knowledge and perceptual needs.

Nodes ``(id, type)``; text edges (``want_see``, ``is_at``, a self edge for a
one-argument predicate) and transform edges (the pose of the target frame in the
source frame, ROS conventions); queries; frame lookups through the transform tree;
change subscriptions; files. Node ids double as frame names.

    >>> from kg import Graph
    >>> g = Graph()
    >>> _ = g.add_node("robot", "robot"); _ = g.add_node("table_1", "table")
    >>> _ = g.set_transform("robot", "table_1", xyz=(1.0, 0.0, 0.0), rpy=(0.0, 0.0, 0.0))
    >>> _ = g.add_edge("robot", "table_1", "want_see")
    >>> g.transform_point((0.0, 0.0, 0.75), "table_1", "robot").tolist()
    [1.0, 0.0, 0.75]

Modules: :mod:`kg.model` (values), :mod:`kg.base` (the interface, ``GraphBase``),
:mod:`kg.graph` (the in-process ``Graph``), :mod:`kg.store` (its tables and indexes),
:mod:`kg.frames` (pose math, frame tree, cache), :mod:`kg.events` (events, filters,
delivery), :mod:`kg.mutations` (mutations as plain data), :mod:`kg.files` (dict and
TOML), :mod:`kg.errors`.

``kg`` depends on the standard library, numpy and tomli-w only; it knows nothing of
servos or attention.
"""

from .base import GraphBase
from .errors import (
    EdgeNotFound,
    FrameError,
    FrameLoop,
    GraphError,
    InvalidValue,
    NodeNotFound,
    NodeTypeConflict,
    PoseError,
    SchemaError,
    TransactionError,
    UnknownFrame,
)
from .events import Event, Subscription
from .files import SCHEMA, graph_from_dict, graph_from_entries, load_graph, save_graph
from .graph import Graph
from .model import TEXT, TRANSFORM, Edge, Node, Pose

__all__ = [
    "Graph",
    "GraphBase",
    "Node",
    "Edge",
    "Pose",
    "Event",
    "Subscription",
    "TEXT",
    "TRANSFORM",
    "SCHEMA",
    "graph_from_entries",
    "graph_from_dict",
    "load_graph",
    "save_graph",
    "GraphError",
    "NodeNotFound",
    "EdgeNotFound",
    "NodeTypeConflict",
    "InvalidValue",
    "PoseError",
    "SchemaError",
    "TransactionError",
    "FrameError",
    "FrameLoop",
    "UnknownFrame",
]
