"""Hand-object contact matching (paper 3.3.2, Fig. 3): 2D candidates inside the rendered object mask -> ray hits.

For each frame: project the hand's contact candidates (``HandModel.contact_vertex_ids``) with the scene
intrinsics; keep those that fall inside the object's mask rendered from mesh + pose; cast the camera ray through
each (towards the hand vertex itself, i.e. through its exact sub-pixel projection) and pick a hit on the object:

- ``side_rule="paper"`` (as printed): hand normal facing the camera (n_z < 0, set V_f) -> first hit; facing away
  (n_z > 0, set V_b) -> last hit.
- ``side_rule="geometric"``: V_f -> last hit, V_b -> first hit. Reason: where skin touches a surface the
  outward hand normal is opposite the object's outward normal. The first hit is on a surface facing the camera
  (object normal . ray < 0), so a hand vertex touching it has n . ray > 0, i.e. n_z > 0 (it faces away, e.g. a
  palm pressed on the visible side of a box); a finger pad behind the object faces the camera and touches the
  far surface, the last hit. The printed rule pairs each vertex with the opposite side of the object; with
  outward normals it pulls hands through objects (tests/optim/test_optim_contacts.py shows both rules).
- ``side_rule="normals"`` (default): the same principle with the object's own face normals at the two hits:
  the hit whose surface normal is most opposite the hand normal. It equals ``geometric`` where the object's
  normals lie along the ray and stays right for grazing contacts (a finger pad resting on a table-top seen
  obliquely can face the camera while touching the visible top face), where the sign of n_z alone flips.

A consensus filter on the pairs' depth offsets (``consensus_m``, not in the paper) drops the few pairs
that matched the wrong surface. Pairs are stored as (frame, hand vertex id, object point in the OBJECT frame) so
they move with the object.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from jaxtyping import Bool, Float, Int

from reisom_core.geometry import se3
from reisom_core.geometry.camera import in_image, project
from reisom_core.geometry.raycast import MeshRaycaster
from reisom_core.geometry.rasterize import render_mask
from reisom_core.types import CameraIntrinsics

from .setup_cache import LruCache, digest


@dataclass(frozen=True)
class ContactPairs:
    """P matched pairs over a batch of frames; ``frame`` indexes the batch given to ``match_contacts``.

    One type on both sides of the optimizer: the matching fills it with numpy arrays, ``to_torch`` gives the
    same pairs as tensors (what ``contact_loss`` and the objectives read), ``local`` re-indexes the hand
    vertices into a subset's positions (FastHand.local_index).
    """

    frame: Int[np.ndarray, "P"] | Int[torch.Tensor, "P"]
    vertex: Int[np.ndarray, "P"] | Int[torch.Tensor, "P"]  # hand vertex id
    point_obj: Float[np.ndarray, "P 3"] | Float[torch.Tensor, "P 3"]  # object surface point, object frame
    front: Bool[np.ndarray, "P"] | Bool[torch.Tensor, "P"]  # the paper's V_f: hand normal faces the camera

    @property
    def num_pairs(self) -> int:
        return int(self.frame.shape[0])

    def per_frame_counts(self, num_frames: int) -> Int[np.ndarray, "B"]:
        return np.bincount(np.asarray(self.frame), minlength=num_frames)

    def to_torch(self, dtype: torch.dtype = torch.float32, device: str = "cpu",
                 local_index: Int[torch.Tensor, "V"] | None = None) -> "ContactPairs":
        """The same pairs as tensors (long indices, ``dtype`` points, bool flags) on ``device``; with
        ``local_index`` (hand vertex id -> position in a vertex subset, FastHand.local_index, -1 = absent) the
        vertices are re-indexed into the subset (ValueError when one is not in it)."""
        vertex = torch.as_tensor(self.vertex, dtype=torch.long, device=device)
        if local_index is not None:
            vertex = local_index.to(device)[vertex]
            if bool((vertex < 0).any()):
                raise ValueError("a contact vertex is not among the vertices FastHand computes")
        return ContactPairs(torch.as_tensor(self.frame, dtype=torch.long, device=device), vertex,
                            torch.as_tensor(self.point_obj, dtype=dtype, device=device),
                            torch.as_tensor(self.front, dtype=torch.bool, device=device))

    def subset(self, keep: Bool[np.ndarray, "P"]) -> "ContactPairs":
        """The pairs where ``keep`` (numpy pairs)."""
        return ContactPairs(self.frame[keep], self.vertex[keep], self.point_obj[keep], self.front[keep])

    def on_frames(self, keep_frames: Bool[np.ndarray, "B"]) -> "ContactPairs":
        """The pairs whose frame is marked in ``keep_frames`` (numpy pairs; B = the batch's frame count)."""
        keep = np.asarray(keep_frames, dtype=bool)
        return self.subset(keep[np.asarray(self.frame, dtype=np.int64)]) if self.num_pairs else self

    @staticmethod
    def empty() -> "ContactPairs":
        return ContactPairs(np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, bool))


OBJECT_MASKS = LruCache(512)  # (mesh, pose, camera) -> the rendered object mask, packed (object_mask)


def object_mask(mesh_key: tuple, obj_vertices: np.ndarray, obj_faces: np.ndarray, T_cam_obj: np.ndarray,
                intrinsics: CameraIntrinsics) -> Bool[np.ndarray, "H W"]:
    """The object's rendered mask at ``T_cam_obj`` (``geometry.rasterize.render_mask``), rendered once per mesh
    (``mesh_key``: ``setup_cache.digest`` of its arrays), pose and camera in a process: an interaction stage
    matches the same frames two or three times (the evidence gate's onset check, the wide matching, the
    matching), a live window's context frames again in the next window. A fresh array each call."""
    key = (mesh_key, np.asarray(T_cam_obj, dtype=np.float64).tobytes(), intrinsics)

    def build():
        m = render_mask(se3.transform_points(T_cam_obj, obj_vertices), obj_faces, intrinsics)
        return np.packbits(m, axis=None), m.shape

    bits, shape = OBJECT_MASKS.get(key, build)
    return np.unpackbits(bits, count=shape[0] * shape[1]).reshape(shape).astype(bool)


def match_contacts(
    verts_cam: Float[np.ndarray, "B V 3"],
    normals_cam: Float[np.ndarray, "B V 3"],
    candidate_ids: Int[np.ndarray, "K"],
    obj_vertices: Float[np.ndarray, "N 3"],
    obj_faces: Int[np.ndarray, "F 3"],
    T_cam_obj: Float[np.ndarray, "B 4 4"],
    intrinsics: CameraIntrinsics,
    side_rule: str = "normals",
    max_pair_distance_m: float = float("inf"),
    raycaster: MeshRaycaster | None = None,
    consensus_m: float = 0.0,
) -> ContactPairs:
    """Contact pairs of B frames (hand in the camera frame of each frame; object pose T_cam_obj per frame).

    ``raycaster`` is a MeshRaycaster over the object mesh in its own frame (built here when None); rays are cast
    in the object frame, from the camera centre towards each kept candidate. Pairs farther apart than
    ``max_pair_distance_m`` in 3D (gross mismatches) are dropped. With ``consensus_m > 0``, pairs whose depth
    offset along their ray (hit depth - vertex depth) differs from the frame's median offset by more than that
    are dropped: a depth error of the hand estimate moves all of a frame's pairs alike, so a pair far from the
    consensus matched the wrong surface (frames with fewer than 3 pairs are kept as they are). Frames may end
    with no pairs.
    """
    verts_cam = np.asarray(verts_cam, dtype=np.float64)
    normals_cam = np.asarray(normals_cam, dtype=np.float64)
    cand = np.asarray(candidate_ids, dtype=np.int64)
    T_cam_obj = np.asarray(T_cam_obj, dtype=np.float64)
    obj_vertices = np.asarray(obj_vertices, dtype=np.float64)
    obj_faces = np.asarray(obj_faces, dtype=np.int64)
    B = verts_cam.shape[0]
    if raycaster is None:
        raycaster = MeshRaycaster(obj_vertices, obj_faces)
    mesh_key = digest(obj_vertices, obj_faces)
    frames, verts_idx, origins, dirs, front_flags = [], [], [], [], []
    for b in range(B):
        pc = verts_cam[b, cand]  # (K, 3)
        uv, z = project(pc, intrinsics)
        ok = np.asarray(in_image(uv, z, intrinsics), dtype=bool)
        if not ok.any():
            continue
        mask = object_mask(mesh_key, obj_vertices, obj_faces, T_cam_obj[b], intrinsics)
        px = np.rint(uv[ok]).astype(np.int64)
        inside = np.zeros_like(ok)
        inside[np.flatnonzero(ok)] = mask[px[:, 1], px[:, 0]]
        if not inside.any():
            continue
        sel = np.flatnonzero(inside)
        T_obj_cam = se3.invert_T(T_cam_obj[b])
        frames.append(np.full(sel.size, b, np.int64))
        verts_idx.append(cand[sel])
        origins.append(np.broadcast_to(T_obj_cam[:3, 3], (sel.size, 3)))
        dirs.append(pc[sel] @ T_obj_cam[:3, :3].T)
        front_flags.append(normals_cam[b, cand[sel], 2] < 0)
    if not frames:
        return ContactPairs.empty()
    frame = np.concatenate(frames)
    vertex = np.concatenate(verts_idx)
    o = np.concatenate(origins)
    d = np.concatenate(dirs)
    front = np.concatenate(front_flags)
    hit, first, last, ff, lf = raycaster.first_and_last_hits(o, d)
    if side_rule == "paper":
        use_first = front
    elif side_rule == "geometric":
        use_first = ~front
    elif side_rule == "normals":
        # hand normal in the object frame vs the object's face normals at both hits: touching surfaces oppose
        R_oc = se3.invert_T(T_cam_obj)[frame, :3, :3]
        n_obj = np.einsum("pij,pj->pi", R_oc, normals_cam[frame, vertex])
        fn = raycaster.face_normals
        s_first = -np.einsum("pi,pi->p", n_obj, fn[np.maximum(ff, 0)])
        s_last = -np.einsum("pi,pi->p", n_obj, fn[np.maximum(lf, 0)])
        use_first = s_first >= s_last
    else:
        raise ValueError(f"contacts.side_rule must be 'normals', 'geometric' or 'paper', got {side_rule!r}")
    point = np.where(use_first[:, None], first, last)
    keep = hit & np.isfinite(point).all(1)
    point = np.where(keep[:, None], point, 0.0)
    T_obj_cam_p = se3.invert_T(T_cam_obj)[frame]
    v_obj = np.einsum("pij,pj->pi", T_obj_cam_p[:, :3, :3], verts_cam[frame, vertex]) + T_obj_cam_p[:, :3, 3]
    if np.isfinite(max_pair_distance_m):
        keep &= np.linalg.norm(v_obj - point, axis=1) <= max_pair_distance_m
    if consensus_m > 0:
        # depth offset of each pair along its ray; a depth error of the hand shifts all pairs of a frame alike
        delta = np.linalg.norm(point - o, axis=1) - np.linalg.norm(v_obj - o, axis=1)
        for b in np.unique(frame[keep]):
            sel = np.flatnonzero(keep & (frame == b))
            if sel.size >= 3:
                med = np.median(delta[sel])
                keep[sel[np.abs(delta[sel] - med) > consensus_m]] = False
    return ContactPairs(frame, vertex, point, front).subset(keep)
