"""Time stamps: integer nanoseconds <-> builtin_interfaces/Time <-> float seconds, and std_msgs/Header."""

from __future__ import annotations

from typing import Any

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.messages import new_msg

NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """Nanoseconds of a builtin_interfaces/Time (rosbags or rclpy: fields ``sec``, ``nanosec``)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_stamp(ns: int) -> Any:
    """builtin_interfaces/Time of a non-negative nanosecond count (sec must fit int32)."""
    ns = int(ns)
    sec, nanosec = divmod(ns, NS_PER_S)
    if not 0 <= sec < 2**31:
        raise InputError(f"stamp {ns} ns is outside the builtin_interfaces/Time range (0 .. 2^31 s)")
    return new_msg("builtin_interfaces/msg/Time", sec=sec, nanosec=nanosec)


def seconds_to_ns(seconds: float) -> int:
    """Nanoseconds of a float time in seconds (rounded to the nearest ns)."""
    if not np.isfinite(seconds):
        raise InputError(f"stamp {seconds!r} s is not finite")
    return int(round(float(seconds) * NS_PER_S))


def ns_to_seconds(ns: int) -> float:
    return int(ns) / NS_PER_S


def seconds_array_to_ns(stamps_s: np.ndarray) -> list[int]:
    return [seconds_to_ns(s) for s in np.asarray(stamps_s, dtype=np.float64).reshape(-1)]


def header(stamp_ns: int, frame_id: str) -> Any:
    """std_msgs/Header with the stamp (ns) and frame id."""
    return new_msg("std_msgs/msg/Header", stamp=ns_to_stamp(stamp_ns), frame_id=str(frame_id))


def header_stamp_ns(msg: Any) -> int:
    """Nanoseconds of ``msg.header.stamp``."""
    return stamp_to_ns(msg.header.stamp)
