"""The ROS 2 message types we write: rosbags' type store with our own types registered.

A :class:`Types` is one distribution's type store (Jazzy by default) plus the ``neck_msgs``
types whose ``.msg`` files ship in ``recording/msg`` (docs/recording.md documents them).
It builds messages with every field not given set to its zero value, so a builder names only
what it means (and works on a distribution whose type has more or fewer fields), and it
serializes to CDR with the 4-byte encapsulation header - the payload of a rosbag2 message
and of an rmw_zenoh sample alike. The type hashes (RIHS01) are the store's.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable
from dataclasses import dataclass
from importlib import resources
from typing import Any

import numpy as np

__all__ = ["Types", "types", "OWN_PACKAGE", "OWN_TYPES", "DEFAULT_DISTRO"]

OWN_PACKAGE = "neck_msgs"
OWN_TYPES = ("AttentionPoints", "AttentionEvent", "HeadGoal", "RunInfo")
DEFAULT_DISTRO = "jazzy"

_DTYPES = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32,
    "int64": np.int64, "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
}
_STRINGS = ("string", "wstring")


def own_msg_text(name: str) -> str:
    """The ``.msg`` text of our type ``name`` (one of :data:`OWN_TYPES`)."""
    return (resources.files(__package__) / "msg" / f"{name}.msg").read_text("utf-8")


@dataclass(frozen=True)
class _Spec:
    """How to build one type: its class, every field's zero value, and how a given value
    is coerced (None as it is, ``list``, or a numpy dtype for a numeric sequence)."""

    cls: Any
    zeros: dict[str, Any]
    coerce: dict[str, Any]


class Types:
    """One distribution's ROS 2 types with ours registered; see the module docstring."""

    def __init__(self, distro: str = DEFAULT_DISTRO):
        from rosbags.typesys import Stores, get_types_from_msg, get_typestore

        try:
            store = Stores[f"ROS2_{distro.upper()}"]
        except KeyError:
            names = sorted(s.name[5:].lower() for s in Stores if s.name.startswith("ROS2_"))
            raise ValueError(f"unknown ROS 2 distribution {distro!r}; rosbags knows "
                             f"{', '.join(names)}") from None
        self.distro = distro
        self.store = get_typestore(store)
        own: dict[str, Any] = {}
        for name in OWN_TYPES:
            own.update(get_types_from_msg(own_msg_text(name), f"{OWN_PACKAGE}/msg/{name}"))
        self.store.register(own)
        self._specs: dict[str, _Spec] = {}

    # -- building -------------------------------------------------------------------------

    def make(self, typename: str, **given: Any) -> Any:
        """A ``typename`` message from ``given`` fields, every other field zero/empty.
        Numeric sequences may be given as any sequence (they become numpy arrays). The
        zero values are shared between messages: treat built messages as read-only."""
        spec = self._specs.get(typename) or self._spec(typename)
        unknown = given.keys() - spec.coerce.keys()
        if unknown:
            raise TypeError(f"{typename} has no field {', '.join(sorted(unknown))}; its "
                            f"fields: {', '.join(spec.coerce)}")
        values = dict(spec.zeros)
        for name, value in given.items():
            how = spec.coerce[name]
            values[name] = (value if how is None else list(value) if how is list
                             else np.asarray(value, dtype=how))
        return spec.cls(**values)

    def cls(self, typename: str) -> Any:
        """The message class of ``typename`` (every field must then be given)."""
        return self.store.types[typename]

    def constant(self, typename: str, name: str) -> Any:
        """The value of constant ``name`` of ``typename`` (e.g. ``Marker.SPHERE_LIST``)."""
        return getattr(self.store.types[typename], name)

    def _spec(self, typename: str) -> _Spec:
        from rosbags.interfaces import Nodetype

        if typename not in self.store.fielddefs:
            raise KeyError(f"unknown message type {typename!r} in the {self.distro} store")
        zeros: dict[str, Any] = {}
        coerce: dict[str, Any] = {}
        # rosbags' field descriptions are nested tuples whose shape depends on the kind.
        fields: Any = self.store.fielddefs[typename][1]
        for name, (kind, detail) in fields:
            how: Any = None
            if kind == Nodetype.BASE:
                base = detail[0]
                zero: Any = "" if base in _STRINGS else _DTYPES[base](0).item()
            elif kind == Nodetype.NAME:
                zero = self.make(detail)
            else:
                (sub_kind, sub), length = detail
                numeric = sub_kind == Nodetype.BASE and sub[0] in _DTYPES
                how = _DTYPES[sub[0]] if numeric else list
                if numeric:
                    zero = np.zeros(length if kind == Nodetype.ARRAY else 0, dtype=how)
                elif kind == Nodetype.ARRAY:
                    one = self.make(sub) if sub_kind == Nodetype.NAME else (
                        "" if sub[0] in _STRINGS else _DTYPES[sub[0]](0).item())
                    zero = [one] * length
                else:
                    zero = []
            zeros[name], coerce[name] = zero, how
        spec = self._specs[typename] = _Spec(self.store.types[typename], zeros, coerce)
        return spec

    # -- wire ---------------------------------------------------------------------------

    def serialize(self, msg: Any) -> bytes:
        """CDR (little-endian, with its encapsulation header) of ``msg``."""
        return bytes(self.store.serialize_cdr(msg, msg.__msgtype__))

    def deserialize(self, data: bytes | memoryview, typename: str) -> Any:
        return self.store.deserialize_cdr(data, typename)

    def type_hash(self, typename: str) -> str:
        """REP 2011 hash (``RIHS01_...``) of ``typename``."""
        return self.store.hash_rihs01(typename)

    def msgdef(self, typename: str) -> str:
        """The ``ros2msg`` schema text of ``typename`` with its dependencies (what MCAP
        files carry)."""
        return self.store.generate_msgdef(typename, ros_version=2)[0]

    def unknown(self, typenames: Iterable[str]) -> list[str]:
        """Those of ``typenames`` this store does not know."""
        return [t for t in typenames if t not in self.store.fielddefs]


@functools.cache
def types(distro: str = DEFAULT_DISTRO) -> Types:
    """The shared :class:`Types` of ``distro`` (built once per process)."""
    return Types(distro)
