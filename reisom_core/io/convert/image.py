"""sensor_msgs/Image <-> numpy: rgb8/bgr8/rgba8/bgra8/mono8 colour, 32FC1 (m) / 16UC1 (mm) depth, mono8 masks.

Readers validate encoding, step and data size and raise InputError naming the topic; depth is always returned
in metres (float32, 0 or NaN = invalid).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.convert._buffers import as_bytes
from reisom_core.io.convert.stamps import header
from reisom_core.io.messages import new_msg
from reisom_core.topics import FRAME_CAMERA

log = logging.getLogger(__name__)

# encoding -> (numpy dtype, channels)
ENCODINGS: dict[str, tuple[type, int]] = {
    "rgb8": (np.uint8, 3), "bgr8": (np.uint8, 3), "rgba8": (np.uint8, 4), "bgra8": (np.uint8, 4),
    "mono8": (np.uint8, 1), "8UC1": (np.uint8, 1), "8UC3": (np.uint8, 3),
    "mono16": (np.uint16, 1), "16UC1": (np.uint16, 1), "32FC1": (np.float32, 1),
}
DEPTH_MM_ENCODINGS = ("16UC1", "mono16")
MM_PER_M = 1000.0


def _where(topic: str) -> str:
    return f" on {topic}" if topic else ""


def image_to_msg(array: np.ndarray, stamp_ns: int, frame_id: str = FRAME_CAMERA, encoding: str | None = None) -> Any:
    """An Image holding ``array`` as is. Default encoding from the array: uint8 HxWx3 rgb8, HxWx4 rgba8,
    uint8 HxW mono8, uint16 HxW 16UC1, float32 HxW 32FC1. Pass ``encoding`` for bgr8 etc."""
    array = np.asarray(array)
    if encoding is None:
        if array.dtype == np.uint8 and array.ndim == 3 and array.shape[2] in (3, 4):
            encoding = "rgb8" if array.shape[2] == 3 else "rgba8"
        elif array.dtype == np.uint8 and array.ndim == 2:
            encoding = "mono8"
        elif array.dtype == np.uint16 and array.ndim == 2:
            encoding = "16UC1"
        elif array.dtype == np.float32 and array.ndim == 2:
            encoding = "32FC1"
        else:
            raise InputError(f"no image encoding for an array of dtype {array.dtype} and shape {array.shape}")
    if encoding not in ENCODINGS:
        raise InputError(f"unsupported image encoding {encoding!r}; supported: {', '.join(ENCODINGS)}")
    dtype, channels = ENCODINGS[encoding]
    expected_ndim = 2 if channels == 1 else 3
    if array.ndim != expected_ndim or (channels > 1 and array.shape[2] != channels) or array.dtype != dtype:
        raise InputError(f"{encoding} image needs a {np.dtype(dtype).name} array of shape "
                         f"{'(H, W)' if channels == 1 else f'(H, W, {channels})'}, got {array.dtype} {array.shape}")
    height, width = int(array.shape[0]), int(array.shape[1])
    itemsize = np.dtype(dtype).itemsize * channels
    data = np.ascontiguousarray(array, dtype=np.dtype(dtype).newbyteorder("<")).view(np.uint8).reshape(-1)
    return new_msg("sensor_msgs/msg/Image", header=header(stamp_ns, frame_id), height=height, width=width,
                   encoding=encoding, is_bigendian=0, step=width * itemsize, data=data)


def rgb_to_msg(rgb: np.ndarray, stamp_ns: int, frame_id: str = FRAME_CAMERA) -> Any:
    """An rgb8 Image of a uint8 (H, W, 3) RGB array."""
    return image_to_msg(rgb, stamp_ns, frame_id, "rgb8")


def depth_to_msg(depth_m: np.ndarray, stamp_ns: int, frame_id: str = FRAME_CAMERA, encoding: str = "32FC1") -> Any:
    """A depth Image of metric depth (H, W): 32FC1 metres as is, or 16UC1 millimetres (invalid, <= 0 or beyond
    65.535 m become 0)."""
    depth_m = np.asarray(depth_m)
    if depth_m.ndim != 2:
        raise InputError(f"depth must be (H, W), got shape {depth_m.shape}")
    if encoding == "32FC1":
        return image_to_msg(depth_m.astype(np.float32, copy=False), stamp_ns, frame_id, "32FC1")
    if encoding == "16UC1":
        mm = np.round(np.nan_to_num(depth_m.astype(np.float64), nan=0.0, posinf=0.0, neginf=0.0) * MM_PER_M)
        mm[(mm <= 0) | (mm > np.iinfo(np.uint16).max)] = 0
        return image_to_msg(mm.astype(np.uint16), stamp_ns, frame_id, "16UC1")
    raise InputError(f"depth encoding must be 32FC1 or 16UC1, got {encoding!r}")


def mask_to_msg(mask: np.ndarray, stamp_ns: int, frame_id: str = FRAME_CAMERA) -> Any:
    """A mono8 Image of a boolean mask (255 object, 0 background)."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise InputError(f"mask must be (H, W), got shape {mask.shape}")
    return image_to_msg(np.where(mask.astype(bool), 255, 0).astype(np.uint8), stamp_ns, frame_id, "mono8")


def msg_to_array(msg: Any, topic: str = "") -> tuple[np.ndarray, str]:
    """The pixel array of an Image (H, W) or (H, W, C) in its encoding's dtype, and the encoding.

    Raises InputError for an unknown encoding or a step/size that does not match width, height and encoding."""
    encoding = str(msg.encoding)
    if encoding not in ENCODINGS:
        raise InputError(f"unsupported image encoding {encoding!r}{_where(topic)}; supported: {', '.join(ENCODINGS)}")
    dtype, channels = ENCODINGS[encoding]
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    pixel_bytes = np.dtype(dtype).itemsize * channels
    row_bytes = width * pixel_bytes
    data = as_bytes(msg.data)
    if height <= 0 or width <= 0:
        raise InputError(f"empty {encoding} image ({width}x{height}){_where(topic)}")
    if step < row_bytes:
        raise InputError(f"{encoding} image{_where(topic)}: step {step} is smaller than width {width} x "
                         f"{pixel_bytes} bytes per pixel")
    if data.size != step * height:
        raise InputError(f"{encoding} image{_where(topic)}: data has {data.size} bytes, expected step {step} x "
                         f"height {height} = {step * height}")
    rows = data.reshape(height, step)[:, :row_bytes]
    order = ">" if int(msg.is_bigendian) else "<"
    pixels = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(order)).astype(dtype, copy=False)
    shape = (height, width) if channels == 1 else (height, width, channels)
    return pixels.reshape(shape).copy(), encoding


def msg_to_rgb(msg: Any, topic: str = "") -> np.ndarray:
    """uint8 (H, W, 3) RGB of an rgb8/bgr8/rgba8/bgra8/mono8 Image."""
    pixels, encoding = msg_to_array(msg, topic)
    if encoding in ("rgb8", "8UC3"):
        return pixels
    if encoding == "bgr8":
        return np.ascontiguousarray(pixels[..., ::-1])
    if encoding == "rgba8":
        return np.ascontiguousarray(pixels[..., :3])
    if encoding == "bgra8":
        return np.ascontiguousarray(pixels[..., 2::-1])
    if encoding in ("mono8", "8UC1"):
        return np.repeat(pixels[..., None], 3, axis=2)
    raise InputError(f"colour image{_where(topic)} has encoding {encoding!r}; expected rgb8, bgr8, rgba8, bgra8 "
                     "or mono8")


# No RGB-D sensor measures beyond this (m): farther, infinite or negative 32FC1 depth is invalid input.
MAX_SENSOR_DEPTH_M = 20.0


def msg_to_depth(msg: Any, topic: str = "") -> np.ndarray:
    """float32 (H, W) metric depth in metres of a 32FC1 (m) or 16UC1/mono16 (mm) Image; 0/NaN stay invalid, and
    infinite, negative or beyond-``MAX_SENSOR_DEPTH_M`` pixels become invalid (0) with a logged warning."""
    pixels, encoding = msg_to_array(msg, topic)
    if encoding == "32FC1":
        depth = pixels.astype(np.float32, copy=False)
        bad = np.isinf(depth) | (depth < 0) | (depth > MAX_SENSOR_DEPTH_M)  # NaN already means invalid
        if bad.any():
            log.warning("depth image%s: %d pixels infinite, negative or beyond %g m set invalid (0)", _where(topic),
                        int(bad.sum()), MAX_SENSOR_DEPTH_M)
            depth = np.where(bad, np.float32(0.0), depth)
        return depth
    if encoding in DEPTH_MM_ENCODINGS:
        return (pixels.astype(np.float32) / np.float32(MM_PER_M)).astype(np.float32)
    raise InputError(f"depth image{_where(topic)} has encoding {encoding!r}; expected 32FC1 (m) or 16UC1 (mm)")


def msg_to_mask(msg: Any, topic: str = "") -> np.ndarray:
    """bool (H, W) mask of a mono8/8UC1 Image (non-zero = object)."""
    pixels, encoding = msg_to_array(msg, topic)
    if encoding not in ("mono8", "8UC1"):
        raise InputError(f"mask image{_where(topic)} has encoding {encoding!r}; expected mono8")
    return pixels > 0
