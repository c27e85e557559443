"""CPU rendering of a mesh seen by a pinhole camera: a silhouette mask (OpenCV triangle fill) and a depth image
(z of the first Embree ray hit per pixel), as the paper renders the object's mask from mesh + pose.

Pixel convention: integer (u, v) = pixel centre (as in ``camera.project``). Triangles are clipped at the near
plane (z = ``near_m``) in 3D before projection, so meshes crossing the camera plane render correctly.
"""

from __future__ import annotations

import cv2
import numpy as np
from jaxtyping import Bool, Float, Int

from ..errors import InputError
from ..types import CameraIntrinsics
from .raycast import MeshRaycaster
from .se3 import invert_T, transform_points

_SHIFT = 4  # fixed-point fraction bits for cv2 (1/16 pixel)
_MAX_PX = 1.0e7  # projected coordinates are clamped to +-this (int32 range with the shift)


def _clip_near(tri: np.ndarray, near: float) -> np.ndarray:
    """Sutherland-Hodgman clip of one triangle (3, 3) against z >= near; returns a polygon (k, 3), k in 0..4."""
    out = []
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        ina, inb = a[2] >= near, b[2] >= near
        if ina:
            out.append(a)
        if ina != inb:
            s = (near - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out).reshape(-1, 3)


def render_mask(
    vertices_cam: Float[np.ndarray, "V 3"],
    faces: Int[np.ndarray, "F 3"],
    intrinsics: CameraIntrinsics,
    near_m: float = 1e-3,
) -> Bool[np.ndarray, "H W"]:
    """Silhouette of a mesh in camera-frame coordinates: True where any triangle in front of the camera covers
    the pixel centre (OpenCV's fill also takes pixels the edges pass through, a sub-pixel dilation)."""
    v = np.asarray(vertices_cam, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"render_mask: need vertices (V,3) and faces (F,3), got {v.shape}, {f.shape}")
    H, W = intrinsics.height, intrinsics.width
    img = np.zeros((H, W), np.uint8)
    if len(f) == 0:
        return img.astype(bool)
    tris = v[f]  # (F, 3, 3)
    z = tris[..., 2]
    front = (z >= near_m).all(1)
    straddle = (z >= near_m).any(1) & ~front
    K = intrinsics.K
    scale = float(1 << _SHIFT)

    def to_px(p: np.ndarray) -> np.ndarray:
        uv = np.stack([K[0, 0] * p[..., 0] / p[..., 2] + K[0, 2], K[1, 1] * p[..., 1] / p[..., 2] + K[1, 2]], -1)
        return np.round(np.clip(uv, -_MAX_PX, _MAX_PX) * scale).astype(np.int32)

    px = to_px(tris[front])  # (F', 3, 2)
    # Cull triangles entirely outside the image.
    lo = px.min(1) / scale
    hi = px.max(1) / scale
    vis = (hi[:, 0] >= -1) & (hi[:, 1] >= -1) & (lo[:, 0] <= W) & (lo[:, 1] <= H)
    for tri in px[vis]:
        cv2.fillConvexPoly(img, tri, 1, lineType=cv2.LINE_8, shift=_SHIFT)
    for tri in tris[straddle]:
        poly = _clip_near(tri, near_m)
        if len(poly) >= 3:
            cv2.fillConvexPoly(img, to_px(poly), 1, lineType=cv2.LINE_8, shift=_SHIFT)
    return img.astype(bool)


def render_depth_posed(
    raycaster_obj: MeshRaycaster,
    T_cam_obj: Float[np.ndarray, "4 4"],
    intrinsics: CameraIntrinsics,
    mask: Bool[np.ndarray, "H W"] | None = None,
) -> tuple[Float[np.ndarray, "H W"], Bool[np.ndarray, "H W"]]:
    """Depth (z in the camera frame, m; 0 where no surface) of a mesh held by a raycaster in its own frame.

    Rays are cast only through ``mask`` pixels (default: the silhouette from ``render_mask``); returns
    (depth, hit mask). Reuse one raycaster across frames: the BVH is built once.
    """
    H, W = intrinsics.height, intrinsics.width
    if mask is None:
        mask = render_mask(transform_points(T_cam_obj, raycaster_obj.mesh.vertices), raycaster_obj.mesh.faces,
                           intrinsics)
    vv, uu = np.nonzero(mask)
    depth = np.zeros((H, W), np.float64)
    hitmask = np.zeros((H, W), bool)
    if len(uu) == 0:
        return depth, hitmask
    K = intrinsics.K
    d_cam = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones(len(uu))], -1)
    T_obj_cam = invert_T(np.asarray(T_cam_obj, dtype=np.float64))
    o_obj = T_obj_cam[:3, 3]
    d_obj = d_cam @ T_obj_cam[:3, :3].T
    hit, loc_obj, _, _ = raycaster_obj.first_hits(np.broadcast_to(o_obj, d_obj.shape), d_obj)
    loc_cam = transform_points(np.asarray(T_cam_obj, dtype=np.float64), loc_obj[hit])
    depth[vv[hit], uu[hit]] = loc_cam[:, 2]
    hitmask[vv[hit], uu[hit]] = True
    return depth, hitmask


def render_depth(
    vertices_cam: Float[np.ndarray, "V 3"],
    faces: Int[np.ndarray, "F 3"],
    intrinsics: CameraIntrinsics,
) -> tuple[Float[np.ndarray, "H W"], Bool[np.ndarray, "H W"]]:
    """Depth image (z, m; 0 where empty) and hit mask of a camera-frame mesh; builds a raycaster per call."""
    rc = MeshRaycaster(vertices_cam, faces)
    return render_depth_posed(rc, np.eye(4), intrinsics)
