"""reisom_msgs/ObjectModel <-> an object mesh (vertices (V, 3) m in the object frame, faces (F, 3), colours)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from jaxtyping import Float, Int

from reisom_core.errors import InputError
from reisom_core.io.convert._buffers import as_array
from reisom_core.io.convert.stamps import header
from reisom_core.io.messages import new_msg, point_msgs
from reisom_core.io.typestore import msg_class
from reisom_core.topics import FRAME_OBJECT
from reisom_core.types import ObjectObservations


@dataclass
class ObjectMesh:
    """The object model as an ObjectModel message carries it."""

    vertices_obj: Float[np.ndarray, "V 3"]
    faces: Int[np.ndarray, "F 3"]
    vertex_colors: Float[np.ndarray, "V 3"] | None = None  # 0..1 RGB
    object_id: str = "object"
    source: str = "unknown"
    scale: float = 1.0
    mesh_uri: str = ""


def object_model_to_msg(mesh: ObjectMesh, stamp_ns: int = 0, frame_id: str = FRAME_OBJECT) -> Any:
    """reisom_msgs/ObjectModel (shape_msgs/Mesh + per-vertex colours) of an ObjectMesh."""
    vertices = np.asarray(mesh.vertices_obj, dtype=np.float64)
    faces = np.asarray(mesh.faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"object mesh needs vertices (V, 3) and faces (F, 3), got {vertices.shape}, {faces.shape}")
    if faces.size and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise InputError(f"object mesh faces index outside 0..{len(vertices) - 1}")
    triangle = msg_class("shape_msgs/msg/MeshTriangle")
    shape = new_msg("shape_msgs/msg/Mesh", triangles=[triangle(f) for f in faces.astype(np.uint32)],
                    vertices=point_msgs(vertices))
    colors = np.zeros(0, dtype=np.float32)
    if mesh.vertex_colors is not None:
        colors = np.asarray(mesh.vertex_colors, dtype=np.float32)
        if colors.shape != vertices.shape:
            raise InputError(f"vertex_colors {colors.shape} must match vertices {vertices.shape}")
        colors = colors.reshape(-1)
    return new_msg("reisom_msgs/msg/ObjectModel", header=header(stamp_ns, frame_id), object_id=str(mesh.object_id),
                   mesh=shape, vertex_colors=colors, mesh_uri=str(mesh.mesh_uri), scale=float(mesh.scale),
                   source=str(mesh.source))


def object_mesh_from_observations(obj: ObjectObservations, scale: float = 1.0, mesh_uri: str = "") -> ObjectMesh:
    return ObjectMesh(obj.vertices_obj, obj.faces, obj.vertex_colors, obj.object_id, obj.source, scale, mesh_uri)


def msg_to_object_model(msg: Any, topic: str = "") -> ObjectMesh:
    """ObjectMesh of an ObjectModel; InputError for an empty mesh, bad face indices or colour sizes."""
    where = f" on {topic}" if topic else ""
    vertices = np.array([[p.x, p.y, p.z] for p in msg.mesh.vertices], dtype=np.float64).reshape(-1, 3)
    faces = np.array([as_array(t.vertex_indices, np.int64) for t in msg.mesh.triangles],
                     dtype=np.int64).reshape(-1, 3)
    if len(vertices) == 0 or len(faces) == 0:
        raise InputError(f"ObjectModel{where} has an empty mesh (mesh_uri {msg.mesh_uri!r}); reisom needs the mesh")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise InputError(f"ObjectModel{where}: face indices outside 0..{len(vertices) - 1}")
    colors = as_array(msg.vertex_colors, np.float32)
    if colors.size not in (0, vertices.size):
        raise InputError(f"ObjectModel{where}: {colors.size} colour values for {len(vertices)} vertices")
    return ObjectMesh(vertices, faces, colors.reshape(-1, 3) if colors.size else None, str(msg.object_id),
                      str(msg.source), float(msg.scale), str(msg.mesh_uri))
