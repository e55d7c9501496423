"""The exception tree of the knowledge graph.

Each class also inherits the nearest builtin, so generic handlers keep working
(``except ValueError`` catches every graph error, ``except KeyError`` a missing node or
edge)::

    GraphError(ValueError)                  .where, .path, .message
    ├── NodeNotFound(GraphError, KeyError)  .node_id
    ├── EdgeNotFound(GraphError, KeyError)  .source, .target, .kind, .content
    ├── NodeTypeConflict(GraphError)        .node_id, .existing_type, .requested_type
    ├── InvalidValue(GraphError)            a malformed argument or file field
    │   ├── PoseError(InvalidValue)         bad xyz / rpy / quat
    │   └── SchemaError(InvalidValue)       a file or its layout: unreadable as TOML,
    │                                       unknown key or kind, bad schema
    ├── TransactionError(GraphError)        misuse of Graph.transaction()
    └── FrameError(GraphError)              .frames = (a, b); no chain between a and b
        ├── FrameLoop(FrameError)           the transform would close a loop
        └── UnknownFrame(FrameError, NodeNotFound)   a frame that is not a node

``where`` is the position of the offending value: a field name for API calls (``"xyz"``,
``"target"``) and a key path for files (``"edges[3].xyz"``); loaders prepend their own
position with :func:`at`. Tests assert on these types and attributes, never on text.
"""

from __future__ import annotations

from typing import Any


class GraphError(ValueError):
    """Base of every knowledge-graph error."""

    def __init__(self, message: str, *, where: str = "", path: str | None = None):
        super().__init__(message)
        self.message = message
        self.where = where
        self.path = path

    def __str__(self) -> str:
        # KeyError subclasses would otherwise print repr(message) in quotes.
        parts = [p for p in (self.path, self.where) if p]
        parts.append(self.message)
        return ": ".join(parts)


class NodeNotFound(GraphError, KeyError):
    def __init__(self, node_id: str, *, where: str = ""):
        super().__init__(f"node {node_id!r} does not exist", where=where)
        self.node_id = node_id


class EdgeNotFound(GraphError, KeyError):
    def __init__(self, source: str, target: str, kind: str, content: Any = None):
        what = f"{kind} edge {source!r} -> {target!r}"
        if content is not None:
            what += f" {content!r}"
        super().__init__(f"{what} does not exist")
        self.source = source
        self.target = target
        self.kind = kind
        self.content = content


class NodeTypeConflict(GraphError):
    def __init__(self, node_id: str, existing_type: str, requested_type: str):
        super().__init__(
            f"node {node_id!r} already exists with type {existing_type!r}, "
            f"cannot add it with type {requested_type!r}",
            where="type",
        )
        self.node_id = node_id
        self.existing_type = existing_type
        self.requested_type = requested_type


class InvalidValue(GraphError):
    """A malformed argument or file field; ``where`` names it."""


class PoseError(InvalidValue):
    """A malformed pose: wrong length, non-finite number, zero quaternion."""


class SchemaError(InvalidValue):
    """A file whose layout is wrong: unknown key or kind, missing key, bad schema."""


class TransactionError(GraphError):
    """An operation that is not allowed inside an open transaction."""


class FrameError(GraphError):
    """No transform chain joins the two frames in ``frames``."""

    def __init__(self, message: str, frames: tuple[str, str], *, where: str = ""):
        super().__init__(message, where=where)
        self.frames = frames


class FrameLoop(FrameError):
    """Setting the transform would make the frame graph cyclic (no longer a tree)."""


class UnknownFrame(FrameError, NodeNotFound):
    """A frame name that is not a node of the graph."""

    def __init__(self, node_id: str, frames: tuple[str, str]):
        GraphError.__init__(self, f"frame {node_id!r} is not a node of the graph")
        self.node_id = node_id
        self.frames = frames


def at(error: GraphError, prefix: str) -> GraphError:
    """Prefix ``error.where`` with a position (``edges[3]`` + ``xyz`` -> ``edges[3].xyz``).

    Mutates and returns the same exception, so its type and other attributes survive
    for callers that match on them.
    """
    if prefix:
        if not error.where:
            error.where = prefix
        elif error.where.startswith("["):
            error.where = prefix + error.where
        else:
            error.where = f"{prefix}.{error.where}"
    return error
