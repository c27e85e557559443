"""Physical plausibility (paper sec. 4.2): hand-object intersection volume (cm^3, exact boolean with manifold3d,
voxel count as a cross-check / fallback) and penetration depth (mm, exact signed distance)."""

from __future__ import annotations

import logging

import numpy as np
from jaxtyping import Float, Int

from ..errors import InputError
from ..geometry.sdf import MeshDistance, SdfGrid

M3_TO_CM3 = 1.0e6
_log = logging.getLogger(__name__)


def _mesh_arrays(vertices, faces, what: str) -> tuple[np.ndarray, np.ndarray]:
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"{what}: need vertices (V,3) and faces (F,3), got {v.shape} and {f.shape}")
    if len(f) and (f.min() < 0 or f.max() >= len(v)):
        raise InputError(f"{what}: face indices out of range [0, {len(v)})")
    if not np.isfinite(v).all():
        raise InputError(f"{what}: non-finite vertex coordinates")
    return v, f


def to_manifold(vertices: Float[np.ndarray, "V 3"], faces: Int[np.ndarray, "F 3"], what: str = "mesh"):
    """A manifold3d.Manifold of a closed, oriented triangle mesh; InputError (naming ``what``) when it is not
    an oriented 2-manifold (open boundary, non-manifold edges, flipped faces)."""
    import manifold3d as m3d

    v, f = _mesh_arrays(vertices, faces, what)
    if len(f) == 0:
        return m3d.Manifold()
    fix = "close/repair it (e.g. the hand model's closed_mesh, pymeshfix) or use the voxel volume"
    # manifold3d >= 4 raises ManifoldError on an invalid mesh; 3.x returned a Manifold whose status() says so.
    try:
        man = m3d.Manifold(m3d.Mesh64(np.ascontiguousarray(v), np.ascontiguousarray(f.astype(np.uint64))))
    except getattr(m3d, "ManifoldError", ()) as exc:
        raise InputError(f"{what}: not a closed oriented 2-manifold ({exc}); {fix}") from exc
    status = man.status()
    if status != m3d.Error.NoError:
        raise InputError(f"{what}: not a closed oriented 2-manifold ({status.name}); {fix}")
    if man.volume() < 0:
        raise InputError(f"{what}: negative volume (inward-facing triangles)")
    return man


def intersection_volume_cm3(
    hand_vertices_closed: Float[np.ndarray, "V 3"],
    hand_faces_closed: Int[np.ndarray, "F 3"],
    obj_vertices: Float[np.ndarray, "W 3"],
    obj_faces: Int[np.ndarray, "G 3"],
    on_invalid: str = "raise",
    voxel_pitch_m: float = 1e-3,
    _obj_manifold=None,
) -> float:
    """Volume (cm^3) of the boolean intersection of the closed hand mesh and the object mesh (same frame).

    Exact (manifold3d). Empty meshes give 0. A mesh that is not a closed oriented manifold raises InputError
    (``on_invalid="raise"``) or falls back to ``intersection_volume_voxel_cm3`` (``on_invalid="voxel"``, counted
    with ray-parity inside tests, which tolerates small defects).
    """
    if on_invalid not in ("raise", "voxel"):
        raise InputError(f"intersection_volume_cm3: on_invalid must be 'raise' or 'voxel', got {on_invalid!r}")
    hv, hf = _mesh_arrays(hand_vertices_closed, hand_faces_closed, "hand mesh")
    ov, of = _mesh_arrays(obj_vertices, obj_faces, "object mesh")
    if len(hf) == 0 or len(of) == 0:
        return 0.0
    if not _boxes_overlap(hv, ov):
        return 0.0
    try:
        obj = _obj_manifold if _obj_manifold is not None else to_manifold(ov, of, "object mesh")
        hand = to_manifold(hv, hf, "hand mesh")
    except InputError as e:
        if on_invalid == "raise":
            raise
        _log.warning("intersection volume by %.1f mm voxels instead of exact: %s", voxel_pitch_m * 1e3, e)
        return intersection_volume_voxel_cm3(hv, hf, ov, of, voxel_pitch_m)
    return float(max((hand ^ obj).volume(), 0.0) * M3_TO_CM3)


def _boxes_overlap(a: np.ndarray, b: np.ndarray, margin: float = 0.0) -> bool:
    return bool(np.all(a.min(0) <= b.max(0) + margin) and np.all(b.min(0) <= a.max(0) + margin))


def intersection_volume_voxel_cm3(
    hand_vertices_closed: Float[np.ndarray, "V 3"],
    hand_faces_closed: Int[np.ndarray, "F 3"],
    obj_vertices: Float[np.ndarray, "W 3"],
    obj_faces: Int[np.ndarray, "G 3"],
    pitch_m: float = 1e-3,
) -> float:
    """Intersection volume (cm^3) by counting voxel centres (cubic, ``pitch_m``) inside both meshes, over the
    overlap of their bounding boxes (ObMan's ``intersect_vox`` idea; inside = ray parity, open3d)."""
    hv, hf = _mesh_arrays(hand_vertices_closed, hand_faces_closed, "hand mesh")
    ov, of = _mesh_arrays(obj_vertices, obj_faces, "object mesh")
    if len(hf) == 0 or len(of) == 0 or not _boxes_overlap(hv, ov):
        return 0.0
    lo = np.maximum(hv.min(0), ov.min(0))
    hi = np.minimum(hv.max(0), ov.max(0))
    n = np.maximum(np.ceil((hi - lo) / pitch_m).astype(int), 1)
    if int(np.prod(n)) > 50_000_000:
        raise InputError(f"intersection_volume_voxel_cm3: {n.tolist()} voxels at pitch {pitch_m} m; use a coarser pitch")
    axes = [lo[k] + (np.arange(n[k]) + 0.5) * pitch_m for k in range(3)]
    centres = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    in_obj = MeshDistance(ov, of).inside(centres)
    if not in_obj.any():
        return 0.0
    in_both = MeshDistance(hv, hf).inside(centres[in_obj])
    return float(in_both.sum() * pitch_m**3 * M3_TO_CM3)


def penetration_depth_mm(
    hand_vertices: Float[np.ndarray, "... V 3"],
    obj: MeshDistance | SdfGrid | tuple[np.ndarray, np.ndarray],
) -> float | Float[np.ndarray, "T"]:
    """Depth (mm) of the deepest hand vertex inside the object: max over vertices of -sdf, 0 if none is inside.

    ``obj`` is a ``MeshDistance`` or (vertices, faces) (exact signed distance, what the metrics use), or an
    ``SdfGrid`` (approximate, for quick checks). Hand vertices are in the object's frame. (V, 3) gives a float;
    (T, V, 3) gives one depth per frame.
    """
    hv = np.asarray(hand_vertices, np.float64)
    if hv.ndim < 2 or hv.shape[-1] != 3:
        raise InputError(f"penetration_depth_mm: hand vertices must be (..., V, 3), got {hv.shape}")
    if isinstance(obj, tuple):
        obj = MeshDistance(*obj)
    flat = hv.reshape(-1, 3)
    sd = np.full(len(flat), np.inf)
    if isinstance(obj, SdfGrid):
        sd = obj.query_np(flat)
    else:
        # Only vertices inside the object's bounding box can be inside the object.
        bmin, bmax = obj.bounds
        cand = np.all((flat >= bmin) & (flat <= bmax), axis=1)
        if cand.any():
            sd[cand] = obj.signed(flat[cand])
    depth = np.clip(-sd.reshape(hv.shape[:-1]), 0.0, None).max(-1) * 1000.0
    return float(depth) if hv.ndim == 2 else depth
