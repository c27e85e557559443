"""A faster evaluation of ``HandModel.forward`` for the optimizer: betas fixed, sparse skinning weights.

During an optimization the shape (betas) never changes, so the shaped rest mesh and rest joints are computed
once; forward kinematics runs through the hand package's own ``lbs`` on the 16-joint skeleton alone, and the
vertices are skinned with only their ``max_influences`` largest weights (renormalised). Without pose correctives
(the open hand) the rest vertices are constant, so skinning is one GEMM: the constant (V x 4J) blend
W[v, j] * (v_rest, 1)[k] times the (4J x 3B) stacked joint transforms (2.5x faster forward + backward than
blending the transforms first, equal to float precision). With pose correctives (MANO) the blend of joint
transforms is one (V x J) @ (J x 12B) matrix product and the transforms are applied elementwise. The open hand has at most 3 non-zero
weights per vertex, so with the default 4 the result equals ``HandModel.forward`` to float precision
(tests/optim/test_optim_fast_hand.py); MANO's dense weights are truncated to their 4 largest and renormalised.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from jaxtyping import Float
from torch import Tensor

from reisom_core.geometry.so3 import axis_angle_to_matrix
from reisom_core.hand.lbs import lbs


@dataclass
class FastHandOutput:
    vertices: Float[Tensor, "B V 3"]
    joints: Float[Tensor, "B 21 3"]


def farthest_point_subset(points: Float[Tensor, "V 3"], count: int, include: Tensor | None = None) -> Tensor:
    """Sorted ids of ``count`` points spread over ``points`` by farthest-point sampling (deterministic), plus
    ``include``. All ids when count <= 0 or count >= V. Computed once per input in a process (a live run worker
    asks for the same subset in every window; ``setup_cache``): the result is a fresh tensor each call."""
    V = points.shape[0]
    if count <= 0 or count >= V:
        return torch.arange(V)
    from .setup_cache import SUBSETS, digest

    key = (digest(points, include), int(count))
    return SUBSETS.get(key, lambda: _farthest_point_subset(points, count, include)).clone()


def _farthest_point_subset(points: Tensor, count: int, include: Tensor | None) -> Tensor:
    pts = points.detach().double()
    chosen = [0]
    d = (pts - pts[0]).norm(dim=1)
    for _ in range(count - 1):
        i = int(torch.argmax(d))
        chosen.append(i)
        d = torch.minimum(d, (pts - pts[i]).norm(dim=1))
    ids = torch.as_tensor(chosen)
    if include is not None:
        ids = torch.cat([ids, include.long().cpu()])
    return torch.unique(ids)


class FastHand:
    """``FastHand(hand_model, betas, vertex_ids)(hand_pose (B,48), transl (B,3))`` -> vertices (B,S,3) of the
    vertices ``vertex_ids`` (S,; all V by default) and the 21 joints (B,21,3). ``local_index[v]`` is the row of
    hand vertex v in the output (-1 when not computed)."""

    def __init__(self, hand_model: torch.nn.Module, betas: Tensor, max_influences: int = 4,
                 vertex_ids: Tensor | None = None):
        self.model = hand_model
        dt = hand_model.v_template.dtype
        dev = hand_model.v_template.device
        betas = torch.as_tensor(betas, dtype=dt, device=dev).reshape(1, -1)
        with torch.no_grad():
            v_shaped = hand_model.v_template + torch.einsum("vcs,bs->vc", hand_model.shapedirs, betas)
            Jr = hand_model.J_regressor
            J_rest = (torch.sparse.mm(Jr, v_shaped) if Jr.is_sparse else Jr @ v_shaped)
        V = v_shaped.shape[0]
        ids = torch.arange(V, device=dev) if vertex_ids is None else torch.as_tensor(vertex_ids, device=dev).long()
        self.vertex_ids = ids
        self.local_index = torch.full((V,), -1, dtype=torch.long, device=dev)
        self.local_index[ids] = torch.arange(ids.numel(), device=dev)
        self.v_shaped = v_shaped[ids]  # (S, 3)
        self._tips_shaped = v_shaped[hand_model.fingertip_vertex_ids]
        self.J_rest = J_rest  # (J, 3)
        self.num_joints = J_rest.shape[0]
        W = hand_model.weights.to_dense() if hand_model.weights.is_sparse else hand_model.weights
        k = min(int(max_influences), W.shape[1])
        w, idx = torch.topk(W, k, dim=1)
        w = w / w.sum(1, keepdim=True).clamp_min(1e-12)
        W_k = torch.zeros_like(W).scatter(1, idx, w)  # (V, J), k non-zeros per row
        self.weights_dense = W_k[ids]  # (S, J)
        self._tips_weights = W_k[hand_model.fingertip_vertex_ids]
        self.posedirs = None
        # without pose correctives the rest vertices are fixed: skinning is one GEMM of the constant
        # (S, 4J) blend [W[s, j] * (v_s, 1)[k]] with the (4J, 3B) stacked joint transforms
        vh = torch.cat([self.v_shaped, torch.ones_like(self.v_shaped[:, :1])], 1)  # (S, 4)
        self._blend = (self.weights_dense[:, :, None] * vh[:, None, :]).reshape(ids.numel(), -1)  # (S, 4J)
        if getattr(hand_model, "has_pose_correctives", False):
            P = hand_model.posedirs.reshape(hand_model.posedirs.shape[0], V, 3)
            self.posedirs = P[:, ids].reshape(P.shape[0], -1)
            self._tips_posedirs = P[:, hand_model.fingertip_vertex_ids].reshape(P.shape[0], -1)
        J = self.num_joints
        self._eye_w = torch.eye(J, dtype=dt, device=dev)
        self._zero_dirs = torch.zeros(J, 3, 1, dtype=dt, device=dev)
        self._parents = list(hand_model._parents)
        self._levels = hand_model._levels
        self.fingertip_vertex_ids = hand_model.fingertip_vertex_ids
        self.dtype = dt

    def __call__(self, hand_pose: Float[Tensor, "B 48"], transl: Float[Tensor, "B 3"]) -> FastHandOutput:
        B = hand_pose.shape[0]
        hand_pose = hand_pose.to(self.dtype)
        transl = transl.to(self.dtype)
        # forward kinematics of the skeleton alone: the "mesh" is the rest joints, each bound to its own joint
        skel = lbs(hand_pose, torch.zeros(B, 1, dtype=self.dtype, device=hand_pose.device),
                   torch.zeros(B, 3, dtype=self.dtype, device=hand_pose.device), self.J_rest, self._zero_dirs, None,
                   self._eye_w, self._eye_w, self._parents, self._levels)
        R = skel.rotations  # (B, J, 3, 3)
        t = skel.joints - torch.einsum("bjik,jk->bji", R, self.J_rest)  # v -> R v + t per joint
        A = torch.cat([R, t[..., None]], -1)  # (B, J, 3, 4)
        Ab = A.permute(1, 0, 2, 3).reshape(self.num_joints, B * 12)
        feat = None
        if self.posedirs is not None:
            eye = torch.eye(3, dtype=self.dtype, device=hand_pose.device)
            feat = (axis_angle_to_matrix(hand_pose.reshape(B, -1, 3))[:, 1:] - eye).reshape(B, -1)
        if self.posedirs is None:
            A4 = A.permute(1, 3, 0, 2).reshape(4 * self.num_joints, B * 3)  # rows (j, k), columns (b, i)
            verts = (self._blend @ A4).reshape(-1, B, 3).transpose(0, 1) + transl[:, None]
        else:
            verts = self._skin(Ab, B, self.v_shaped, self.weights_dense, self.posedirs, feat) + transl[:, None]
        tips = self._skin(Ab, B, self._tips_shaped, self._tips_weights,
                          self._tips_posedirs if feat is not None else None, feat) + transl[:, None]
        joints = torch.cat([skel.joints + transl[:, None], tips], 1)
        return FastHandOutput(verts, joints)

    @staticmethod
    def _skin(Ab: Tensor, B: int, v_shaped: Tensor, W: Tensor, posedirs: Tensor | None, feat: Tensor | None) -> Tensor:
        """Blend the joint transforms per vertex with one GEMM, (S, J) @ (J, 12 B), and apply them elementwise."""
        v = v_shaped[None].expand(B, -1, -1) if posedirs is None else \
            v_shaped[None] + (feat @ posedirs).reshape(B, -1, 3)
        Tv = (W @ Ab).reshape(-1, B, 3, 4).permute(1, 0, 2, 3)  # (B, S, 3, 4)
        return (Tv[..., :3] * v[:, :, None, :]).sum(-1) + Tv[..., 3]
