"""Re-expressing MANO parameters in another frame, and mirroring them between the right and the left hand.

A hand with parameters (hand_pose, transl) in frame a has vertices v_a = R (x - J0) + J0 + transl for rest points
x (R = the global orientation, J0 = the rest-pose root joint of its betas). Moving it rigidly by T_b_a gives the same
form with R' = R_ba R and transl' = R_ba (J0 + transl) + t_ba - J0: the finger joints are unchanged.
"""

from __future__ import annotations

import numpy as np
import torch
from jaxtyping import Float
from scipy.spatial.transform import Rotation
from torch import Tensor

from reisom_core.errors import InputError
from reisom_core.hand.lbs import axis_angle_to_matrix


def _matrix_to_axis_angle_torch(R: Float[Tensor, "... 3 3"]) -> Float[Tensor, "... 3"]:
    """Rotation matrices to axis-angle (angle in [0, pi]) through a unit quaternion (stable at 0 and pi)."""
    m = R
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = torch.stack([
        torch.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
        torch.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                     m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
        torch.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                     1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]], -1),
        torch.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0], m[..., 1, 2] + m[..., 2, 1],
                     1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1),
    ], dim=-2)  # (...,4,4): row k is 4 q_k q (unnormalized)
    diag = torch.stack([1 + tr, 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                        1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1)
    best = diag.argmax(-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(*best.shape, 1, 4))[..., 0, :]
    q = q / q.norm(dim=-1, keepdim=True)
    q = torch.where(q[..., :1] < 0, -q, q)  # w >= 0: angle in [0, pi]
    w, xyz = q[..., 0], q[..., 1:]
    s = xyz.norm(dim=-1)
    angle = 2 * torch.atan2(s, w)
    scale = torch.where(s > 1e-8, angle / s.clamp_min(1e-12), 2.0 / w.clamp_min(1e-12))
    return xyz * scale[..., None]


def transform_hand_params(hand_pose, transl, root_joint, T_b_a):
    """The parameters (hand_pose_b (T,48), transl_b (T,3)) of the same hand moved rigidly from frame a to b.

    ``hand_pose`` (T,48), ``transl`` (T,3), ``root_joint`` (3,) = ``HandModel.root_joint(betas)``, ``T_b_a``
    (4,4) or (T,4,4). numpy arrays in give numpy out, torch tensors give (differentiable) tensors.
    """
    if isinstance(hand_pose, Tensor):
        return _transform_torch(hand_pose, transl, root_joint, T_b_a)
    hand_pose = np.asarray(hand_pose, dtype=np.float64)
    transl = np.asarray(transl, dtype=np.float64)
    J0 = np.asarray(root_joint, dtype=np.float64).reshape(3)
    T = np.asarray(T_b_a, dtype=np.float64)
    _check(hand_pose.shape, transl.shape, T.shape)
    T = np.broadcast_to(T, (hand_pose.shape[0], 4, 4))
    R_ba, t_ba = T[:, :3, :3], T[:, :3, 3]
    R = Rotation.from_rotvec(hand_pose[:, :3]).as_matrix()
    out = hand_pose.copy()
    out[:, :3] = Rotation.from_matrix(R_ba @ R).as_rotvec()
    transl_b = np.einsum("tij,tj->ti", R_ba, J0 + transl) + t_ba - J0
    return out, transl_b


def _transform_torch(hand_pose: Tensor, transl: Tensor, root_joint: Tensor, T_b_a: Tensor) -> tuple[Tensor, Tensor]:
    J0 = torch.as_tensor(root_joint, dtype=hand_pose.dtype, device=hand_pose.device).reshape(3)
    T = torch.as_tensor(T_b_a, dtype=hand_pose.dtype, device=hand_pose.device)
    _check(tuple(hand_pose.shape), tuple(transl.shape), tuple(T.shape))
    T = T.expand(hand_pose.shape[0], 4, 4)
    R_ba, t_ba = T[:, :3, :3], T[:, :3, 3]
    R = axis_angle_to_matrix(hand_pose[:, :3])
    glob = _matrix_to_axis_angle_torch(R_ba @ R)
    transl_b = (R_ba @ (J0 + transl)[..., None])[..., 0] + t_ba - J0
    return torch.cat([glob, hand_pose[:, 3:]], dim=1), transl_b


def _check(pose_shape: tuple, transl_shape: tuple, T_shape: tuple) -> None:
    if len(pose_shape) != 2 or pose_shape[1] != 48:
        raise InputError(f"transform_hand_params: hand_pose must be (T, 48), got {pose_shape}")
    if tuple(transl_shape) != (pose_shape[0], 3):
        raise InputError(f"transform_hand_params: transl must be ({pose_shape[0]}, 3), got {transl_shape}")
    if tuple(T_shape) not in ((4, 4), (pose_shape[0], 4, 4)):
        raise InputError(f"transform_hand_params: T_b_a must be (4, 4) or ({pose_shape[0]}, 4, 4), got {T_shape}")


def mirror_hand_params(hand_pose, transl):
    """Parameters of the mirror image through x = 0 for the other side's model (open hand: exact mirror).

    Per joint (ax, ay, az) -> (ax, -ay, -az); transl (tx, ty, tz) -> (-tx, ty, tz). numpy or torch.
    """
    if isinstance(hand_pose, Tensor):
        s = torch.tensor([1.0, -1.0, -1.0], dtype=hand_pose.dtype, device=hand_pose.device)
        m = torch.tensor([-1.0, 1.0, 1.0], dtype=transl.dtype, device=transl.device)
        return (hand_pose.reshape(hand_pose.shape[0], -1, 3) * s).reshape(hand_pose.shape), transl * m
    hp = np.asarray(hand_pose, dtype=np.float64)
    return (hp.reshape(hp.shape[0], -1, 3) * np.array([1.0, -1.0, -1.0])).reshape(hp.shape), \
        np.asarray(transl, dtype=np.float64) * np.array([-1.0, 1.0, 1.0])
