"""MANO-layout linear blend skinning in torch: shape blend, pose correctives, forward kinematics, skinning, normals.

The layout is MANO's (and smplx's): ``v_template`` (V,3), ``shapedirs`` (V,3,S), ``posedirs`` (P,V*3) with
P = (J-1)*9 (smplx's flattened form of MANO's (V,3,P) array), ``J_regressor`` (J,V), ``weights`` (V,J),
``parents`` (J,) with parents[j] < j. The pose is the *full* axis-angle per joint (flat_hand_mean=True: a zero
pose is the flat template hand; MANO's ``hands_mean`` is not added here). The global rotation turns the hand about
the rest-pose root joint J0 and ``transl`` is added last: v = R (v_rest - J0) + J0 + ... + transl, as MANO does.
Joint rotations come from ``reisom_core.geometry.so3.axis_angle_to_matrix`` (the one rotation implementation).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from jaxtyping import Float, Int
from torch import Tensor

from reisom_core.geometry.so3 import axis_angle_to_matrix


def kinematic_levels(parents: list[int]) -> list[list[int]]:
    """Joints grouped by depth in the tree (level 0 = roots), so forward kinematics runs one matmul per level."""
    depth: list[int] = []
    for j, p in enumerate(parents):
        if p >= j:
            raise ValueError(f"parents must be topologically sorted (parents[{j}] = {p})")
        depth.append(0 if p < 0 else depth[p] + 1)
    return [[j for j in range(len(parents)) if depth[j] == d] for d in range(max(depth) + 1)]


@dataclass
class LbsOutput:
    """Posed vertices and skeleton joints (already translated by ``transl``)."""

    vertices: Float[Tensor, "B V 3"]
    joints: Float[Tensor, "B J 3"]
    rest_joints: Float[Tensor, "B J 3"]  # joints of the shaped rest mesh, before posing/translation
    rotations: Float[Tensor, "B J 3 3"]  # global rotation of each joint's frame


def lbs(
    hand_pose: Float[Tensor, "B Jx3"],
    betas: Float[Tensor, "B S"],
    transl: Float[Tensor, "B 3"],
    v_template: Float[Tensor, "V 3"],
    shapedirs: Float[Tensor, "V 3 S"],
    posedirs: Float[Tensor, "P Vx3"] | None,
    J_regressor: Float[Tensor, "J V"],
    weights: Float[Tensor, "V J"],
    parents: list[int],
    levels: list[list[int]] | None = None,
) -> LbsOutput:
    """Skin a batch of hands; every input broadcasts over the batch B (frames)."""
    B = hand_pose.shape[0]
    J = J_regressor.shape[0]
    V = v_template.shape[0]
    levels = levels if levels is not None else kinematic_levels(parents)
    v_shaped = v_template[None] + torch.einsum("vcs,bs->bvc", shapedirs, betas)
    if J_regressor.is_sparse:
        J_rest = torch.stack([torch.sparse.mm(J_regressor, v) for v in v_shaped.unbind(0)], 0)
    else:
        J_rest = torch.einsum("jv,bvc->bjc", J_regressor, v_shaped)
    R_local = axis_angle_to_matrix(hand_pose.reshape(B, J, 3))
    if posedirs is not None:
        eye = torch.eye(3, dtype=R_local.dtype, device=R_local.device)
        pose_feature = (R_local[:, 1:] - eye).reshape(B, -1)
        v_posed = v_shaped + (pose_feature @ posedirs).reshape(B, V, 3)
    else:
        v_posed = v_shaped

    # Forward kinematics, one batched matmul per tree level.
    R_glob: list[Tensor | None] = [None] * J
    P_glob: list[Tensor | None] = [None] * J
    for level in levels:
        idx = torch.as_tensor(level, device=hand_pose.device)
        if parents[level[0]] < 0:
            Rg = R_local[:, idx]
            Pg = J_rest[:, idx]
        else:
            par = [parents[j] for j in level]
            Rp = torch.stack([R_glob[p] for p in par], 1)  # type: ignore[misc]
            Pp = torch.stack([P_glob[p] for p in par], 1)  # type: ignore[misc]
            offset = J_rest[:, idx] - J_rest[:, torch.as_tensor(par, device=hand_pose.device)]
            Rg = Rp @ R_local[:, idx]
            Pg = Pp + (Rp @ offset[..., None])[..., 0]
        for k, j in enumerate(level):
            R_glob[j] = Rg[:, k]
            P_glob[j] = Pg[:, k]
    R_all = torch.stack(R_glob, 1)  # type: ignore[arg-type]
    P_all = torch.stack(P_glob, 1)  # type: ignore[arg-type]
    t_all = P_all - (R_all @ J_rest[..., None])[..., 0]  # vertex transform: v -> R v + t
    # Blend the per-joint transforms with one GEMM each for rotation and translation, vertex-major (V, B, ...)
    # (slicing one (B,V,12) tensor costs zero-filled gradients; this layout measured fastest on CPU).
    R_blend = (weights @ R_all.permute(1, 0, 2, 3).reshape(J, B * 9)).reshape(V * B, 3, 3)
    t_blend = (weights @ t_all.permute(1, 0, 2).reshape(J, B * 3)).reshape(V, B, 3)
    v_vb = v_posed.transpose(0, 1).reshape(V * B, 3, 1)
    verts = ((R_blend @ v_vb).reshape(V, B, 3) + t_blend).transpose(0, 1)
    return LbsOutput(vertices=verts + transl[:, None], joints=P_all + transl[:, None], rest_joints=J_rest,
                     rotations=R_all)


def _cross(a: Tensor, b: Tensor) -> Tensor:
    """Cross product over the last axis (componentwise: torch.linalg.cross is slow on CPU for many vectors)."""
    a0, a1, a2 = a.unbind(-1)
    b0, b1, b2 = b.unbind(-1)
    return torch.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], dim=-1)


def vertex_normals(vertices: Float[Tensor, "B V 3"], faces: Int[Tensor, "F 3"]) -> Float[Tensor, "B V 3"]:
    """Unit per-vertex normals: the area-weighted sum of adjacent face normals (differentiable).

    Computed vertex-major ((V, B*3) rows, so gathers and scatters move whole rows); this layout measured fastest
    on CPU among (B,V,3), (V,B*3) and (3,V,B).
    """
    B, V, _ = vertices.shape
    X = vertices.transpose(0, 1).reshape(V, B * 3)
    p0, p1, p2 = (X.index_select(0, faces[:, k]).view(-1, B, 3) for k in range(3))
    face_n = _cross(p1 - p0, p2 - p0).reshape(-1, B * 3)  # length = 2 * area: area weighting
    n = torch.zeros_like(X)
    for k in range(3):
        n = n.index_add(0, faces[:, k], face_n)
    n = n.view(V, B, 3).transpose(0, 1)
    return n / n.norm(dim=-1, keepdim=True).clamp_min(1e-12)
