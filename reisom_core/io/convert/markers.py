"""visualization_msgs Marker/MarkerArray TRIANGLE_LIST meshes (hand and object), so viewers such as Foxglove
show the reconstruction."""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np
from jaxtyping import Float, Int

from reisom_core.errors import InputError
from reisom_core.io.convert.stamps import header
from reisom_core.io.convert.geometry import T_to_pose
from reisom_core.io.messages import new_msg, point_msgs
from reisom_core.io.typestore import msg_class

TRIANGLE_LIST = 11
ADD = 0
DELETEALL = 3
HAND_COLOR = (0.95, 0.75, 0.6, 1.0)
OBJECT_COLOR = (0.3, 0.6, 0.9, 1.0)


def _color(rgba: Sequence[float]) -> Any:
    r, g, b, a = (float(v) for v in rgba)
    return new_msg("std_msgs/msg/ColorRGBA", r=r, g=g, b=b, a=a)


def mesh_marker(vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"], stamp_ns: int, frame_id: str,
                ns: str, marker_id: int = 0, color: Sequence[float] = HAND_COLOR,
                vertex_colors: Float[np.ndarray, "V 3"] | None = None,
                T_frame_mesh: Float[np.ndarray, "4 4"] | None = None) -> Any:
    """A TRIANGLE_LIST Marker of a mesh whose vertices are in the mesh's own frame, placed in ``frame_id`` by
    ``T_frame_mesh`` (the marker pose; identity when None). Unit scale.

    For a rigid mesh shown every frame, build the marker once and only update ``header`` and ``pose``
    (``T_to_pose``): building the corner list is the expensive part."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3:
        raise InputError(f"marker mesh needs vertices (V, 3) and faces (F, 3), got {vertices.shape}, {faces.shape}")
    points = point_msgs(vertices[faces.reshape(-1)])
    colors = []
    if vertex_colors is not None:
        rgba = msg_class("std_msgs/msg/ColorRGBA")
        vc = np.asarray(vertex_colors, dtype=np.float64)[faces.reshape(-1)]
        alpha = float(color[3])
        colors = [rgba(r, g, b, alpha) for r, g, b in vc.tolist()]
    pose = T_to_pose(np.eye(4) if T_frame_mesh is None else T_frame_mesh)
    return new_msg("visualization_msgs/msg/Marker", header=header(stamp_ns, frame_id), ns=str(ns), id=int(marker_id),
                   type=TRIANGLE_LIST, action=ADD, pose=pose,
                   scale=new_msg("geometry_msgs/msg/Vector3", x=1.0, y=1.0, z=1.0), color=_color(color),
                   frame_locked=False, points=points, colors=colors)


def delete_all_marker(stamp_ns: int, frame_id: str, ns: str = "") -> Any:
    return new_msg("visualization_msgs/msg/Marker", header=header(stamp_ns, frame_id), ns=ns, action=DELETEALL)


def marker_array(markers: Sequence[Any]) -> Any:
    return new_msg("visualization_msgs/msg/MarkerArray", markers=list(markers))


def hand_object_markers(stamp_ns: int, frame_id: str, hand_vertices: np.ndarray | None, hand_faces: np.ndarray | None,
                        object_vertices: np.ndarray | None = None, object_faces: np.ndarray | None = None,
                        object_colors: np.ndarray | None = None, T_frame_obj: np.ndarray | None = None) -> Any:
    """MarkerArray with the hand mesh (ns "hand", vertices in ``frame_id``) and the object mesh (ns "object",
    vertices in the object frame, placed by ``T_frame_obj``; identity when None)."""
    markers = []
    if hand_vertices is not None and hand_faces is not None:
        markers.append(mesh_marker(hand_vertices, hand_faces, stamp_ns, frame_id, "hand", 0, HAND_COLOR))
    if object_vertices is not None and object_faces is not None:
        markers.append(mesh_marker(object_vertices, object_faces, stamp_ns, frame_id, "object", 1, OBJECT_COLOR,
                                   object_colors, T_frame_obj))
    return marker_array(markers)


def marker_to_triangles(marker: Any) -> Float[np.ndarray, "F 3 3"]:
    """The triangles (F, 3 corners, xyz) of a TRIANGLE_LIST marker in its pose's local frame (pose not applied)."""
    if int(marker.type) != TRIANGLE_LIST:
        raise InputError(f"marker {marker.ns}/{marker.id} is type {marker.type}, not TRIANGLE_LIST")
    pts = np.array([[p.x, p.y, p.z] for p in marker.points], dtype=np.float64)
    if len(pts) % 3:
        raise InputError(f"marker {marker.ns}/{marker.id} has {len(pts)} points, not a multiple of 3")
    return pts.reshape(-1, 3, 3)
