"""The static world around the object: a textured table, clutter boxes, and the camera (a fixed third-person
DexYCB-like view or a smoothly moving HOI4D-like head-mounted view) with its pinhole intrinsics.

World frame (the paper's): origin at the object's centroid in its initial resting pose, z up (the table normal);
the table top is the plane z = -rest_height of the object.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import trimesh
from jaxtyping import Float, Int

from reisom_core.geometry.camera import look_at
from reisom_core.types import CameraIntrinsics

PATTERN_NONE = 0
PATTERN_CHECKER = 1
PATTERN_BLOTCHES = 2
PATTERN_SKIN = 3  # wrapped diffuse, subsurface tint, sheen (the hand and forearm; see render.py's shader)


@dataclass(frozen=True)
class SceneMesh:
    """A static mesh of the scene, in the world frame, with a render id and an optional shader pattern."""

    name: str
    vertices: Float[np.ndarray, "V 3"]
    faces: Int[np.ndarray, "F 3"]
    colors: Float[np.ndarray, "V 3"]
    pattern: int = PATTERN_NONE


@dataclass(frozen=True)
class Scene:
    """Table + clutter in the world frame; ``table_z`` is the height of the table top."""

    table_z: float
    meshes: tuple[SceneMesh, ...]
    clutter_centers: Float[np.ndarray, "N 3"] = field(default_factory=lambda: np.zeros((0, 3)))


@dataclass(frozen=True)
class CameraSetup:
    """Camera model and trajectory: ``T_world_cam`` (T, 4, 4), OpenCV optical frame."""

    intrinsics: CameraIntrinsics
    T_world_cam: Float[np.ndarray, "T 4 4"]
    moving: bool


def default_intrinsics(width: int, height: int, hfov_deg: float) -> CameraIntrinsics:
    """Square-pixel pinhole camera with horizontal field of view ``hfov_deg``, principal point at the centre."""
    fx = (width / 2.0) / math.tan(math.radians(hfov_deg) / 2.0)
    return CameraIntrinsics(fx=fx, fy=fx, cx=(width - 1) / 2.0, cy=(height - 1) / 2.0, width=int(width),
                            height=int(height))




def _spherical(azimuth: float, elevation: float, distance: float) -> np.ndarray:
    return distance * np.array([math.cos(elevation) * math.cos(azimuth), math.cos(elevation) * math.sin(azimuth),
                                math.sin(elevation)])


def static_camera(rng: np.random.Generator, intrinsics: CameraIntrinsics, num_frames: int,
                  view_azimuth: float) -> CameraSetup:
    """A fixed third-person camera 0.55-0.85 m from the object, 30-55 deg above the table (DexYCB-like)."""
    azimuth = view_azimuth + rng.uniform(-0.35, 0.35)
    eye = _spherical(azimuth, rng.uniform(math.radians(30), math.radians(55)), rng.uniform(0.55, 0.85))
    target = np.array([0.0, 0.0, 0.04]) + rng.normal(0.0, 0.02, 3)
    T = look_at(eye, target)
    return CameraSetup(intrinsics, np.repeat(T[None], num_frames, axis=0), moving=False)


def moving_camera(rng: np.random.Generator, intrinsics: CameraIntrinsics, focus_world: Float[np.ndarray, "T 3"],
                  view_azimuth: float, fps: float) -> CameraSetup:
    """A head-mounted camera 0.4-0.6 m from the object, 45-70 deg above the table (HOI4D-like): the head follows
    the manipulated object with a lag and sways smoothly (a few cm, a few degrees)."""
    T_frames = len(focus_world)
    t = np.arange(T_frames) / fps
    azimuth = view_azimuth + rng.uniform(-0.3, 0.3)
    elevation = rng.uniform(math.radians(45), math.radians(70))
    distance = rng.uniform(0.4, 0.6)
    base_eye = _spherical(azimuth, elevation, distance)
    sway = np.zeros((T_frames, 3))
    look_jitter = np.zeros((T_frames, 3))
    for k in range(3):  # a few incommensurate low-frequency sinusoids per axis
        freq = rng.uniform(0.15, 0.6, size=3)
        phase = rng.uniform(0, 2 * math.pi, size=3)
        sway += rng.uniform(0.005, 0.02, size=3) * np.sin(2 * math.pi * freq * t[:, None] + phase)
        freq2 = rng.uniform(0.2, 0.8, size=3)
        look_jitter += rng.uniform(0.003, 0.012, size=3) * np.sin(2 * math.pi * freq2 * t[:, None] + phase[::-1])
    # The head follows the object: exponential smoothing of the focus point (lag ~0.5 s).
    follow = np.zeros_like(focus_world)
    follow[0] = focus_world[0]
    alpha = 1.0 - math.exp(-1.0 / (0.5 * fps))
    for i in range(1, T_frames):
        follow[i] = follow[i - 1] + alpha * (focus_world[i] - follow[i - 1])
    follow = 0.5 * follow + 0.5 * focus_world[:1]
    # Slow head translation drift toward/away and sideways.
    drift_dir = rng.normal(size=3)
    drift_dir[2] *= 0.3
    drift_dir /= np.linalg.norm(drift_dir)
    drift = (t / max(t[-1], 1e-6))[:, None] * drift_dir * rng.uniform(0.02, 0.06)
    T_world_cam = np.stack([look_at(base_eye + 0.6 * (follow[i] - follow[0]) + sway[i] + drift[i],
                                    follow[i] + np.array([0.0, 0.0, 0.03]) + look_jitter[i])
                            for i in range(T_frames)])
    return CameraSetup(intrinsics, T_world_cam, moving=True)


def build_scene(rng: np.random.Generator, table_z: float, keep_clear_xy: Float[np.ndarray, "N 2"],
                keep_clear_radius: float) -> Scene:
    """A 1.4 x 1.0 m textured table top at ``table_z``, 2-4 clutter boxes placed away from ``keep_clear_xy``, and
    a 5 x 5 x 3 m room (floor 0.75 m below the table top) so that every pixel sees a surface."""
    table = trimesh.creation.box(extents=(1.4, 1.0, 0.03))
    table.apply_translation((rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), table_z - 0.015))
    # a grey-blue laminate top, not a skin-coloured one (a hand detector must find the hand against it)
    hue = rng.uniform(0.05, 0.15)
    top = np.array(_hsv(hue + 0.5, 0.2, 0.6))
    meshes = [SceneMesh("table", np.asarray(table.vertices), np.asarray(table.faces, np.int64),
                        np.repeat(top[None], len(table.vertices), 0), PATTERN_CHECKER)]
    room = trimesh.creation.box(extents=(5.0, 5.0, 3.0))
    room.apply_translation((rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), table_z - 0.75 + 1.5))
    wall = np.array(_hsv(rng.uniform(0.0, 1.0), rng.uniform(0.05, 0.25), rng.uniform(0.55, 0.8)))
    meshes.append(SceneMesh("room", np.asarray(room.vertices), np.asarray(room.faces, np.int64),
                            np.repeat(wall[None], len(room.vertices), 0), PATTERN_BLOTCHES))
    centers = []
    n_clutter = int(rng.integers(2, 5))
    attempts = 0
    while len(centers) < n_clutter and attempts < 200:
        attempts += 1
        ext = np.array([rng.uniform(0.04, 0.12), rng.uniform(0.04, 0.12), rng.uniform(0.03, 0.15)])
        r = rng.uniform(0.22, 0.45)
        a = rng.uniform(0, 2 * math.pi)
        c = np.array([r * math.cos(a), r * math.sin(a)])
        clear = np.linalg.norm(keep_clear_xy - c[None], axis=1).min() if len(keep_clear_xy) else np.inf
        if clear < keep_clear_radius + 0.5 * np.linalg.norm(ext[:2]):
            continue
        if any(np.linalg.norm(c - p[:2]) < 0.14 for p in centers):
            continue
        box = trimesh.creation.box(extents=ext)
        rot = trimesh.transformations.rotation_matrix(rng.uniform(0, math.pi), (0, 0, 1))
        box.apply_transform(rot)
        box.apply_translation((c[0], c[1], table_z + ext[2] / 2))
        color = np.array(_hsv(rng.uniform(0, 1), rng.uniform(0.3, 0.8), rng.uniform(0.4, 0.9)))
        vcol = color[None] * (0.8 + 0.4 * rng.random((len(box.vertices), 1)))
        meshes.append(SceneMesh(f"clutter{len(centers)}", np.asarray(box.vertices), np.asarray(box.faces, np.int64),
                                np.clip(vcol, 0, 1)))
        centers.append(np.array([c[0], c[1], table_z + ext[2] / 2]))
    return Scene(table_z=table_z, meshes=tuple(meshes), clutter_centers=np.array(centers).reshape(-1, 3))


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    import colorsys

    return colorsys.hsv_to_rgb(h, s, v)
