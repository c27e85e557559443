"""sensor_msgs/CameraInfo <-> CameraIntrinsics (undistorted pinhole), with image-size checks."""

from __future__ import annotations

from typing import Any

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.convert._buffers import as_array
from reisom_core.io.convert.stamps import header
from reisom_core.io.messages import new_msg
from reisom_core.topics import FRAME_CAMERA
from reisom_core.types import CameraIntrinsics


def _where(topic: str) -> str:
    return f" on {topic}" if topic else ""


def intrinsics_to_msg(intrinsics: CameraIntrinsics, stamp_ns: int, frame_id: str = FRAME_CAMERA) -> Any:
    """CameraInfo of an undistorted pinhole camera (plumb_bob with zero distortion, R = I, P = [K | 0])."""
    K = intrinsics.K
    P = np.zeros((3, 4))
    P[:, :3] = K
    return new_msg("sensor_msgs/msg/CameraInfo", header=header(stamp_ns, frame_id), height=int(intrinsics.height),
                   width=int(intrinsics.width), distortion_model="plumb_bob", d=np.zeros(5, dtype=np.float64),
                   k=K.reshape(-1).astype(np.float64), r=np.eye(3).reshape(-1), p=P.reshape(-1))


def msg_to_intrinsics(msg: Any, topic: str = "", image_size: tuple[int, int] | None = None,
                      allow_distortion: bool = False) -> CameraIntrinsics:
    """CameraIntrinsics from a CameraInfo's K, width and height.

    ``image_size`` (width, height) of the images the camera info belongs to: a mismatch is an InputError.
    Non-zero distortion is an InputError unless ``allow_distortion`` (reisom expects rectified images)."""
    K = as_array(msg.k, np.float64)
    if K.size != 9:
        raise InputError(f"CameraInfo{_where(topic)}: K has {K.size} values, expected 9")
    K = K.reshape(3, 3)
    width, height = int(msg.width), int(msg.height)
    if width <= 0 or height <= 0:
        raise InputError(f"CameraInfo{_where(topic)} has no image size ({width}x{height})")
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0 or abs(K[2, 2] - 1.0) > 1e-9:
        raise InputError(f"CameraInfo{_where(topic)} is not calibrated: K = {K.reshape(-1).tolist()}")
    distortion = as_array(msg.d, np.float64)
    if not allow_distortion and distortion.size and np.any(np.abs(distortion) > 1e-9):
        raise InputError(f"CameraInfo{_where(topic)} has non-zero distortion {distortion.tolist()} "
                         f"({msg.distortion_model}); reisom expects rectified images (e.g. image_proc's image_rect)")
    intrinsics = CameraIntrinsics.from_K(K, width, height)
    if image_size is not None:
        check_image_size(intrinsics, image_size[0], image_size[1], topic)
    return intrinsics


def check_image_size(intrinsics: CameraIntrinsics, width: int, height: int, topic: str = "",
                     frame: int | None = None) -> None:
    """InputError when an image of ``width`` x ``height`` does not match the camera info's size."""
    if (int(width), int(height)) != (intrinsics.width, intrinsics.height):
        where = _where(topic) + (f" at frame {frame}" if frame is not None else "")
        raise InputError(f"image size {width}x{height}{where} does not match the CameraInfo size "
                         f"{intrinsics.width}x{intrinsics.height}")
