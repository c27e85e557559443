"""A known synthetic RGB-D scene for the import tests: a tilted textured plane seen by a colour camera and by a
separate depth camera (other intrinsics, size and pose), so a registration can be checked against the exact depth
the colour camera would see."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from reisom_core.types import CameraIntrinsics

COLOR = CameraIntrinsics(300.0, 302.0, 79.5, 59.5, 160, 120)
DEPTH = CameraIntrinsics(200.0, 200.0, 63.5, 47.5, 128, 96)
# T_color_depth: the depth camera 25 mm to the left of colour, turned by 2 degrees about y
T_COLOR_DEPTH = np.eye(4)
T_COLOR_DEPTH[:3, :3] = Rotation.from_euler("y", 2.0, degrees=True).as_matrix()
T_COLOR_DEPTH[:3, 3] = [-0.025, 0.001, 0.002]
# the plane n . p = d in the colour frame (normal tilted towards x)
PLANE_N = np.array([0.25, 0.1, 1.0]) / np.linalg.norm([0.25, 0.1, 1.0])
PLANE_D = 0.8


def plane_depth(K: CameraIntrinsics, T_color_cam: np.ndarray) -> np.ndarray:
    """Depth (m) the camera ``K`` at pose ``T_color_cam`` (cam -> colour frame) sees of the plane."""
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    rays = np.stack([(u - K.cx) / K.fx, (v - K.cy) / K.fy, np.ones_like(u, float)], -1)  # z = 1
    R, t = T_color_cam[:3, :3], T_color_cam[:3, 3]
    n_cam = R.T @ PLANE_N
    d_cam = PLANE_D - PLANE_N @ t
    return (d_cam / (rays @ n_cam)).astype(np.float32)


def colour_frame(t: int, K: CameraIntrinsics = COLOR) -> np.ndarray:
    """A textured frame whose content changes with ``t`` (a moving bright square on a checkerboard)."""
    u, v = np.meshgrid(np.arange(K.width), np.arange(K.height))
    img = np.zeros((K.height, K.width, 3), np.uint8)
    checker = ((u // 16 + v // 16) % 2).astype(np.uint8)
    img[..., 0] = 60 + 100 * checker
    img[..., 1] = 80 + (v * 120 // K.height).astype(np.uint8)
    img[..., 2] = 40 + (u * 150 // K.width).astype(np.uint8)
    x0 = 10 + 6 * t
    img[40:70, x0:x0 + 30] = (250, 250, 30)
    return img
