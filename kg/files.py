"""A whole graph as plain data and as a TOML file, with errors that say where.

The layout::

    schema = 1

    [[nodes]]
    id = "robot"
    type = "robot"

    [[edges]]                 # a transform: the pose of target in source
    source = "robot"
    target = "table_1"
    xyz = [1.0, 0.0, 0.0]
    rpy = [0.0, 0.0, 0.0]     # or quat = [x, y, z, w]

    [[edges]]                 # a text edge
    source = "robot"
    target = "table_1"
    content = "want_see"

An edge may also say ``kind = "text"`` or ``kind = "transform"``; without it the kind
follows from its keys. Every error names its position (``edges[3].xyz``) in ``.where``
and the file in ``.path``, and keeps the type the graph would raise (``NodeNotFound``,
``PoseError``, ``SchemaError`` for the layout or the file itself). Loading is atomic
(one transaction), so a bad file leaves the graph as it was. :func:`read_toml` is the
one way TOML is read here: a regular file of at most :data:`MAX_FILE_BYTES`, refused
before it can exhaust memory. Scenario files reuse the ``[[nodes]]`` / ``[[edges]]``
layout through :func:`graph_from_entries` and its ``where`` prefix.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile
from collections.abc import Collection, Mapping, Sequence
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # the same parser, before it joined the standard library
    import tomli as tomllib

import tomli_w

from . import mutations
from .base import GraphBase
from .errors import GraphError, SchemaError, at
from .model import EDGE_KINDS, TEXT, TRANSFORM

SCHEMA = 1
# The largest TOML file read: ample for a graph of some 100,000 edges, and small enough
# that parsing it cannot exhaust memory (a device or an endless file is refused as such).
MAX_FILE_BYTES = 16 * 1024 * 1024
_POSE_KEYS = ("xyz", "rpy", "quat")

__all__ = ["SCHEMA", "MAX_FILE_BYTES", "graph_to_dict", "graph_from_dict", "graph_from_entries",
           "load_graph", "save_graph", "read_toml"]


def graph_to_dict(graph: GraphBase) -> dict[str, Any]:
    return {
        "schema": SCHEMA,
        "nodes": [node.to_dict() for node in graph.nodes()],
        "edges": [edge.to_dict() for edge in graph.edges()],
    }


def _join(prefix: str, name: str) -> str:
    if not prefix:
        return name
    return prefix + name if name.startswith("[") else f"{prefix}.{name}"


def _entries(value: Any, where: str) -> Sequence[Any]:
    if not isinstance(value, (list, tuple)):
        raise SchemaError(f"expected a list of tables, got {type(value).__name__}", where=where)
    return value


def _table(entry: Any, where: str, allowed: Collection[str], ignore: Collection[str]) -> Mapping[str, Any]:
    if not isinstance(entry, Mapping):
        raise SchemaError(f"expected a table, got {entry!r}", where=where)
    for key in entry:
        if key not in allowed and key not in ignore:
            raise SchemaError(f"unknown key {key!r} (expected one of {sorted(allowed)})",
                              where=_join(where, str(key)))
    return entry


def _node_mutation(entry: Any, where: str, ignore: Collection[str]) -> dict[str, Any]:
    entry = _table(entry, where, ("id", "type"), ignore)
    for key in ("id", "type"):
        if key not in entry:
            raise SchemaError(f"missing key {key!r}", where=_join(where, key))
    return mutations.add_node(entry["id"], entry["type"])


def _edge_mutation(entry: Any, where: str, ignore: Collection[str]) -> dict[str, Any]:
    if not isinstance(entry, Mapping):
        raise SchemaError(f"expected a table, got {entry!r}", where=where)
    kind = entry.get("kind")
    has_content = "content" in entry
    has_pose = any(key in entry for key in _POSE_KEYS)
    if kind is None:
        if has_content == has_pose:
            raise SchemaError("an edge has either content (text) or xyz/rpy/quat (transform)",
                              where=_join(where, "content" if has_content else "kind"))
        kind = TEXT if has_content else TRANSFORM
    elif kind not in EDGE_KINDS:
        raise SchemaError(f"unknown kind {kind!r} (expected one of {EDGE_KINDS})", where=_join(where, "kind"))
    fields = ("content",) if kind == TEXT else _POSE_KEYS
    entry = _table(entry, where, ("source", "target", "kind", *fields), ignore)
    for key in ("source", "target") + (("content",) if kind == TEXT else ()):
        if key not in entry:
            raise SchemaError(f"missing key {key!r}", where=_join(where, key))
    if kind == TEXT:
        return mutations.add_edge(entry["source"], entry["target"], entry["content"])
    return mutations.set_transform(entry["source"], entry["target"], entry.get("xyz"),
                                   entry.get("rpy"), entry.get("quat"))


def graph_from_entries(nodes: Any, edges: Any, graph: GraphBase | None = None, where: str = "",
                       ignore_keys: Collection[str] = ()) -> GraphBase:
    """Add ``[[nodes]]`` and ``[[edges]]`` entries to ``graph`` (a new :class:`kg.Graph`
    by default) and return it. Errors carry ``where`` like ``"<where>.edges[3].xyz"``.

    ``ignore_keys`` are extra keys the caller's own layout allows in an entry (the
    caller reads them itself); any other unknown key is an error. Nodes go in first,
    so edges may name nodes declared after them in the file.
    """
    if graph is None:
        from .graph import Graph

        graph = Graph()
    nodes_at, edges_at = _join(where, "nodes"), _join(where, "edges")
    planned: list[tuple[str, dict[str, Any]]] = []
    for i, entry in enumerate(_entries(nodes, nodes_at)):
        pos = f"{nodes_at}[{i}]"
        planned.append((pos, _node_mutation(entry, pos, ignore_keys)))
    for i, entry in enumerate(_entries(edges, edges_at)):
        pos = f"{edges_at}[{i}]"
        planned.append((pos, _edge_mutation(entry, pos, ignore_keys)))
    with graph.transaction():
        for pos, mutation in planned:
            try:
                graph.apply(mutation)
            except GraphError as exc:
                raise at(exc, pos) from exc
    return graph


def graph_from_dict(data: Any, graph: GraphBase | None = None) -> GraphBase:
    """Build (or extend) a graph from :func:`graph_to_dict` data, validated."""
    if not isinstance(data, Mapping):
        raise SchemaError(f"expected a table, got {type(data).__name__}")
    _table(data, "", ("schema", "nodes", "edges"), ())
    if "schema" not in data:
        raise SchemaError("missing key 'schema'", where="schema")
    if data["schema"] != SCHEMA or isinstance(data["schema"], bool):
        raise SchemaError(f"unsupported schema {data['schema']!r} (this version reads {SCHEMA})",
                          where="schema")
    return graph_from_entries(data.get("nodes", []), data.get("edges", []), graph)


def _file_error(message: str, path: Path) -> SchemaError:
    error = SchemaError(message)
    error.path = str(path)
    return error


def read_toml(path: str | os.PathLike[str], *, limit: int = MAX_FILE_BYTES) -> dict[str, Any]:
    """The TOML document in ``path``.

    ``OSError`` if it cannot be opened (``FileNotFoundError`` if it does not exist);
    :class:`kg.SchemaError` with ``.path`` if it is not a regular file, is larger than
    ``limit`` bytes, is not UTF-8 TOML, or nests deeper than the parser can follow.
    """
    path = Path(path)
    # Checked before opening: opening a device or a FIFO can block or act on it.
    if not stat.S_ISREG(os.stat(path).st_mode):
        raise _file_error("not a regular file (a TOML file is read whole, so a device, "
                          "pipe or directory is refused)", path)
    with open(path, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):  # replaced since the check
            raise _file_error("not a regular file", path)
        data = f.read(limit + 1)
    if len(data) > limit:
        raise _file_error(f"larger than {limit} bytes, the most a TOML file here may hold",
                          path)
    try:
        return tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:  # TOML is UTF-8 text
        raise _file_error(f"not valid TOML: {exc}", path) from None
    except RecursionError:
        raise _file_error("not valid TOML: arrays or tables nested too deeply to read", path) from None


def load_graph(path: str | os.PathLike[str], graph: GraphBase | None = None) -> GraphBase:
    """Read a TOML graph file; errors carry ``.path`` and ``.where``."""
    path = Path(path)
    data = read_toml(path)
    try:
        return graph_from_dict(data, graph)
    except GraphError as exc:
        exc.path = str(path)
        raise


def save_graph(graph: GraphBase, path: str | os.PathLike[str]) -> None:
    """Write ``graph`` as TOML, atomically: a temp file in the same directory, fsync,
    then ``os.replace``, so a reader sees the old file or the new one, never half."""
    path = Path(path)
    text = tomli_w.dumps(graph.to_dict())
    # mkstemp creates 0600; people edit these files, so keep the old file's mode.
    try:
        mode = path.stat().st_mode & 0o777
    except FileNotFoundError:
        mode = 0o644
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, mode)
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
