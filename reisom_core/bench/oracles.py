"""Oracle inputs for the accuracy bench's error budget: one perception input swapped for its ground truth.

- ``gt_object_poses``: the object tracker's T_cam_obj replaced by the true poses (all valid);
- ``gt_camera_poses``: the estimated T_scene_cam replaced by the true camera motion (scene = first camera);
- ``gt_hand_pose``: the estimator's articulation and global rotation replaced by the truth, its translation
  (the depth error) kept;
- ``gt_contacts``: the contact matching replaced by the true contacts (hand vertices within ``contact_m`` of
  the true object surface, paired with their closest surface point), through ``reconstruct``'s contact_oracle.

The true poses are metric while the estimated scene carries the depth model's global scale error, so an oracle
also removes that scale error from the swapped input (stated in docs/accuracy.md).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch

from reisom_core.hand import transform_hand_params
from reisom_core.optim.contacts import ContactPairs
from reisom_core.synth.hand_estimates import hand_forward
from reisom_core.synth.sequence import SynthSequence
from reisom_core.types import PerceptionSequence

ORACLES = ("gt_object_poses", "gt_camera_poses", "gt_hand_pose", "gt_contacts")


def oracle_input(seq: SynthSequence, oracle: str, hand_model
                 ) -> tuple[PerceptionSequence, Callable[[np.ndarray], ContactPairs] | None]:
    """(perception with the oracle's input swapped in, contact oracle or None)."""
    gt, per = seq.gt, seq.perception
    if oracle == "gt_object_poses":
        T_cam_obj = np.linalg.inv(gt.T_world_cam) @ gt.T_world_obj
        obj = dataclasses.replace(per.obj, T_cam_obj=T_cam_obj, valid=np.ones(gt.num_frames, bool))
        return dataclasses.replace(per, obj=obj), None
    if oracle == "gt_camera_poses":
        return dataclasses.replace(per, T_scene_cam=np.linalg.inv(gt.T_world_cam[0]) @ gt.T_world_cam), None
    if oracle == "gt_hand_pose":
        root = hand_model.root_joint(torch.as_tensor(gt.betas, dtype=torch.float32)).numpy().astype(np.float64)
        pose_cam, _ = transform_hand_params(gt.hand_pose, gt.transl, root, np.linalg.inv(gt.T_world_cam))
        hand = dataclasses.replace(per.hand, hand_pose=np.asarray(pose_cam, np.float64))
        return dataclasses.replace(per, hand=hand), None
    if oracle == "gt_contacts":
        return per, gt_contact_oracle(seq, hand_model)
    raise ValueError(f"unknown oracle {oracle!r}; expected one of {ORACLES}")


def gt_contact_oracle(seq: SynthSequence, hand_model, contact_m: float = 0.005
                      ) -> Callable[[np.ndarray], ContactPairs]:
    """Contact pairs from the true hand and object: for each requested frame, the hand's contact candidates
    within ``contact_m`` of the true surface, each with its closest surface point in the object frame, scaled
    into the estimated mesh's frame (the recovered mesh is the true one smoothed and scaled about its origin)."""
    import trimesh

    gt, per = seq.gt, seq.perception
    mesh = trimesh.Trimesh(gt.obj_vertices, gt.obj_faces, process=False)
    scale = float(np.linalg.norm(per.obj.vertices_obj, axis=1).mean() / np.linalg.norm(gt.obj_vertices, axis=1).mean())
    verts_w, _ = hand_forward(hand_model, gt.hand_pose, gt.betas, gt.transl)
    cand = hand_model.contact_vertex_ids.cpu().numpy()
    with torch.no_grad():
        normals_w = hand_model.vertex_normals(torch.as_tensor(verts_w, dtype=torch.float32)).numpy()

    def oracle(frames: np.ndarray) -> ContactPairs:
        out_f, out_v, out_p, out_front = [], [], [], []
        for b, t in enumerate(np.asarray(frames)):
            T_obj_world = np.linalg.inv(gt.T_world_obj[t])
            v_obj = verts_w[t, cand] @ T_obj_world[:3, :3].T + T_obj_world[:3, 3]
            closest, dist, _ = trimesh.proximity.closest_point(mesh, v_obj)
            keep = np.flatnonzero(dist <= contact_m)
            if keep.size == 0:
                continue
            R_cam_world = np.linalg.inv(gt.T_world_cam[t])[:3, :3]
            n_cam = normals_w[t, cand[keep]] @ R_cam_world.T
            out_f.append(np.full(keep.size, b, np.int64))
            out_v.append(cand[keep])
            out_p.append(closest[keep] * scale)
            out_front.append(n_cam[:, 2] < 0)
        if not out_f:
            return ContactPairs.empty()
        return ContactPairs(np.concatenate(out_f), np.concatenate(out_v), np.concatenate(out_p),
                            np.concatenate(out_front))

    return oracle
