"""Attention points: the records clients send and the id scheme the server removes by.

An :class:`AttentionPoint` is one point of one stimulus instance, stamped in a frame, with
the paper's id ``type.instance.k``; a :class:`PointSink` is the two-method interface
clients talk to. The rule of removal (:func:`selector_matches`): whole components, never
a string prefix - removing ``table.t1`` takes ``table.t1.0`` but not ``table.t10.0`` - and
on the record's ``type`` and ``instance`` fields, so instance ids with dots are exact.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Protocol, cast, runtime_checkable

__all__ = ["AttentionPoint", "PointSink", "point_id", "selector_matches", "parse_selector",
           "make_points"]

XYZ = tuple[float, float, float]


def point_id(type: str, instance: str, k: int) -> str:
    return f"{type}.{instance}.{k}"


@dataclass(frozen=True, slots=True)
class AttentionPoint:
    """One point to look at: ``xyz`` metres in ``frame`` (a graph node id), sent at ``stamp``."""

    type: str
    instance: str
    index: int
    frame: str
    xyz: tuple[float, float, float]
    stamp: float = 0.0
    id: str = field(init=False)

    def __post_init__(self) -> None:
        for name in ("type", "instance", "frame"):
            v = getattr(self, name)
            if not isinstance(v, str) or not v:
                raise ValueError(f"{name} must be a non-empty string, got {v!r}")
        if "." in self.type:
            raise ValueError(f"a point type cannot contain '.', got {self.type!r}")
        if not isinstance(self.index, int) or self.index < 0:
            raise ValueError(f"index must be an int >= 0, got {self.index!r}")
        xyz = tuple(float(v) for v in self.xyz)
        if len(xyz) != 3 or not all(math.isfinite(v) for v in xyz):
            raise ValueError(f"xyz must be 3 finite numbers, got {self.xyz!r}")
        object.__setattr__(self, "xyz", xyz)
        object.__setattr__(self, "id", point_id(self.type, self.instance, self.index))


def make_points(type: str, instance: str, frame: str, xyzs: Iterable[Sequence[float]],
                stamp: float = 0.0) -> list[AttentionPoint]:
    """The points of one instance, ids ``type.instance.0`` ... in list order."""
    # The record checks the length: a wrong one is a ValueError naming it, not a cut.
    return [AttentionPoint(type, instance, k, frame, cast(XYZ, tuple(p)), stamp)
            for k, p in enumerate(xyzs)]


def selector_matches(point: AttentionPoint, type: str, instance: str | None = None) -> bool:
    """True if removing (``type``, ``instance``) - or all of ``type`` - covers ``point``."""
    return point.type == type and (instance is None or point.instance == instance)


def parse_selector(selector: str) -> tuple[str, str | None]:
    """``"table"`` -> (table, None); ``"table.t1"`` -> (table, t1). Types have no dots."""
    if not isinstance(selector, str) or not selector:
        raise ValueError(f"a selector is 'type' or 'type.instance', got {selector!r}")
    type_, sep, instance = selector.partition(".")
    return type_, (instance if sep else None)


@runtime_checkable
class PointSink(Protocol):
    """What clients need of the server."""

    def add_points(self, points: Sequence[AttentionPoint]) -> None:
        """Add or replace points (same id: new frame/xyz, epoch kept)."""

    def remove_points(self, type: str, instance: str | None = None) -> list[str]:
        """Remove every point of ``type`` (and ``instance``); returns the removed ids."""
