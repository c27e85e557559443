"""Free-view figures (the paper's qualitative style): scene cloud, object and hand at a few time instants in one
image, seen from a virtual camera away from the input view."""

from __future__ import annotations

import numpy as np

from reisom_core.io.export_source import ExportSource
from reisom_core.types import CameraIntrinsics
from reisom_core.geometry.camera import look_at
from reisom_core.viz.mesh_render import MeshLayer, SceneRenderer
from reisom_core.viz.overlay import layers_at
from reisom_core.viz.projection import project_world, splat_points

EARLY_COLOR, LATE_COLOR = np.array([0.25, 0.45, 0.95]), np.array([0.95, 0.35, 0.25])



def pick_instants(src: ExportSource, count: int = 4) -> list[int]:
    """Evenly spread frames that include the grasp frame when there is one."""
    T = src.num_frames
    picks = set(np.linspace(0, T - 1, min(count, T)).round().astype(int).tolist())
    g = src.result.grasp_frame
    if g is not None and 0 <= g < T:
        picks.discard(min(picks, key=lambda p: abs(p - g)))
        picks.add(int(g))
    return sorted(picks)


def _focus(src: ExportSource, instants: list[int]) -> tuple[np.ndarray, float]:
    pts = [np.asarray(src.result.T_world_obj)[instants, :3, 3], src.joints_mano21_world[instants].reshape(-1, 3)]
    pts = np.concatenate(pts)
    centre = 0.5 * (pts.min(0) + pts.max(0))
    return centre, float(max(np.linalg.norm(pts - centre, axis=1).max(), 0.1))


def free_view_camera(src: ExportSource, instants: list[int], azimuth_deg: float = 60.0,
                     elevation_deg: float = 30.0, size: tuple[int, int] = (960, 720)):
    """(T_world_cam, intrinsics) of the virtual camera: the input camera's direction turned ``azimuth_deg`` about
    world z and raised to ``elevation_deg``, framing the hand and object of the instants."""
    centre, radius = _focus(src, instants)
    cam0 = np.asarray(src.result.T_world_cam[instants[0]])[:3, 3]
    d = cam0 - centre
    d[2] = 0.0
    if np.linalg.norm(d) < 1e-6:
        d = np.array([1.0, 0.0, 0.0])
    a = np.deg2rad(azimuth_deg)
    d = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]) @ (d / np.linalg.norm(d))
    e = np.deg2rad(elevation_deg)
    W, H = size
    f = 1.1 * W
    dist = 1.6 * radius * f / (0.5 * min(W, H))  # the focus sphere fills ~60 % of the shorter side
    eye = centre + dist * np.array([d[0] * np.cos(e), d[1] * np.cos(e), np.sin(e)])
    return look_at(eye, centre), CameraIntrinsics(f, f, W / 2 - 0.5, H / 2 - 0.5, W, H)


def render_free_view(src: ExportSource, instants: list[int] | None = None, azimuth_deg: float = 60.0,
                     elevation_deg: float = 30.0, size: tuple[int, int] = (960, 720),
                     max_points: int = 150_000) -> np.ndarray:
    """One RGB image (uint8) of scene cloud + object + hand at ``instants`` (colour: blue early -> red late)."""
    import cv2

    instants = instants if instants is not None else pick_instants(src)
    T_world_cam, intr = free_view_camera(src, instants, azimuth_deg, elevation_deg, size)
    layers: list[MeshLayer] = []
    n = max(len(instants) - 1, 1)
    for k, t in enumerate(instants):
        c = EARLY_COLOR + (LATE_COLOR - EARLY_COLOR) * (k / n)
        layers += layers_at(src, t, hand_color=c, object_color=0.5 + 0.5 * c, suffix=f"_{k}")
    with SceneRenderer(intr) as renderer:
        out = renderer.render(T_world_cam, layers)
    img = np.full((intr.height, intr.width, 3), 255, np.uint8)
    mask = out.ids > 0
    img[mask] = out.rgb[mask]
    depth = np.where(mask, out.depth_m, 0.0).astype(np.float64)
    if src.scene_points_world is not None and len(src.scene_points_world):
        pts = np.asarray(src.scene_points_world, dtype=np.float64)
        cols = np.full((len(pts), 3), 150, np.uint8) if src.scene_colors is None else \
            (np.clip(np.asarray(src.scene_colors), 0, 1) * 255).astype(np.uint8)
        if len(pts) > max_points:
            sel = np.random.default_rng(0).choice(len(pts), max_points, replace=False)
            pts, cols = pts[sel], cols[sel]
        uv, z = project_world(pts, T_world_cam, intr)
        splat_points(img, depth, uv, z, cols, radius_px=1)
    # Label each instant at its wrist.
    wrists = src.joints_mano21_world[instants, 0]
    uv, z = project_world(wrists, T_world_cam, intr)
    for k, (t, (u, v), zz) in enumerate(zip(instants, uv, z)):
        if zz <= 0:
            continue
        c = EARLY_COLOR + (LATE_COLOR - EARLY_COLOR) * (k / n)
        text = f"t={src.result.stamps_s[t] - src.result.stamps_s[0]:.1f}s" + \
            (" (grasp)" if src.result.grasp_frame == t else "")
        org = (int(u) + 6, int(v) - 6)
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 3, cv2.LINE_AA)
        cv2.putText(img, text, org, cv2.FONT_HERSHEY_SIMPLEX, 0.55, tuple(int(x) for x in c * 200), 1, cv2.LINE_AA)
    return img
