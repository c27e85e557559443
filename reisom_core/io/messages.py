"""Construct rosbags message objects by type name, with every field not given set to its zero value.

``new_msg("visualization_msgs/msg/Marker", type=11)`` spares callers spelling out the dozen nested fields a
standard message has; values given are checked only by the serializer.
"""

from __future__ import annotations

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


def new_msg(typename: str, **fields: Any) -> Any:
    """A rosbags message of ``typename`` with ``fields`` set and every other field zero/empty."""
    cls = msg_class(typename)
    _, fielddefs = typestore().fielddefs[typename]
    known = {name for name, _ in fielddefs}
    if unknown := set(fields) - known:
        raise InputError(f"{typename} has no field(s) {sorted(unknown)}; fields are {sorted(known)}")
    values = {name: fields[name] if name in fields else _field_default(desc) for name, desc in fielddefs}
    return cls(**values)
