"""Object model from a user-supplied mesh file (obj/ply/stl/glb): units checked, repaired to watertight, centred.

A mesh larger than ``max_extent_m`` across is taken to be in millimetres and scaled by 1e-3 (with a warning);
a mesh that is not watertight is repaired with pymeshfix. The model frame is the source frame moved to the mesh's
bounding-box centre (``ObjectModel.T_source_obj`` records that move).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..errors import ConfigError, InputError
from .config import MeshFileConfig
from ..types import CameraEstimate, Frame, MaskEstimate, ObjectModel

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".ply", ".stl", ".glb", ".gltf", ".off")


def make_watertight(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool]:
    """(vertices, faces, repaired): the mesh unchanged when watertight, else repaired by pymeshfix."""
    import trimesh

    mesh = trimesh.Trimesh(vertices, faces, process=True)
    if mesh.is_watertight and mesh.is_winding_consistent:
        return np.asarray(mesh.vertices), np.asarray(mesh.faces), False
    import pymeshfix

    fixer = pymeshfix.MeshFix(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32))
    fixer.repair()
    v, f = np.asarray(fixer.points, dtype=np.float64), np.asarray(fixer.faces, dtype=np.int64)
    fixed = trimesh.Trimesh(v, f, process=True)
    if len(fixed.faces) == 0:
        raise InputError("object mesh: pymeshfix could not repair the mesh into a watertight one")
    if fixed.volume < 0:
        fixed.invert()
    return np.asarray(fixed.vertices), np.asarray(fixed.faces), True


def load_object_mesh(path: str | Path, max_extent_m: float = 2.0, centre: bool = True,
                     object_id: str = "object") -> ObjectModel:
    """Load, unit-check, repair and centre a mesh file -> ObjectModel (metres, watertight)."""
    import trimesh

    p = Path(path)
    if not p.is_file():
        raise InputError(f"object mesh file not found: {p}")
    if p.suffix.lower() not in MESH_SUFFIXES:
        raise InputError(f"object mesh {p}: unsupported format {p.suffix!r}; use one of {list(MESH_SUFFIXES)}")
    try:
        mesh = trimesh.load(str(p), force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for broken files
        raise InputError(f"object mesh {p}: cannot be read ({exc})") from exc
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise InputError(f"object mesh {p}: no triangles found")
    warnings: list[str] = []
    v = np.asarray(mesh.vertices, dtype=np.float64)
    extent = float(np.linalg.norm(v.max(0) - v.min(0)))
    scale = 1.0
    if extent > max_extent_m:
        scale = 1e-3
        msg = (f"object mesh {p}: {extent:.1f} units across (> {max_extent_m} m); taken to be millimetres and "
               "scaled by 0.001")
        log.warning(msg)
        warnings.append(msg)
    colors = None
    try:
        vc = mesh.visual.to_color().vertex_colors if mesh.visual is not None else None
        if vc is not None and len(vc) == len(v):
            colors = np.asarray(vc[:, :3], dtype=np.float64) / 255.0
    except Exception:  # texture-only visuals: no per-vertex colours
        colors = None
    v = v * scale
    v, f, repaired = make_watertight(v, np.asarray(mesh.faces))
    if repaired:
        warnings.append(f"object mesh {p}: not watertight; repaired with pymeshfix")
        colors = None
    T_source_obj = np.eye(4)
    if centre:
        c = 0.5 * (v.max(0) + v.min(0))
        v = v - c
        T_source_obj[:3, 3] = c
    return ObjectModel(v, f.astype(np.int64), source=f"mesh_file:{p}", object_id=object_id, vertex_colors=colors,
                       watertight=True, scale_applied=scale, T_source_obj=T_source_obj, warnings=warnings)


class MeshFileModeler:
    """ObjectModeler that serves a mesh file (ready before the first frame)."""

    def __init__(self, config: MeshFileConfig) -> None:
        if not config.path:
            raise ConfigError("object_model.mesh.path: no mesh file given (set it, or use tsdf_fusion)")
        self.config = config
        self.name = "mesh_file"
        self._model = load_object_mesh(config.path, config.max_extent_m, config.centre)

    @property
    def ready(self) -> bool:
        return True

    def update(self, frame: Frame, mask: MaskEstimate, camera: CameraEstimate) -> ObjectModel | None:
        return self._model

    def model(self) -> ObjectModel:
        return self._model
