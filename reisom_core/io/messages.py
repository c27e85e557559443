"""Construct rosbags message objects by type name, with every field not given set to its zero value.

``new_msg("visualization_msgs/msg/Marker", type=11)`` spares callers spelling out the dozen nested fields a
standard message has; values given are checked only by the serializer.
"""

from __future__ import annotations

import functools
from typing import Any

import numpy as np
from rosbags.typesys.base import Nodetype

from reisom_core.errors import InputError
from reisom_core.io.typestore import msg_class, typestore

# numpy dtypes rosbags uses for arrays of ROS base types.
BASE_DTYPES: dict[str, type] = {
    "bool": np.bool_, "byte": np.uint8, "char": np.uint8, "int8": np.int8, "uint8": np.uint8,
    "int16": np.int16, "uint16": np.uint16, "int32": np.int32, "uint32": np.uint32, "int64": np.int64,
    "uint64": np.uint64, "float32": np.float32, "float64": np.float64,
}


def _base_default(name: str) -> Any:
    if name == "string":
        return ""
    if name == "bool":
        return False
    if name in ("float32", "float64"):
        return 0.0
    return 0


def _field_default(desc: tuple) -> Any:
    kind, args = desc
    if kind == Nodetype.BASE:
        return _base_default(args[0])
    if kind == Nodetype.NAME:
        return new_msg(args)
    (subkind, subargs), count = args
    if kind == Nodetype.ARRAY:
        if subkind == Nodetype.BASE and subargs[0] != "string":
            return np.zeros(count, dtype=BASE_DTYPES[subargs[0]])
        return [_field_default((subkind, subargs)) for _ in range(count)]
    if subkind == Nodetype.BASE and subargs[0] != "string":
        return np.zeros(0, dtype=BASE_DTYPES[subargs[0]])
    return []


@functools.lru_cache(maxsize=None)
def _fields_of(typename: str) -> tuple[type, tuple[tuple[str, tuple], ...], frozenset[str]]:
    cls = msg_class(typename)
    _, fielddefs = typestore().fielddefs[typename]
    return cls, tuple((name, desc) for name, desc in fielddefs), frozenset(name for name, _ in fielddefs)


def new_msg(typename: str, **fields: Any) -> Any:
    """A rosbags message of ``typename`` with ``fields`` set and every other field zero/empty."""
    cls, fielddefs, known = _fields_of(typename)
    if not known.issuperset(fields):
        raise InputError(f"{typename} has no field(s) {sorted(set(fields) - known)}; fields are {sorted(known)}")
    return cls(**{name: fields[name] if name in fields else _field_default(desc) for name, desc in fielddefs})


def point_msgs(xyz: np.ndarray, typename: str = "geometry_msgs/msg/Point") -> list[Any]:
    """geometry_msgs/Point (or another x, y, z message) objects of an (N, 3) array, built fast."""
    cls = msg_class(typename)
    return [cls(x, y, z) for x, y, z in np.asarray(xyz, dtype=np.float64).reshape(-1, 3).tolist()]
