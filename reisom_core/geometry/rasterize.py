"""CPU rendering of a mesh seen by a pinhole camera: a silhouette mask (vectorized pixel-centre triangle
coverage) and a depth image (z of the first Embree ray hit per pixel), as the paper renders the object's mask
from mesh + pose.

Pixel convention: integer (u, v) = pixel centre (as in ``camera.project``). Triangles are clipped at the near
plane (z = ``near_m``) in 3D before projection, so meshes crossing the camera plane render correctly.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Bool, Float, Int

from ..errors import InputError
from ..types import CameraIntrinsics
from .raycast import MeshRaycaster
from .se3 import invert_T, transform_points

_MAX_PX = 1.0e7  # projected coordinates are clamped to +-this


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


def _fill_triangles(img: np.ndarray, tri_px: np.ndarray, small_area: int = 1024) -> None:
    """Set img[v, u] = True for every pixel centre (u, v) inside (or on the edge of) any 2D triangle (F, 3, 2).

    Vectorized edge-function test over each triangle's pixel bounding box; triangles with big boxes are done one
    by one (still vectorized over their pixels)."""
    H, W = img.shape
    if len(tri_px) == 0:
        return
    a, b, c = tri_px[:, 0], tri_px[:, 1], tri_px[:, 2]
    area2 = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    lo = np.ceil(tri_px.min(1)).astype(np.int64)
    hi = np.floor(tri_px.max(1)).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [W - 1, H - 1])
    wu = hi[:, 0] - lo[:, 0] + 1
    wv = hi[:, 1] - lo[:, 1] + 1
    ok = (wu > 0) & (wv > 0) & (np.abs(area2) > 1e-12)
    box = np.where(ok, wu * wv, 0)
    sgn = np.sign(area2)
    # Edge functions e_k(u, v) = A_k u + B_k v + C_k >= 0 inside (oriented by the triangle's winding).
    P = np.stack([a, b, c], 1)
    Q = np.stack([b, c, a], 1)
    A = (-(Q[..., 1] - P[..., 1]) * sgn[:, None]).astype(np.float32)
    B = ((Q[..., 0] - P[..., 0]) * sgn[:, None]).astype(np.float32)
    C = (((Q[..., 1] - P[..., 1]) * P[..., 0] - (Q[..., 0] - P[..., 0]) * P[..., 1]) * sgn[:, None])
    C = C.astype(np.float32)

    def test(idx: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        inside = A[idx, 0] * u + B[idx, 0] * v + C[idx, 0] >= 0
        for k in (1, 2):
            inside &= A[idx, k] * u + B[idx, k] * v + C[idx, k] >= 0
        return inside

    small = np.nonzero(ok & (box <= small_area))[0]
    if len(small):
        # Group triangles by box size: each group is a dense (n, wv, wu) block of pixel centres.
        key = wv[small] * (W + 1) + wu[small]
        order = np.argsort(key, kind="stable")
        small, key = small[order], key[order]
        cuts = np.flatnonzero(np.diff(key)) + 1
        for grp in np.split(small, cuts):
            gu, gv = int(wu[grp[0]]), int(wv[grp[0]])
            u = (lo[grp, 0][:, None, None] + np.arange(gu)[None, None, :]).astype(np.float32)
            v = (lo[grp, 1][:, None, None] + np.arange(gv)[None, :, None]).astype(np.float32)
            g = grp[:, None, None]
            inside = A[g, 0] * u + B[g, 0] * v + C[g, 0] >= 0
            for k in (1, 2):
                inside &= A[g, k] * u + B[g, k] * v + C[g, k] >= 0
            n_idx, jv, ju = np.nonzero(inside)
            img[lo[grp[n_idx], 1] + jv, lo[grp[n_idx], 0] + ju] = True
    for i in np.nonzero(ok & (box > small_area))[0]:
        vv, uu = np.mgrid[lo[i, 1]:hi[i, 1] + 1, lo[i, 0]:hi[i, 0] + 1]
        uu, vv = uu.reshape(-1), vv.reshape(-1)
        idx = np.full(len(uu), i)
        inside = test(idx, uu.astype(np.float32), vv.astype(np.float32))
        img[vv[inside], uu[inside]] = True


def render_mask(
    vertices_cam: Float[np.ndarray, "V 3"],
    faces: Int[np.ndarray, "F 3"],
    intrinsics: CameraIntrinsics,
    near_m: float = 1e-3,
    cull_back_faces: bool = False,
) -> Bool[np.ndarray, "H W"]:
    """Silhouette of a mesh in camera-frame coordinates: True where a triangle in front of the camera covers the
    pixel centre (edges inclusive). Vectorized numpy rasterization, 10-30 ms for a 16k-face mesh at 640x480.

    ``cull_back_faces``: skip triangles facing away from the camera; the silhouette is unchanged for a closed,
    outward-oriented mesh (every pixel ray enters through a front face) and it halves the work. Leave False for
    open meshes."""
    v = np.asarray(vertices_cam, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"render_mask: need vertices (V,3) and faces (F,3), got {v.shape}, {f.shape}")
    H, W = intrinsics.height, intrinsics.width
    img = np.zeros((H, W), bool)
    if len(f) == 0:
        return img
    tris = v[f]  # (F, 3, 3)
    z = tris[..., 2]
    front = (z >= near_m).all(1)
    straddle = (z >= near_m).any(1) & ~front
    if cull_back_faces:
        n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        facing = np.einsum("ij,ij->i", n, tris[:, 0]) < 0  # normal toward the camera at the origin
        front &= facing
        straddle &= facing
    K = intrinsics.K

    def to_px(p: np.ndarray) -> np.ndarray:
        uv = np.stack([K[0, 0] * p[..., 0] / p[..., 2] + K[0, 2], K[1, 1] * p[..., 1] / p[..., 2] + K[1, 2]], -1)
        return np.clip(uv, -_MAX_PX, _MAX_PX)

    px = [to_px(tris[front])]
    for tri in tris[straddle]:  # clipped at the near plane: a triangle or a quad (two triangles)
        poly = to_px(_clip_near(tri, near_m))
        for k in range(1, len(poly) - 1):
            px.append(poly[[0, k, k + 1]][None])
    _fill_triangles(img, np.concatenate(px))
    return img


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
