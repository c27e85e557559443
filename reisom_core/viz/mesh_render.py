"""Offscreen rendering of the reconstructed hand and object (and the scene cloud) from any camera, built on the
synthetic-data renderer (moderngl on EGL): colour, metric depth and per-mesh ids for blending."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from reisom_core.types import CameraIntrinsics
from reisom_core.synth.render import Renderer

HAND_COLOR = np.array([0.95, 0.62, 0.45])  # skin
OBJECT_COLOR = np.array([0.30, 0.65, 0.95])
HAND_ID, OBJECT_ID = 1, 2


@dataclass
class MeshLayer:
    """One mesh to draw: vertices already in the world frame (or its local frame with pose T_world_local)."""

    name: str
    vertices: np.ndarray  # (V, 3)
    faces: np.ndarray  # (F, 3)
    color: np.ndarray  # (3,) or (V, 3), 0..1
    mesh_id: int
    T_world_local: np.ndarray | None = None


class SceneRenderer:
    """Renders a list of MeshLayers from a camera; meshes are re-uploaded only when their topology changes."""

    def __init__(self, intrinsics: CameraIntrinsics, near_m: float = 0.01, far_m: float = 50.0):
        self.intrinsics = intrinsics
        self._r = Renderer(intrinsics, near_m=near_m, far_m=far_m, ambient=0.4)
        self._uploaded: dict[str, tuple[int, int]] = {}

    def render(self, T_world_cam: np.ndarray, layers: list[MeshLayer]):
        """RenderOutput (rgb, depth_m, ids) of the layers seen from T_world_cam."""
        poses = {}
        for layer in layers:
            key = (len(layer.vertices), len(layer.faces))
            colors = np.broadcast_to(np.asarray(layer.color, dtype=np.float64), (len(layer.vertices), 3))
            if self._uploaded.get(layer.name) != key:
                self._r.set_mesh(layer.name, layer.vertices, layer.faces, colors, layer.mesh_id)
                self._uploaded[layer.name] = key
            else:
                self._r.update_vertices(layer.name, layer.vertices)
            if layer.T_world_local is not None:
                poses[layer.name] = layer.T_world_local
        return self._r.render(T_world_cam, poses, only=[layer.name for layer in layers])

    def close(self) -> None:
        self._r.close()

    def __enter__(self) -> "SceneRenderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
