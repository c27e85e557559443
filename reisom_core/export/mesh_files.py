"""Mesh files for exports (.ply binary or .obj, metres, the mesh's own frame), written atomically with trimesh."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from reisom_core.errors import InputError
from reisom_core.io.atomic import atomic_write_bytes


def write_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray | None = None) -> Path:
    """Write a triangle mesh; the format follows the suffix (.ply or .obj). Colours are 0..1 RGB per vertex."""
    import trimesh

    path = Path(path)
    fmt = path.suffix.lstrip(".").lower()
    if fmt not in ("ply", "obj"):
        raise InputError(f"mesh files are .ply or .obj, got {path}")
    vertices, faces = np.asarray(vertices, dtype=np.float64), np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"mesh for {path} needs vertices (V, 3) and faces (F, 3), got {vertices.shape}, {faces.shape}")
    kwargs = {}
    if colors is not None:
        rgb = (np.clip(np.asarray(colors, dtype=np.float64), 0, 1) * 255).round().astype(np.uint8)
        kwargs["vertex_colors"] = np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], 1)
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, **kwargs)
    data = mesh.export(file_type=fmt)
    return atomic_write_bytes(path, data if isinstance(data, bytes) else data.encode("utf-8"))


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (V, 3), faces (F, 3)) of a mesh file, vertex order kept."""
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise InputError(f"mesh file not found: {path}")
    mesh = trimesh.load(path, force="mesh", process=False)
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
