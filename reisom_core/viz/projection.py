"""World points to pixels (T_world_cam, K) and a z-buffered point splatter for drawing clouds and joints."""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from reisom_core.geometry import camera, se3
from reisom_core.types import CameraIntrinsics


def project_world(points_world: Float[np.ndarray, "N 3"], T_world_cam: Float[np.ndarray, "4 4"],
                  intrinsics: CameraIntrinsics) -> tuple[Float[np.ndarray, "N 2"], Float[np.ndarray, "N"]]:
    """Pixels (u, v) (pixel centres at integers) and depth z of world points seen by a camera at T_world_cam."""
    p_cam = np.asarray(se3.transform_points(se3.invert_T(np.asarray(T_world_cam, dtype=np.float64)),
                                            np.asarray(points_world, dtype=np.float64)))
    uv, z = camera.project(p_cam, intrinsics)
    return np.asarray(uv), np.asarray(z)


def splat_points(image: np.ndarray, depth: np.ndarray, uv: np.ndarray, z: np.ndarray, colors: np.ndarray,
                 radius_px: int = 1) -> None:
    """Draw points as (2r+1)^2 squares into ``image`` (uint8 HxWx3) where they are nearer than ``depth`` (HxW,
    0 = empty, updated in place)."""
    H, W = depth.shape
    ok = (z > 0) & np.all(np.isfinite(uv), axis=1)
    u = np.round(uv[ok, 0]).astype(np.int64)
    v = np.round(uv[ok, 1]).astype(np.int64)
    zz, cc = z[ok], np.asarray(colors)[ok]
    order = np.argsort(-zz)  # far to near: nearer points overwrite
    u, v, zz, cc = u[order], v[order], zz[order], cc[order]
    for du in range(-radius_px, radius_px + 1):
        for dv in range(-radius_px, radius_px + 1):
            uu, vv = u + du, v + dv
            inside = (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H)
            uu, vv, zi, ci = uu[inside], vv[inside], zz[inside], cc[inside]
            cur = depth[vv, uu]
            front = (cur == 0) | (zi < cur)
            # Later (nearer) duplicates of a pixel win because assignment keeps the last write.
            depth[vv[front], uu[front]] = zi[front]
            image[vv[front], uu[front]] = ci[front]
