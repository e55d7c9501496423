"""Scenario files: the TOML description of an attention trial (a contract), read and validated.

:func:`load_scenario` and :func:`parse_scenario` turn the format below into a
:class:`attention.trials.scenario.Scenario`; :func:`scenario_path` resolves a command's
SCENARIO argument (a file, or a bundled scene's name such as ``exp1``)::

    schema = 1
    duration = 120.0                 # simulated seconds (> 0)
    robot = "robot"                  # the robot node's id (in [[nodes]], type "robot")
    [head]                           # optional: the head file's tables inline, or
                                     # file = "head.toml" (relative to the scenario)
    [[nodes]]                        # id, type
    [[edges]]                        # source, target, and either content = "want_see"
                                     # or xyz = [x, y, z] (+ optional rotation: rpy =
                                     # [roll, pitch, yaw] or quat = [x, y, z, w])
    [[events]]                       # at (s, non-decreasing), action, and its fields:
      # add_node:      id, type
      # remove_node:   id
      # add_edge:      source, target, content | xyz (+ rpy | quat)
      # remove_edge:   source, target, content | transform = true
      # set_transform: source, target, xyz (+ rpy | quat) (+ velocity = [vx, vy, vz] m/s:
      #                the frame moves at that speed, in the source frame, until its next
      #                change, keeping its rotation)
    [clients.TYPE]                   # optional: points = [[x, y, z], ...] for a client type

A transform is the pose of target in source, as in ``kg``'s own graph files
(:mod:`kg.files`): ``xyz`` metres, and the rotation either as ``rpy`` radians (fixed axes
X-Y-Z, ROS ``setRPY``) or as a quaternion ``quat = [x, y, z, w]`` (any non-zero norm), not
both; neither means no rotation.

Every problem is a :class:`ScenarioError` (a ``ConfigError``) whose ``key`` names the
entry, e.g. ``events[2].at`` or ``edges[0].xyz``: unknown keys, wrong types, malformed
poses, nodes that do not exist when an edge or event needs them, events out of order, a
``[clients.TYPE] points`` list over :data:`MAX_CLIENT_POINTS`, or an edge or event after
which the scene would ask for more than :data:`MAX_SCENE_POINTS` attention points at once
(what the planner and the bound are sized for: a 1,000-point scene simulates in seconds).
Structural checks replay the whole file on a scratch graph, so an event that would fail
at its time fails at load time instead, before anything runs.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from neck_driver.errors import ConfigError

from .scenario import ACTIONS, EdgeSpec, EventSpec, Scenario, apply_edge, apply_event

__all__ = ["Scenario", "ScenarioError", "bundled_scenarios", "load_scenario", "parse_scenario",
           "scenario_path"]

SCHEMA = 1
#: Most points a ``[clients.TYPE] points`` list may give each instance of the type.
MAX_CLIENT_POINTS = 1000
#: Most attention points a scene may ask for at once (want_see targets x their points).
MAX_SCENE_POINTS = 5000
_TOP_KEYS = {"schema", "duration", "robot", "head", "nodes", "edges", "events", "clients"}
_ACTION_KEYS = {
    "add_node": ({"id", "type"}, set()),
    "remove_node": ({"id"}, set()),
    "add_edge": ({"source", "target"}, {"content", "xyz", "rpy", "quat"}),
    "remove_edge": ({"source", "target"}, {"content", "transform"}),
    "set_transform": ({"source", "target", "xyz"}, {"rpy", "quat", "velocity"}),
}


class ScenarioError(ConfigError):
    """A scenario file or value is invalid; ``key`` names the entry."""


def _err(key: str, message: str, path: str | None) -> ScenarioError:
    where = f"{path}: " if path else ""
    return ScenarioError(f"{where}{key}: {message}", key=key, path=path)


# -- parsing -------------------------------------------------------------------------------

def _string(d: Mapping[str, Any], name: str, key: str, path: str | None) -> str:
    v = d.get(name)
    if not isinstance(v, str) or not v:
        raise _err(f"{key}.{name}" if key else name, f"expected a non-empty string, got {v!r}", path)
    return v


def _number(v: Any, key: str, path: str | None) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(float(v)):
        raise _err(key, f"expected a finite number, got {v!r}", path)
    return float(v)


def _vector(v: Any, key: str, path: str | None, names: str = "x, y, z") -> tuple[float, float, float]:
    if not isinstance(v, list) or len(v) != 3:
        raise _err(key, f"expected 3 numbers [{names}], got {v!r}", path)
    return tuple(_number(x, f"{key}[{i}]", path) for i, x in enumerate(v))  # type: ignore[return-value]


def _quat(v: Any, key: str, path: str | None) -> tuple[float, float, float, float]:
    if not isinstance(v, list) or len(v) != 4:
        raise _err(key, f"expected a quaternion of 4 numbers [x, y, z, w], got {v!r}", path)
    q = tuple(_number(x, f"{key}[{i}]", path) for i, x in enumerate(v))
    if not math.sqrt(sum(x * x for x in q)) > 1e-12:
        raise _err(key, f"a quaternion [x, y, z, w] must not have zero norm, got {v!r}", path)
    return q  # type: ignore[return-value]


def _table(v: Any, key: str, path: str | None) -> Mapping[str, Any]:
    if not isinstance(v, Mapping):
        raise _err(key, f"expected a table, got {v!r}", path)
    return v


def _array(data: Mapping[str, Any], name: str, path: str | None) -> list[Mapping[str, Any]]:
    v = data.get(name, [])
    if not isinstance(v, list):
        raise _err(name, f"expected an array of tables [[{name}]], got {v!r}", path)
    return [_table(x, f"{name}[{i}]", path) for i, x in enumerate(v)]


def _check_keys(d: Mapping[str, Any], allowed: set[str], key: str, path: str | None) -> None:
    for k in d:
        if k not in allowed:
            full = f"{key}.{k}" if key else k
            raise _err(full, f"unknown key (allowed: {', '.join(sorted(allowed))})", path)


def _edge(d: Mapping[str, Any], key: str, path: str | None, *, removal: bool = False,
          transform_only: bool = False) -> EdgeSpec:
    source = _string(d, "source", key, path)
    target = _string(d, "target", key, path)
    has_content = "content" in d
    if removal:
        has_transform = "transform" in d
        if has_transform and d["transform"] is not True:
            raise _err(f"{key}.transform", "expected true (remove the transform edge)", path)
        if has_content == has_transform:
            raise _err(key, "give either content = \"...\" (a text edge) or transform = true", path)
        if has_content:
            return EdgeSpec(source, target, _string(d, "content", key, path))
        return EdgeSpec(source, target, None, (0.0, 0.0, 0.0))
    has_pose = "xyz" in d or "rpy" in d or "quat" in d
    if transform_only or not has_content:
        if has_content:
            raise _err(f"{key}.content", "a transform edge has no content", path)
        if "xyz" not in d:
            raise _err(key, "give either content = \"...\" (a text edge) or xyz = [x, y, z]", path)
        xyz = _vector(d["xyz"], f"{key}.xyz", path)
        if "rpy" in d and "quat" in d:
            raise _err(key, "give the rotation either as rpy = [roll, pitch, yaw] or as "
                            "quat = [x, y, z, w], not both", path)
        if "quat" in d:
            return EdgeSpec(source, target, None, xyz, None, _quat(d["quat"], f"{key}.quat", path))
        rpy = (_vector(d["rpy"], f"{key}.rpy", path, "roll, pitch, yaw") if "rpy" in d
               else (0.0, 0.0, 0.0))
        return EdgeSpec(source, target, None, xyz, rpy)
    if has_pose:
        raise _err(key, "give either content (a text edge) or xyz/rpy/quat (a transform), "
                        "not both", path)
    return EdgeSpec(source, target, _string(d, "content", key, path))


def _event(d: Mapping[str, Any], i: int, path: str | None) -> EventSpec:
    key = f"events[{i}]"
    if "at" not in d:
        raise _err(f"{key}.at", "missing (the event's time in seconds)", path)
    at = _number(d["at"], f"{key}.at", path)
    if at < 0:
        raise _err(f"{key}.at", f"must be >= 0, got {at}", path)
    action = d.get("action")
    if action not in _ACTION_KEYS:
        raise _err(f"{key}.action", f"expected one of {', '.join(ACTIONS)}, got {action!r}", path)
    required, optional = _ACTION_KEYS[action]
    _check_keys(d, required | optional | {"at", "action"}, key, path)
    for name in sorted(required):
        if name not in d:
            raise _err(f"{key}.{name}", f"missing (required by {action})", path)
    if action == "add_node":
        return EventSpec(at, action, i, id=_string(d, "id", key, path), type=_string(d, "type", key, path))
    if action == "remove_node":
        return EventSpec(at, action, i, id=_string(d, "id", key, path))
    if action == "remove_edge":
        return EventSpec(at, action, i, edge=_edge(d, key, path, removal=True))
    if action == "add_edge":
        return EventSpec(at, action, i, edge=_edge(d, key, path))
    velocity = (_vector(d["velocity"], f"{key}.velocity", path, "vx, vy, vz") if "velocity" in d
                else None)
    return EventSpec(at, action, i, edge=_edge(d, key, path, transform_only=True), velocity=velocity)


def _head(v: Any, base_dir: Path | None, path: str | None) -> Any:
    from neck_driver import config as head_config

    table = _table(v, "head", path)
    try:
        if "file" in table:
            if len(table) != 1:
                raise _err("head", "give either file = \"head.toml\" or the head's tables inline", path)
            f = table["file"]
            if not isinstance(f, str) or not f:
                raise _err("head.file", f"expected a file name, got {f!r}", path)
            p = Path(f)
            if not p.is_absolute() and base_dir is not None:
                p = base_dir / p
            return head_config.load_config(p)
        return head_config.HeadConfig.from_dict(dict(table))
    except ScenarioError:
        raise
    except ConfigError as exc:
        inner = exc.key or ""
        key = f"head.{inner}" if inner else "head"
        message, in_file = str(exc), ""
        if exc.path and message.startswith(f"{exc.path}: "):  # from the head file
            message, in_file = message[len(exc.path) + 2:], f" (in {exc.path})"
        if inner and head_config.keyed(inner, message) == message:  # it names its key
            message = f"head.{message}"
        else:
            message = head_config.keyed(key, message)
        raise ScenarioError(f"{path + ': ' if path else ''}{message}{in_file}", key=key,
                            path=path) from None
    except OSError as exc:
        raise _err("head.file", f"cannot read the head file: {exc}", path) from None


def _client_points(v: Any, path: str | None) -> dict[str, list[tuple[float, float, float]]]:
    from ..clients import CLIENTS

    out = {}
    for type_name, spec in _table(v, "clients", path).items():
        key = f"clients.{type_name}"
        if type_name not in CLIENTS:
            raise _err(key, f"no client for type {type_name!r} (clients: {', '.join(CLIENTS)})", path)
        spec = _table(spec, key, path)
        _check_keys(spec, {"points"}, key, path)
        pts = spec.get("points")
        if not isinstance(pts, list) or not pts:
            raise _err(f"{key}.points", "expected a non-empty array of [x, y, z]", path)
        if len(pts) > MAX_CLIENT_POINTS:
            raise _err(f"{key}.points", f"{len(pts)} points; at most {MAX_CLIENT_POINTS} per "
                                        f"instance", path)
        out[type_name] = [_vector(p, f"{key}.points[{i}]", path) for i, p in enumerate(pts)]
    return out


def parse_scenario(data: Mapping[str, Any], *, path: str | None = None,
                   base_dir: Path | None = None, name: str = "scenario") -> Scenario:
    """Validate plain data (as read from TOML) into a :class:`Scenario`."""
    data = _table(data, "", path) if isinstance(data, Mapping) else _table(data, "scenario", path)
    _check_keys(data, _TOP_KEYS, "", path)
    if "schema" not in data:
        raise _err("schema", f"missing (this reader knows schema = {SCHEMA})", path)
    if data["schema"] != SCHEMA or isinstance(data["schema"], bool):
        raise _err("schema", f"unsupported schema {data['schema']!r} (expected {SCHEMA})", path)
    if "duration" not in data:
        raise _err("duration", "missing (simulated seconds)", path)
    duration = _number(data["duration"], "duration", path)
    if duration <= 0:
        raise _err("duration", f"must be > 0, got {duration}", path)
    robot = _string(data, "robot", "", path)

    nodes = []
    for i, d in enumerate(_array(data, "nodes", path)):
        _check_keys(d, {"id", "type"}, f"nodes[{i}]", path)
        nodes.append((_string(d, "id", f"nodes[{i}]", path), _string(d, "type", f"nodes[{i}]", path)))
    edges = []
    for i, d in enumerate(_array(data, "edges", path)):
        _check_keys(d, {"source", "target", "content", "xyz", "rpy", "quat"}, f"edges[{i}]", path)
        edges.append(_edge(d, f"edges[{i}]", path))
    events = [_event(d, i, path) for i, d in enumerate(_array(data, "events", path))]
    for a, b in zip(events, events[1:]):
        if b.at < a.at:
            raise _err(f"{b.key}.at", f"events out of order: {b.at} comes after {a.at} "
                                      f"({a.key})", path)
    head = _head(data["head"], base_dir, path) if "head" in data else None
    clients = _client_points(data["clients"], path) if "clients" in data else {}
    scenario = Scenario(duration, robot, nodes, edges, events, head, clients, path, name)
    _replay(scenario, path)
    return scenario


def _replay(s: Scenario, path: str | None) -> None:
    """Structural validation: build the graph and apply every event, naming the entry."""
    from kg import Graph, GraphError

    g = Graph()
    for i, (node_id, node_type) in enumerate(s.nodes):
        try:
            g.add_node(node_id, node_type)
        except GraphError as exc:
            raise _err(f"nodes[{i}]", str(exc), path) from None
    if not g.has_node(s.robot):
        raise _err("robot", f"the robot node {s.robot!r} is not in [[nodes]]", path)
    if g.get_node(s.robot).type != "robot":
        # Clients only answer want_see edges from nodes of type robot.
        raise _err("robot", f"the robot node {s.robot!r} must have type \"robot\", "
                            f"not {g.get_node(s.robot).type!r}", path)
    asked = _PointCount(g, s)
    for i, e in enumerate(s.edges):
        try:
            apply_edge(g, e)
        except GraphError as exc:
            raise _err(_where(f"edges[{i}]", exc), str(exc), path) from None
        asked.check(f"edges[{i}]", path, e.content is not None)
    for ev in s.events:
        try:
            apply_event(g, ev)
        except GraphError as exc:
            raise _err(_where(ev.key, exc), str(exc), path) from None
        asked.check(ev.key, path, ev.action in ("add_node", "remove_node")
                    or (ev.edge is not None and ev.edge.content is not None))


class _PointCount:
    """How many attention points the scene asks for at once: each want_see target of a
    known type brings its client's points (the scene's list or the type's own)."""

    def __init__(self, graph: Any, scenario: Scenario):
        from ..clients import CLIENTS, ROBOT_TYPE, WANT_SEE

        self.graph = graph
        self.per_type = {name: len(scenario.client_points.get(name, cls.points))
                         for name, cls in CLIENTS.items()}
        self.robot_type, self.want = ROBOT_TYPE, WANT_SEE

    def check(self, key: str, path: str | None, changed: bool) -> None:
        if not changed:
            return
        g = self.graph
        targets = set()
        for e in g.edges(kind="text", content=self.want):
            if g.has_node(e.source) and g.get_node(e.source).type == self.robot_type:
                targets.add(e.target)
        total = sum(self.per_type.get(g.get_node(t).type, 0) for t in targets if g.has_node(t))
        if total > MAX_SCENE_POINTS:
            raise _err(key, f"the scene asks for {total} attention points at once here; at "
                            f"most {MAX_SCENE_POINTS}", path)


def _where(prefix: str, exc: Exception) -> str:
    """``events[2]`` + the graph error's field (``target``) -> ``events[2].target``."""
    w = getattr(exc, "where", "")
    return f"{prefix}.{w}" if w and not w.startswith("[") else prefix


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; :class:`ScenarioError` on any problem."""
    from kg import GraphError
    from kg.files import read_toml

    p = Path(path)
    try:
        data = read_toml(p)  # a regular file of bounded size, TOML nested within reason
    except FileNotFoundError:
        if p.parent.name:  # a path: the user meant a file
            reason = "no such file"
        else:  # a bare name might have meant a bundled scene
            reason = (f"no such file, and no bundled scene of that name (bundled: "
                      f"{', '.join(bundled_scenarios())})")
        raise ScenarioError(f"{p}: cannot read the scenario: {reason}", key="",
                            path=str(p)) from None
    except OSError as exc:
        raise ScenarioError(f"{p}: cannot read the scenario: {exc.strerror or exc}", key="",
                            path=str(p)) from None
    except GraphError as exc:
        raise ScenarioError(f"{p}: {exc.message}", key="", path=str(p)) from None
    return parse_scenario(data, path=str(p), base_dir=p.parent, name=p.stem)


def bundled_scenarios() -> dict[str, Path]:
    """The scenario files shipped in ``attention/scenarios``, by stem."""
    d = Path(__file__).with_name("scenarios")
    return {p.stem: p for p in sorted(d.glob("*.toml"))}


def scenario_path(name: str | Path) -> Path:
    """The file a command's SCENARIO argument means: an existing file; else, for a bare
    name (``exp1`` or ``exp1.toml``, no directory), the bundled scene of that name; else
    the path as given, which :func:`load_scenario` then reports missing."""
    path = Path(name)
    if path.exists():
        return path
    stem = path.name[:-5] if path.name.endswith(".toml") else path.name
    bundled = bundled_scenarios()
    if stem in bundled and not path.parent.name:
        return bundled[stem]
    return path
