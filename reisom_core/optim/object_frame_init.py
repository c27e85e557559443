"""Interaction-stage initialisation in the object frame: the grasped hand's observed pose relative to the object,
smoothed over time, carried by the smoothed object trajectory (not in the paper; see InteractionConfig)."""

from __future__ import annotations

import numpy as np
import torch
from jaxtyping import Bool, Float

from reisom_core.geometry.so3 import axis_angle_to_matrix, matrix_to_axis_angle, project_to_so3
from reisom_core.hand.frames import transform_hand_params


def gaussian_weights(n: int, sigma: float, valid: Bool[np.ndarray, "n"]) -> Float[np.ndarray, "n n"]:
    """Row-normalised Gaussian weights (sigma in frames) over the ``valid`` frames; rows without weight are 0."""
    t = np.arange(n, dtype=np.float64)
    w = np.exp(-0.5 * ((t[:, None] - t[None]) / sigma) ** 2) * np.asarray(valid, np.float64)[None]
    return w / np.maximum(w.sum(1, keepdims=True), 1e-12)


def smooth_hand_in_object_frame(
    hand_pose_scene: Float[np.ndarray, "B 48"],
    transl_scene: Float[np.ndarray, "B 3"],
    observed: Bool[np.ndarray, "B"],
    root_joint: Float[np.ndarray, "3"],
    T_obj_scene_raw: Float[np.ndarray, "B 4 4"],
    T_scene_obj_smooth: Float[np.ndarray, "B 4 4"],
    sigma_frames: float,
    finger_sigma_frames: float = 0.0,
) -> tuple[Float[np.ndarray, "B 48"], Float[np.ndarray, "B 3"]]:
    """The hand expressed in the object frame with the raw object poses (camera-pose errors cancel: hand and
    object come from the same image), its global rotation and translation Gaussian-smoothed over the observed
    frames (sigma in frames; rotations by the projected weighted mean of matrices), then carried back into the
    scene by the smoothed object trajectory. ``finger_sigma_frames`` > 0: the 15 finger joints' rotations are
    smoothed over the observed frames the same way (Gaussian of that sigma, projected weighted mean of matrices),
    0 leaves the articulation unchanged. ``sigma_frames`` <= 0 or no observed frame: only the change of object
    trajectory (raw -> smoothed) is applied."""
    p_o, t_o = transform_hand_params(hand_pose_scene, transl_scene, root_joint, T_obj_scene_raw)
    p_o = np.asarray(p_o, np.float64).copy()
    t_o = np.asarray(t_o, np.float64).copy()
    obs = np.asarray(observed, bool)
    if sigma_frames > 0 and obs.any():
        W = gaussian_weights(len(obs), sigma_frames, obs)
        R = axis_angle_to_matrix(torch.as_tensor(p_o[:, :3])).numpy()
        R_s = np.einsum("ij,jab->iab", W, R)
        R_s = project_to_so3(torch.as_tensor(R_s)).numpy()
        aa = matrix_to_axis_angle(torch.as_tensor(R_s)).numpy()
        p_o[:, :3] = aa
        t_o = W @ t_o
    if finger_sigma_frames > 0 and obs.any():
        W = gaussian_weights(len(obs), finger_sigma_frames, obs)
        Rf = axis_angle_to_matrix(torch.as_tensor(p_o[:, 3:].reshape(-1, 15, 3))).numpy()  # (B, 15, 3, 3)
        Rf_s = project_to_so3(torch.as_tensor(np.einsum("ij,jkab->ikab", W, Rf))).numpy()
        p_o[:, 3:] = matrix_to_axis_angle(torch.as_tensor(Rf_s)).numpy().reshape(-1, 45)
    p_s, t_s = transform_hand_params(p_o, t_o, root_joint, T_scene_obj_smooth)
    return np.asarray(p_s, np.float64), np.asarray(t_s, np.float64)
