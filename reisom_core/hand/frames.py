"""Re-expressing MANO parameters in another frame, and mirroring them between the right and the left hand.

A hand with parameters (hand_pose, transl) in frame a has vertices v_a = R (x - J0) + J0 + transl for rest points
x (R = the global orientation, J0 = the rest-pose root joint of its betas). Moving it rigidly by T_b_a gives the same
form with R' = R_ba R and transl' = R_ba (J0 + transl) + t_ba - J0: the finger joints are unchanged.
"""

from __future__ import annotations

import numpy as np
import torch
from jaxtyping import Float
from torch import Tensor

from reisom_core.errors import InputError
from reisom_core.geometry.so3 import axis_angle_to_matrix, matrix_to_axis_angle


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
    R = axis_angle_to_matrix(hand_pose[:, :3])
    out = hand_pose.copy()
    out[:, :3] = matrix_to_axis_angle(R_ba @ R)
    transl_b = np.einsum("tij,tj->ti", R_ba, J0 + transl) + t_ba - J0
    return out, transl_b


def _transform_torch(hand_pose: Tensor, transl: Tensor, root_joint: Tensor, T_b_a: Tensor) -> tuple[Tensor, Tensor]:
    J0 = torch.as_tensor(root_joint, dtype=hand_pose.dtype, device=hand_pose.device).reshape(3)
    T = torch.as_tensor(T_b_a, dtype=hand_pose.dtype, device=hand_pose.device)
    _check(tuple(hand_pose.shape), tuple(transl.shape), tuple(T.shape))
    T = T.expand(hand_pose.shape[0], 4, 4)
    R_ba, t_ba = T[:, :3, :3], T[:, :3, 3]
    R = axis_angle_to_matrix(hand_pose[:, :3])
    glob = matrix_to_axis_angle(R_ba @ R)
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
