"""A second CDR serializer for the golden-byte tests: cyclonedds-idl's IDL dataclasses.

:func:`idl_class` makes, for a message type of a rosbags store, the cyclonedds-idl
``IdlStruct`` with the same fields (recursively); :func:`to_idl` copies a rosbags message
into it, and ``idl.serialize()`` then writes CDR with cyclonedds' own code (alignment,
strings, sequences), independent of rosbags' serializer. The field layout comes from the
store, whose types are pinned to ROS's by their published hashes (test_types.py).
"""

from __future__ import annotations

from typing import Any

import cyclonedds_idl as ci
import numpy as np
from cyclonedds_idl import types as t
from rosbags.interfaces import Nodetype

_BASE = {"bool": bool, "byte": t.uint8, "char": t.uint8, "int8": t.int8, "uint8": t.uint8,
         "int16": t.int16, "uint16": t.uint16, "int32": t.int32, "uint32": t.uint32,
         "int64": t.int64, "uint64": t.uint64, "float32": t.float32, "float64": t.float64,
         "string": str}

_cache: dict[tuple[int, str], Any] = {}


def _field_type(store: Any, kind: Any, detail: Any) -> Any:
    if kind == Nodetype.BASE:
        return _BASE[detail[0]]
    if kind == Nodetype.NAME:
        return idl_class(store, detail)
    (sub_kind, sub), length = detail
    inner = _field_type(store, sub_kind, sub)
    array: Any = t.array        # generic at run time; typed as plain classes
    sequence: Any = t.sequence
    return array[inner, length] if kind == Nodetype.ARRAY else sequence[inner]


def idl_class(store: Any, typename: str) -> Any:
    key = (id(store), typename)
    if key not in _cache:
        fields = {name: _field_type(store, kind, detail)
                  for name, (kind, detail) in store.fielddefs[typename][1]}
        _cache[key] = ci.make_idl_struct(typename.replace("/", "_"), typename, fields)
    return _cache[key]


def to_idl(store: Any, typename: str, msg: Any) -> Any:
    """The cyclonedds-idl value of the rosbags message ``msg``."""
    values = {}
    for name, (kind, detail) in store.fielddefs[typename][1]:
        values[name] = _value(store, kind, detail, getattr(msg, name))
    return idl_class(store, typename)(**values)


def _value(store: Any, kind: Any, detail: Any, v: Any) -> Any:
    if kind == Nodetype.BASE:
        return v.item() if isinstance(v, np.generic) else v
    if kind == Nodetype.NAME:
        return to_idl(store, detail, v)
    (sub_kind, sub), _ = detail
    return [_value(store, sub_kind, sub, x) for x in (v.tolist() if isinstance(v, np.ndarray)
                                                       else v)]


_ZERO = {"bool": False, "string": ""}


def make(store: Any, typename: str, **given: Any) -> Any:
    """A cyclonedds-idl value of ``typename`` with ``given`` fields, every other zero
    (what a ROS node's default-constructed message holds)."""
    values = {}
    for name, (kind, detail) in store.fielddefs[typename][1]:
        if name in given:
            values[name] = given.pop(name)
        elif kind == Nodetype.BASE:
            values[name] = _ZERO.get(detail[0], 0.0 if detail[0].startswith("float") else 0)
        elif kind == Nodetype.NAME:
            values[name] = make(store, detail)
        elif kind == Nodetype.ARRAY:
            (sub_kind, sub), length = detail
            one = (make(store, sub) if sub_kind == Nodetype.NAME
                   else _ZERO.get(sub[0], 0.0 if sub[0].startswith("float") else 0))
            values[name] = [one] * length
        else:
            values[name] = []
    if given:
        raise TypeError(f"{typename} has no field {', '.join(given)}")
    return idl_class(store, typename)(**values)
