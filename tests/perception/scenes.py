"""Tiny exact RGB-D scenes for the perception tests: a textured floor, a textured back wall and a textured box,
ray-cast analytically from known camera poses (no renderer needed), with exact depth and object masks."""

from __future__ import annotations

import numpy as np

from reisom_core.geometry.camera import look_at  # noqa: F401  (the scenes use it)
from reisom_core.types import CameraIntrinsics


def _texture(x: np.ndarray, y: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    out = np.zeros(x.shape + (3,))
    for c in range(3):
        acc = np.zeros(x.shape)
        for _ in range(6):
            f = rng.uniform(8, 60, 2)
            ph = rng.uniform(0, 2 * np.pi)
            acc += np.sin(f[0] * x + f[1] * y + ph)
        out[..., c] = acc
    checker = ((np.floor(x * 20) + np.floor(y * 20)) % 2)[..., None]
    out = 0.5 + 0.08 * out + 0.25 * (checker - 0.5)
    return np.clip(out, 0, 1)



def box_mesh(half):
    import trimesh
    return trimesh.creation.box(extents=2 * np.asarray(half))


def render(T_world_cam: np.ndarray, intr: CameraIntrinsics, T_world_obj: np.ndarray | None = None,
           box_half=(0.04, 0.03, 0.05), wall_y: float = 0.6):
    """(rgb uint8, depth float32 m, object mask bool) of floor z=0, wall y=wall_y and a box (frame obj)."""
    H, W = intr.height, intr.width
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    d_cam = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)
    R, o = T_world_cam[:3, :3], T_world_cam[:3, 3]
    d = d_cam @ R.T  # world directions, z_cam = 1 per unit ray parameter
    t_best = np.full((H, W), np.inf)
    rgb = np.zeros((H, W, 3))
    obj = np.zeros((H, W), bool)
    # floor z = 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[2] / d[..., 2]
    hit = (t > 0) & (t < t_best)
    p = o + t[..., None] * d
    tex = _texture(p[..., 0], p[..., 1], 1)
    rgb[hit], t_best[hit] = tex[hit], t[hit]
    # wall y = wall_y
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wall_y - o[1]) / d[..., 1]
    hit = (t > 0) & (t < t_best)
    p = o + t[..., None] * d
    tex = _texture(p[..., 0], p[..., 2], 2)
    rgb[hit], t_best[hit] = tex[hit], t[hit]
    if T_world_obj is not None:  # slab test in the object frame
        Ti = np.linalg.inv(T_world_obj)
        oo = Ti[:3, :3] @ o + Ti[:3, 3]
        dd = d @ Ti[:3, :3].T
        half = np.asarray(box_half)
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half - oo) / dd
            t2 = (half - oo) / dd
        tmin = np.nanmax(np.minimum(t1, t2), -1)
        tmax = np.nanmin(np.maximum(t1, t2), -1)
        hit = (tmax >= tmin) & (tmin > 0) & (tmin < t_best)
        p = oo + tmin[..., None] * dd
        tex = _texture(p[..., 0] + p[..., 2], p[..., 1] - p[..., 2], 3)
        tex = 0.3 + 0.7 * tex * np.array([1.0, 0.5, 0.3])
        rgb[hit], t_best[hit] = tex[hit], tmin[hit]
        obj = hit
    depth = np.where(np.isfinite(t_best), t_best, 0.0).astype(np.float32)  # t is z_cam (ray has z_cam = 1)
    return (np.clip(rgb, 0, 1) * 255).astype(np.uint8), depth, obj


def default_intrinsics(W=160, H=120) -> CameraIntrinsics:
    f = 0.9 * W
    return CameraIntrinsics(f, f, (W - 1) / 2, (H - 1) / 2, W, H)
