"""The support plane from an object's resting pose: the face of its convex hull it stands on.

Without sensor depth there is no scene cloud to fit the table to (the CPU RGB-only default), but an object at rest
before the grasp stands on the table with one face of its convex hull: the hull facet whose outward normal points
most nearly down (against ``up``, e.g. the camera's up direction) among the facets large enough to stand on. The
plane is that facet's, its normal pointing up. ``plane_points`` samples a disc of it around the object, which
stands in for the scene cloud wherever a plane is fitted to one (the world frame).
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from ..errors import InputError


def resting_support_plane(vertices_obj: Float[np.ndarray, "V 3"], T_scene_obj: Float[np.ndarray, "4 4"],
                          up: Float[np.ndarray, "3"], cone_deg: float = 35.0
                          ) -> tuple[Float[np.ndarray, "3"], float]:
    """(unit normal n, offset d) with n . p + d = 0 for p on the plane, n towards ``up``'s side (scene frame).

    The hull faces of the posed object whose outward normals lie within ``cone_deg`` of -``up`` are the face it
    stands on (a flat base, or the strips of a lying cylinder): their area-weighted mean normal, the plane
    touching the hull from below along it. With no face in the cone, the hull face nearest to -``up``."""
    import trimesh

    v = np.asarray(vertices_obj, np.float64)
    if len(v) < 4:
        raise InputError(f"resting plane: the object has {len(v)} vertices (at least 4 needed)")
    T = np.asarray(T_scene_obj, np.float64)
    p = v @ T[:3, :3].T + T[:3, 3]
    try:
        hull = trimesh.convex.convex_hull(p)
    except Exception as exc:  # qhull: a flat or degenerate object
        raise InputError(f"resting plane: the object's convex hull cannot be built ({exc})") from exc
    up = np.asarray(up, np.float64) / max(np.linalg.norm(up), 1e-12)
    down = hull.face_normals @ -up
    sel = down > np.cos(np.radians(cone_deg))
    if not sel.any():
        sel = down >= down.max()
    n_out = (hull.face_normals[sel] * hull.area_faces[sel][:, None]).sum(0)
    n_out /= max(np.linalg.norm(n_out), 1e-12)
    normal = -n_out
    support = float((p @ n_out).max())  # the hull's extreme point along the outward normal touches the plane
    return normal, support


def plane_points(normal: Float[np.ndarray, "3"], offset: float, centre: Float[np.ndarray, "3"], radius_m: float,
                 spacing_m: float = 0.01) -> Float[np.ndarray, "N 3"]:
    """A grid of points on the plane n . p + d = 0 within ``radius_m`` of ``centre``'s foot on it."""
    n = np.asarray(normal, np.float64) / np.linalg.norm(normal)
    c = np.asarray(centre, np.float64)
    foot = c - (n @ c + offset) * n
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    k = int(np.ceil(radius_m / spacing_m))
    ij = np.stack(np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1)), -1).reshape(-1, 2) * spacing_m
    ij = ij[np.linalg.norm(ij, axis=1) <= radius_m]
    return foot + ij[:, :1] * a + ij[:, 1:] * b
