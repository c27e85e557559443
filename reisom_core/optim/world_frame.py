"""The output ``world`` frame (supplementary): object-centred, z up along the support-plane normal.

Origin: the object's position (its mesh-frame origin) at frame 0, i.e. its resting pose before the grasp.
z: the normal of the dominant plane of the scene cloud (RANSAC, ``geometry.plane``), turned to agree with the
camera's up direction (image -y of the first frame, "against gravity as seen by the camera"); when there is no
cloud, or the plane is tilted more than ``max_tilt_deg`` from that up direction (a wall, not the table), the
camera's up direction itself is z and a warning says so. Without a scene cloud (RGB-only input on the CPU: the
scene is the plane) the plane is the one the object rests on at frame 0 (``geometry.resting_plane``). x: the first camera's viewing direction projected onto
the plane (the world looks "away from the viewer"), y = z cross x.
"""

from __future__ import annotations

import math

import numpy as np
from jaxtyping import Float

from reisom_core.geometry import se3

from .config import WorldFrameConfig


def camera_up_in_scene(T_scene_cam: Float[np.ndarray, "4 4"]) -> Float[np.ndarray, "3"]:
    """The camera's up direction (optical frame -y) expressed in the scene frame."""
    return np.asarray(T_scene_cam, dtype=np.float64)[:3, :3] @ np.array([0.0, -1.0, 0.0])


def world_from_scene(
    T_scene_cam0: Float[np.ndarray, "4 4"],
    object_origin_scene: Float[np.ndarray, "3"],
    scene_points: Float[np.ndarray, "N 3"] | None,
    config: WorldFrameConfig | None = None,
) -> tuple[Float[np.ndarray, "4 4"], list[str]]:
    """``T_world_scene`` and warnings, from the first camera pose, the object position and the scene cloud."""
    config = config or WorldFrameConfig()
    warnings: list[str] = []
    up = camera_up_in_scene(T_scene_cam0)
    z = up
    if config.use_scene_plane and scene_points is not None and len(scene_points) >= 3:
        from reisom_core.geometry.plane import fit_plane_ransac

        pts = np.asarray(scene_points, dtype=np.float64)
        pts = pts[np.isfinite(pts).all(1)]
        normal, _ = fit_plane_ransac(pts, threshold_m=config.ransac_threshold_m, up_hint=up)
        normal = np.asarray(normal, dtype=np.float64)
        normal /= np.linalg.norm(normal)
        if normal @ up < 0:
            normal = -normal
        tilt = math.degrees(math.acos(float(np.clip(normal @ up, -1.0, 1.0))))
        if tilt <= config.max_tilt_deg:
            z = normal
        else:
            warnings.append(f"world frame: the scene's dominant plane is {tilt:.0f} deg from the camera's up "
                            f"direction (> {config.max_tilt_deg:.0f}): z = camera up instead")
    elif config.use_scene_plane:
        warnings.append("world frame: no scene cloud, z up = the first camera's up direction (image -y)")
    z = z / np.linalg.norm(z)
    fwd = np.asarray(T_scene_cam0, dtype=np.float64)[:3, :3] @ np.array([0.0, 0.0, 1.0])
    x = fwd - (fwd @ z) * z
    if np.linalg.norm(x) < 1e-6:  # camera looking straight down: use its x axis
        cx = np.asarray(T_scene_cam0, dtype=np.float64)[:3, 0]
        x = cx - (cx @ z) * z
    x = x / np.linalg.norm(x)
    y = np.cross(z, x)
    T_scene_world = np.eye(4)
    T_scene_world[:3, :3] = np.stack([x, y, z], 1)
    T_scene_world[:3, 3] = np.asarray(object_origin_scene, dtype=np.float64)
    return se3.invert_T(T_scene_world), warnings


def support_points(sequence, T_scene_obj0: Float[np.ndarray, "4 4"], config: WorldFrameConfig | None = None
                   ) -> tuple[Float[np.ndarray, "N 3"] | None, list[str]]:
    """The points the support plane is fitted to: the scene cloud, or, without one (``use_resting_plane``), a
    disc of the plane the object rests on in its frame-0 pose (the face of its hull nearest to the camera's
    down direction); and a warning saying which."""
    config = config or WorldFrameConfig()
    pts = sequence.scene_points
    if pts is not None and len(pts) >= 3 or not (config.use_scene_plane and config.use_resting_plane):
        return pts, []
    from reisom_core.geometry.resting_plane import plane_points, resting_support_plane

    verts = np.asarray(sequence.obj.vertices_obj, dtype=np.float64)
    up = camera_up_in_scene(np.asarray(sequence.T_scene_cam, dtype=np.float64)[0])
    normal, offset = resting_support_plane(verts, T_scene_obj0, up)
    radius = max(0.1, 2.0 * float(np.linalg.norm(np.ptp(verts, axis=0))))
    tilt = math.degrees(math.acos(float(np.clip(normal @ up / np.linalg.norm(up), -1.0, 1.0))))
    return plane_points(normal, offset, np.asarray(T_scene_obj0)[:3, 3], radius), [
        f"world frame: no scene cloud; the support plane is the face the object rests on at frame 0 "
        f"({tilt:.0f} deg from the camera's up direction)"]
