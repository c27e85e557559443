"""CDR (little endian) bytes of messages, as rclpy publishes and rosbag2 records them, via the reisom type store.

rclpy nodes publish these bytes with ``publisher.publish(raw)`` and receive them with ``raw=True``.
"""

from __future__ import annotations

from reisom_core.errors import InputError
from reisom_core.io.typestore import has_type, typestore


def typename_of(msg: object) -> str:
    """The ROS type name of a rosbags message object (``sensor_msgs/msg/Image``)."""
    name = getattr(msg, "__msgtype__", None)
    if not isinstance(name, str):
        raise InputError(f"{type(msg).__name__} is not a rosbags message (no __msgtype__); pass the type name")
    return name


def serialize(msg: object, typename: str | None = None) -> bytes:
    """CDR little-endian bytes (with the 4-byte encapsulation header) of a rosbags message object."""
    name = typename or typename_of(msg)
    if not has_type(name):
        raise InputError(f"cannot serialize: unknown message type {name!r}")
    try:
        return bytes(typestore().serialize_cdr(msg, name, little_endian=True))
    except InputError:
        raise
    except Exception as exc:  # rosbags' generated code raises struct/attribute/type errors
        raise InputError(f"cannot serialize a {name} message: {type(exc).__name__}: {exc}") from exc


def deserialize(raw: bytes | bytearray | memoryview, typename: str, where: str = "") -> object:
    """The rosbags message object decoded from CDR bytes; ``where`` (topic, file) is named in errors."""
    if not has_type(typename):
        raise InputError(f"cannot decode{' ' + where if where else ''}: unknown message type {typename!r}")
    try:
        return typestore().deserialize_cdr(bytes(raw), typename)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, ValueError...
        raise InputError(f"corrupt {typename} message{' on ' + where if where else ''}: {exc}") from exc
