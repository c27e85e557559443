"""Reading array fields of rosbags or rclpy messages (numpy arrays, array.array, bytes, lists) as numpy."""

from __future__ import annotations

from typing import Any

import numpy as np


def as_array(values: Any, dtype: type) -> np.ndarray:
    """A 1-D numpy copy of an array field in ``dtype`` (works for numpy, array.array, bytes and lists)."""
    if isinstance(values, (bytes, bytearray, memoryview)):
        return np.frombuffer(values, dtype=np.uint8).astype(dtype)
    return np.array(values, dtype=dtype).reshape(-1)


def as_bytes(values: Any) -> np.ndarray:
    """A 1-D uint8 view/copy of a byte-array field (Image.data, PointCloud2.data)."""
    if isinstance(values, np.ndarray):
        return np.ascontiguousarray(values).view(np.uint8).reshape(-1)
    try:
        return np.frombuffer(memoryview(values).cast("B"), dtype=np.uint8)
    except TypeError:
        return np.asarray(values, dtype=np.uint8).reshape(-1)
