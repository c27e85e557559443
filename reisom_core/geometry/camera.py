"""Pinhole camera geometry: project camera-frame points, back-project depth images, voxel-downsample clouds.

Camera frame = optical frame (x right, y down, z forward). Pixel (u, v) = (column, row) with integer values at
pixel centres: u = fx x / z + cx. ``project`` and ``pixel_rays`` take torch or numpy; depth back-projection and
voxel downsampling are numpy.
"""

from __future__ import annotations

import numpy as np
import torch
from jaxtyping import Bool, Float, Int

from ..errors import InputError
from ..types import CameraIntrinsics
from ._backend import numpy_compatible
from .se3 import transform_points

Tensor = torch.Tensor


def _K_of(intrinsics: CameraIntrinsics | np.ndarray | Tensor) -> np.ndarray | Tensor:
    if isinstance(intrinsics, CameraIntrinsics):
        return intrinsics.K
    return intrinsics


@numpy_compatible
def _project(points: Tensor, K: Tensor) -> tuple[Tensor, Tensor]:
    K = K.to(points.dtype)
    if K.ndim > 2:  # batched K (B, 3, 3) against points (B, N, 3)
        K = K[..., None, :, :]
    z = points[..., 2]
    zs = torch.where(z.abs() < 1e-12, torch.full_like(z, 1e-12), z)
    u = K[..., 0, 0] * points[..., 0] / zs + K[..., 0, 2]
    v = K[..., 1, 1] * points[..., 1] / zs + K[..., 1, 2]
    return torch.stack([u, v], -1), z


def project(
    points_cam: Float[Tensor, "... 3"] | Float[np.ndarray, "... 3"],
    intrinsics: CameraIntrinsics | Float[np.ndarray, "3 3"] | Float[Tensor, "3 3"],
) -> tuple[Float[Tensor, "... 2"], Float[Tensor, "..."]]:
    """Pixels (u, v) and depth z of camera-frame points. Points with z <= 0 get meaningless pixels: check z.

    ``intrinsics`` is a CameraIntrinsics or K (3, 3) (or (B, 3, 3) with points (B, N, 3)). Differentiable in torch.
    """
    K = _K_of(intrinsics)
    if isinstance(points_cam, Tensor) and not isinstance(K, Tensor):
        K = torch.as_tensor(K, dtype=points_cam.dtype, device=points_cam.device)
    return _project(points_cam, K)


def in_image(uv: Float[np.ndarray, "... 2"], z: Float[np.ndarray, "..."], intrinsics: CameraIntrinsics):
    """True where a projected point lies in front of the camera and inside the image (pixel-centre rounding)."""
    lib = torch if isinstance(uv, Tensor) else np
    u, v = uv[..., 0], uv[..., 1]
    ok = (z > 0) & (u > -0.5) & (v > -0.5) & (u < intrinsics.width - 0.5) & (v < intrinsics.height - 0.5)
    return ok if lib is np else ok.bool()


@numpy_compatible
def _rays(uv: Tensor, K: Tensor) -> Tensor:
    K = K.to(uv.dtype)
    x = (uv[..., 0] - K[0, 2]) / K[0, 0]
    y = (uv[..., 1] - K[1, 2]) / K[1, 1]
    return torch.stack([x, y, torch.ones_like(x)], -1)


def pixel_rays(uv, intrinsics: CameraIntrinsics | np.ndarray) -> Float[np.ndarray, "... 3"]:
    """Camera-frame ray directions K^-1 [u, v, 1] (z component 1, not unit length) through pixels (u, v)."""
    K = _K_of(intrinsics)
    if isinstance(uv, Tensor) and not isinstance(K, Tensor):
        K = torch.as_tensor(K, dtype=uv.dtype, device=uv.device)
    return _rays(uv, K)


def backproject_depth(
    depth_m: Float[np.ndarray, "H W"], intrinsics: CameraIntrinsics | Float[np.ndarray, "3 3"]
) -> tuple[Float[np.ndarray, "H W 3"], Bool[np.ndarray, "H W"]]:
    """Point map (H, W, 3) in the camera frame (z = depth) and its validity (finite and > 0).

    Invalid pixels hold NaN in the point map.
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.ndim != 2:
        raise InputError(f"backproject_depth: depth must be (H, W), got shape {depth.shape}")
    K = np.asarray(_K_of(intrinsics), dtype=np.float64)
    H, W = depth.shape
    valid = np.isfinite(depth) & (depth > 0)
    u = np.arange(W, dtype=np.float64)[None, :]
    v = np.arange(H, dtype=np.float64)[:, None]
    x = (u - K[0, 2]) / K[0, 0] * depth
    y = (v - K[1, 2]) / K[1, 1] * depth
    pts = np.stack([x, y, depth], -1)
    pts[~valid] = np.nan
    return pts, valid


def depth_to_points(
    depth_m: Float[np.ndarray, "H W"],
    intrinsics: CameraIntrinsics | Float[np.ndarray, "3 3"],
    T_frame_cam: Float[np.ndarray, "4 4"] | None = None,
    mask: Bool[np.ndarray, "H W"] | None = None,
    colors: Float[np.ndarray, "H W 3"] | np.ndarray | None = None,
    stride: int = 1,
) -> tuple[Float[np.ndarray, "N 3"], Int[np.ndarray, "N 2"], np.ndarray | None]:
    """The valid pixels of a depth image as a point cloud in another frame (the paper's sec. 3.2 back-projection).

    p_frame = T_frame_cam @ (D(u, v) K^-1 [u, v, 1]). With world-to-camera extrinsics [R | t] (``T_cam_frame``),
    ``T_frame_cam = invert_T(T_cam_frame)`` and this equals the paper's P = R^T (D K^-1 [u v 1]^T - t).
    Returns (points (N, 3), pixels (N, 2) as (u, v) ints, colors (N, C) or None). ``mask`` restricts the pixels,
    ``stride`` subsamples rows and columns; uint8 colors are scaled to 0..1.
    """
    pts, valid = backproject_depth(depth_m, intrinsics)
    if mask is not None:
        if mask.shape != valid.shape:
            raise InputError(f"depth_to_points: mask shape {mask.shape} != depth shape {valid.shape}")
        valid = valid & mask
    if stride > 1:
        sub = np.zeros_like(valid)
        sub[::stride, ::stride] = True
        valid = valid & sub
    vv, uu = np.nonzero(valid)
    p = pts[vv, uu]
    if T_frame_cam is not None:
        p = transform_points(np.asarray(T_frame_cam, dtype=np.float64), p)
    c = None
    if colors is not None:
        colors = np.asarray(colors)
        c = colors[vv, uu]
        c = c.astype(np.float64) / 255.0 if colors.dtype == np.uint8 else c.astype(np.float64)
    return p, np.stack([uu, vv], -1), c


def voxel_downsample(
    points: Float[np.ndarray, "N 3"], voxel_size_m: float, colors: np.ndarray | None = None
) -> tuple[Float[np.ndarray, "M 3"], np.ndarray | None]:
    """Average points (and colors) per cubic voxel of the given edge length; non-finite points are dropped.

    Output order follows the voxels' lexicographic order, so the result is deterministic.
    """
    if voxel_size_m <= 0:
        raise InputError(f"voxel_downsample: voxel size must be > 0, got {voxel_size_m}")
    points = np.asarray(points, dtype=np.float64)
    keep = np.isfinite(points).all(-1)
    points = points[keep]
    if colors is not None:
        colors = np.asarray(colors, dtype=np.float64)[keep]
    if len(points) == 0:
        return points.reshape(0, 3), (None if colors is None else colors.reshape(0, colors.shape[-1]))
    keys = np.floor(points / voxel_size_m).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    M = len(counts)
    out = np.stack([np.bincount(inv, points[:, k], minlength=M) for k in range(3)], -1) / counts[:, None]
    out_c = None
    if colors is not None:
        out_c = np.stack([np.bincount(inv, colors[:, k], minlength=M) for k in range(colors.shape[-1])], -1)
        out_c /= counts[:, None]
    return out, out_c


def look_at(eye: Float[np.ndarray, "3"], target: Float[np.ndarray, "3"],
            up: Float[np.ndarray, "3"] = (0.0, 0.0, 1.0)) -> Float[np.ndarray, "4 4"]:
    """T_frame_cam of an optical-frame camera (x right, y down, z forward) at ``eye`` looking at ``target``, with
    ``up`` (in the same frame) pointing up in the image; any right vector when looking along ``up``."""
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    z = target - eye
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-6:
        x = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x = x / np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, eye
    return T
