"""The values the graph holds: :class:`Node`, :class:`Edge` and :class:`Pose`.

Each validates itself and has a plain-data form (``to_dict``); how values relate to each
other (an edge needs both nodes, ...) is the graph's business. All three are frozen and
hashable, so events hand them out without copies. A :class:`Pose` keeps exactly what it
was given - ``rpy`` or ``quat``, never both, as finite floats; the quaternion is not
rewritten to unit norm, so a saved file reads back the same - and builds its matrix once.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import InvalidValue, PoseError
from .frames import matrix_to_quat, matrix_to_rpy, pose_matrices

TEXT = "text"
TRANSFORM = "transform"
EDGE_KINDS = (TEXT, TRANSFORM)

__all__ = ["Node", "Edge", "Pose", "TEXT", "TRANSFORM", "EDGE_KINDS", "check_name"]


def check_name(value: Any, where: str) -> str:
    """A node id, node type or text content: a non-empty string."""
    if not isinstance(value, str) or not value:
        raise InvalidValue(f"expected a non-empty string, got {value!r}", where=where)
    return value


def _numbers(value: Any, n: int, where: str) -> tuple[float, ...]:
    try:
        items = tuple(value)
    except TypeError:
        items = None
    # bool is an int subclass; True as a coordinate is a mistake, not 1.0. The
    # exact-type test is a fast path (this runs on every set_transform).
    if items is None or len(items) != n or not all(
        type(v) is float or type(v) is int
        or (isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_)))
        for v in items
    ):
        raise PoseError(f"expected {n} numbers, got {value!r}", where=where)
    try:
        floats = tuple(float(v) for v in items)
    except OverflowError:  # an integer too large for a float
        floats = (math.inf,)
    if not all(math.isfinite(v) for v in floats):
        raise PoseError(f"expected {n} finite numbers, got {value!r}", where=where)
    return floats


@dataclass(frozen=True, slots=True)
class Node:
    """A node: an instance ``id`` (also its frame name) of a ``type``."""

    id: str
    type: str

    def __post_init__(self) -> None:
        check_name(self.id, "id")
        check_name(self.type, "type")

    def to_dict(self) -> dict[str, str]:
        return {"id": self.id, "type": self.type}


@dataclass(frozen=True)
class Pose:
    """The pose of a child frame in its parent: ``xyz`` metres and ``rpy`` or ``quat``.

    ``rpy`` is roll, pitch, yaw in radians about the fixed axes X, Y, Z (ROS
    ``setRPY``); ``quat`` is ``(x, y, z, w)``. With neither, the rotation is the
    identity (stored as ``rpy = (0, 0, 0)``).
    """

    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] | None = None
    quat: tuple[float, float, float, float] | None = None
    # Computed once: the frame tree reuses them for every lookup.
    _matrix: np.ndarray = field(init=False, repr=False, compare=False)
    _inverse: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "xyz", _numbers(self.xyz, 3, "xyz"))
        if self.rpy is not None and self.quat is not None:
            raise PoseError("give either rpy or quat, not both", where="quat")
        if self.quat is not None:
            quat = _numbers(self.quat, 4, "quat")
            if not math.sqrt(sum(v * v for v in quat)) > 1e-12:
                raise PoseError(f"quaternion has zero norm: {self.quat!r}", where="quat")
            set_(self, "quat", quat)
        else:
            set_(self, "rpy", (0.0, 0.0, 0.0) if self.rpy is None else _numbers(self.rpy, 3, "rpy"))
        matrix, inverse = pose_matrices(self.xyz, self.rpy, self.quat)
        set_(self, "_matrix", matrix)
        set_(self, "_inverse", inverse)

    @classmethod
    def from_matrix(cls, matrix: Any, *, form: str = "rpy") -> Pose:
        """The pose of a 4x4 rigid transform, as ``rpy`` (default) or ``quat``."""
        m = np.asarray(matrix, dtype=float)
        if m.shape != (4, 4):
            raise PoseError(f"expected a 4x4 matrix, got shape {m.shape}", where="matrix")
        xyz = (float(m[0, 3]), float(m[1, 3]), float(m[2, 3]))
        if form == "rpy":
            return cls(xyz, rpy=matrix_to_rpy(m[:3, :3]))
        if form == "quat":
            return cls(xyz, quat=matrix_to_quat(m[:3, :3]))
        raise InvalidValue(f"form must be 'rpy' or 'quat', got {form!r}", where="form")

    def matrix(self) -> np.ndarray:
        """T_parent_child as a fresh 4x4 array."""
        return self._matrix.copy()

    def as_rpy(self) -> tuple[float, float, float]:
        return self.rpy if self.rpy is not None else matrix_to_rpy(self._matrix[:3, :3])

    def as_quat(self) -> tuple[float, float, float, float]:
        """Unit quaternion (x, y, z, w) of the rotation."""
        if self.quat is not None:
            n = math.sqrt(sum(v * v for v in self.quat))
            return tuple(v / n for v in self.quat)  # type: ignore[return-value]
        return matrix_to_quat(self._matrix[:3, :3])

    def to_dict(self) -> dict[str, list[float]]:
        out = {"xyz": list(self.xyz)}
        if self.quat is not None:
            out["quat"] = list(self.quat)
        else:
            out["rpy"] = list(self.rpy)  # type: ignore[arg-type]
        return out


@dataclass(frozen=True, slots=True)
class Edge:
    """A directed edge. ``kind`` is ``"text"`` (``content`` a string such as
    ``"want_see"``) or ``"transform"`` (``content`` the :class:`Pose` of target in source).
    """

    source: str
    target: str
    kind: str
    content: Any

    def __post_init__(self) -> None:
        check_name(self.source, "source")
        check_name(self.target, "target")
        if self.kind == TEXT:
            check_name(self.content, "content")
        elif self.kind == TRANSFORM:
            if not isinstance(self.content, Pose):
                raise InvalidValue(f"a transform edge holds a Pose, got {self.content!r}", where="content")
        else:
            raise InvalidValue(f"kind must be one of {EDGE_KINDS}, got {self.kind!r}", where="kind")

    @property
    def key(self) -> tuple[str, str, str, str | None]:
        """Identity in the graph: a transform is unique per ordered pair."""
        return (self.source, self.target, self.kind, self.content if self.kind == TEXT else None)

    @property
    def pose(self) -> Pose:
        if self.kind != TRANSFORM:
            raise InvalidValue(f"a {self.kind} edge has no pose", where="kind")
        return self.content

    def to_dict(self) -> dict[str, Any]:
        """The file form: text edges carry ``content``, transforms ``xyz`` + ``rpy``/``quat``."""
        out: dict[str, Any] = {"source": self.source, "target": self.target}
        if self.kind == TEXT:
            out["content"] = self.content
        else:
            out.update(self.content.to_dict())
        return out
