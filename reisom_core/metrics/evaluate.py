"""All of the paper's evaluation metrics for one sequence in one call (sec. 4.2), as ``reisom evaluate`` and the
benchmarks report them."""

from __future__ import annotations

import logging

import numpy as np
from jaxtyping import Bool, Float, Int

from ..errors import InputError
from ..geometry.se3 import invert_T, transform_points
from ..geometry.sdf import MeshDistance
from .physics import intersection_volume_cm3, intersection_volume_voxel_cm3, penetration_depth_mm, to_manifold
from .pose import mrpe_mm, mpjpe_mm
from .smoothness import jerk_magnitude

_log = logging.getLogger(__name__)

METRIC_KEYS = ("mpjpe_mm", "mrpe_mm", "iv_mean_cm3", "iv_max_cm3", "id_mean_mm", "id_max_mm", "jm")


def compute_metrics(
    pred_joints: Float[np.ndarray, "T 21 3"],
    gt_joints: Float[np.ndarray, "T 21 3"],
    visible: Bool[np.ndarray, "T"] | None,
    interaction: Bool[np.ndarray, "T"] | None,
    fps: float,
    hand_vertices_closed: Float[np.ndarray, "T V 3"] | None,
    hand_faces_closed: Int[np.ndarray, "F 3"] | None,
    obj_vertices_obj: Float[np.ndarray, "W 3"] | None,
    obj_faces: Int[np.ndarray, "G 3"] | None,
    T_world_obj: Float[np.ndarray, "T 4 4"] | None,
    frame_stride: int = 1,
    iv_on_invalid: str = "voxel",
) -> dict[str, float]:
    """The metrics of one predicted hand trajectory against ground truth, all frames in the ``world`` frame.

    - ``mpjpe_mm``, ``mrpe_mm``: over ``visible`` frames (the hand is visible in the image); NaN if none.
      MPJPE is root (wrist) aligned; MRPE aligns the first visible wrist (see ``pose.mrpe_mm``).
    - ``iv_mean_cm3`` / ``iv_max_cm3``: intersection volume of the predicted closed hand mesh
      (``hand_vertices_closed``, world frame) and the object (mesh ``obj_vertices_obj`` in its own frame placed
      by ``T_world_obj``, the ground-truth object for benchmarks), mean / max over interaction-stage frames.
    - ``id_mean_mm`` / ``id_max_mm``: penetration depth (deepest predicted hand vertex inside the object, exact
      signed distance), mean / max over the same frames.
    - ``jm``: jerk magnitude of the predicted joints over the interaction stage, in 10 m/s^3 (GVHMR's scale,
      see ``smoothness.jerk_magnitude``); NaN with fewer than 4 consecutive interaction frames.
    IV, ID and JM are NaN when there is no interaction frame (``interaction`` all False; None means all
    frames) or when the hand/object meshes are not given (IV, ID). ``frame_stride`` > 1 evaluates IV and ID
    on every k-th interaction frame only (JM always uses all). IV is computed with manifold3d only on frames
    whose hand bounding box (in the object frame) overlaps the object's: elsewhere the intersection is empty,
    so 0 is exact, not an approximation. ``iv_on_invalid``: what to do with a mesh that is not a closed
    manifold, "voxel" (count 1 mm voxels instead) or "raise".
    """
    pj = np.asarray(pred_joints, np.float64)
    gj = np.asarray(gt_joints, np.float64)
    if pj.ndim != 3 or pj.shape != gj.shape:
        raise InputError(f"compute_metrics: pred_joints {pj.shape} and gt_joints {gj.shape} must be equal (T, J, 3)")
    T = pj.shape[0]
    vis = np.ones(T, bool) if visible is None else np.asarray(visible, bool).reshape(-1)
    inter = np.ones(T, bool) if interaction is None else np.asarray(interaction, bool).reshape(-1)
    if vis.shape != (T,) or inter.shape != (T,):
        raise InputError(f"compute_metrics: visible {vis.shape} and interaction {inter.shape} must be ({T},)")
    if frame_stride < 1:
        raise InputError(f"compute_metrics: frame_stride must be >= 1, got {frame_stride}")

    out = dict.fromkeys(METRIC_KEYS, float("nan"))
    out["mpjpe_mm"] = mpjpe_mm(pj, gj, vis)
    out["mrpe_mm"] = mrpe_mm(pj[:, 0], gj[:, 0], vis)
    if inter.any():
        out["jm"] = jerk_magnitude(pj, fps, inter)

    have_meshes = all(x is not None for x in (hand_vertices_closed, hand_faces_closed, obj_vertices_obj,
                                              obj_faces, T_world_obj))
    if not (have_meshes and inter.any()):
        return out
    hv_world = np.asarray(hand_vertices_closed, np.float64)
    Two = np.asarray(T_world_obj, np.float64)
    if hv_world.ndim != 3 or hv_world.shape[0] != T or Two.shape != (T, 4, 4):
        raise InputError(f"compute_metrics: hand_vertices_closed {hv_world.shape} must be ({T}, V, 3) and "
                         f"T_world_obj {Two.shape} ({T}, 4, 4)")
    frames = np.nonzero(inter)[0][::frame_stride]
    ov = np.asarray(obj_vertices_obj, np.float64)
    of = np.asarray(obj_faces, np.int64)
    hf = np.asarray(hand_faces_closed, np.int64)
    hv_obj = transform_points(invert_T(Two[frames]), hv_world[frames])  # (K, V, 3) in the object frame

    # Penetration depth: exact signed distance to the object mesh, per frame.
    md = MeshDistance(ov, of)
    bmin, bmax = md.bounds
    depth_mm = np.atleast_1d(penetration_depth_mm(hv_obj, md))
    out["id_mean_mm"] = float(depth_mm.mean())
    out["id_max_mm"] = float(depth_mm.max())

    # Intersection volume: exact booleans on frames whose hand box overlaps the object box.
    iv = np.zeros(len(frames))
    hmin, hmax = hv_obj.min(1), hv_obj.max(1)
    overlap = np.all((hmin <= bmax) & (bmin <= hmax), axis=1)
    if overlap.any():
        try:
            obj_man = to_manifold(ov, of, "object mesh")
        except InputError as e:
            if iv_on_invalid == "raise":
                raise
            _log.warning("compute_metrics: IV by 1 mm voxel counting on %d frames: %s", int(overlap.sum()), e)
            obj_man = None
        for k in np.nonzero(overlap)[0]:
            if obj_man is None:
                iv[k] = intersection_volume_voxel_cm3(hv_obj[k], hf, ov, of, pitch_m=1e-3)
            else:
                iv[k] = intersection_volume_cm3(hv_obj[k], hf, ov, of, on_invalid=iv_on_invalid,
                                                _obj_manifold=obj_man)
    out["iv_mean_cm3"] = float(iv.mean())
    out["iv_max_cm3"] = float(iv.max())
    return out
