"""HaPTIC-like hand estimates simulated from the ground-truth hand (see ``profiles.HandEstimateProfile``): camera
-frame MANO parameters with calibrated joint-angle noise, depth/scale ambiguity along the viewing ray, and
missed detections."""

from __future__ import annotations

import numpy as np
import torch
from jaxtyping import Bool, Float

from reisom_core.geometry import so3
from reisom_core.hand import transform_hand_params
from reisom_core.synth.profiles import HandEstimateProfile, dropout_runs, sample_depth_scale_path, smooth_noise
from reisom_core.types import CameraIntrinsics, HandObservations


def hand_forward(hand_model, hand_pose: np.ndarray, betas: np.ndarray, transl: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (T, V, 3), joints (T, 21, 3)) as float64 numpy, no gradients."""
    with torch.no_grad():
        out = hand_model(torch.as_tensor(hand_pose, dtype=torch.float32),
                         torch.as_tensor(betas, dtype=torch.float32),
                         torch.as_tensor(transl, dtype=torch.float32))
    return out.vertices.numpy().astype(np.float64), out.joints.numpy().astype(np.float64)


def root_aligned_mpjpe_m(joints_a: np.ndarray, joints_b: np.ndarray) -> float:
    """Mean per-joint distance after subtracting each frame's root joint (index 0), metres."""
    a = joints_a - joints_a[:, :1]
    b = joints_b - joints_b[:, :1]
    return float(np.linalg.norm(a - b, axis=-1).mean())


def simulate_hand_estimates(rng: np.random.Generator, hand_model, profile: HandEstimateProfile,
                            hand_pose_world: Float[np.ndarray, "T 48"], betas: Float[np.ndarray, "10"],
                            transl_world: Float[np.ndarray, "T 3"], T_world_cam: Float[np.ndarray, "T 4 4"],
                            intrinsics: CameraIntrinsics, visible: Bool[np.ndarray, "T"],
                            occluded_fraction: Float[np.ndarray, "T"], fps: float
                            ) -> tuple[HandObservations, dict[str, np.ndarray]]:
    """Per-frame camera-frame estimates and a dict of the applied errors (``depth_scale`` (T,), ``pose_sigma``)."""
    T = len(hand_pose_world)
    root_joint = hand_model.root_joint(torch.as_tensor(betas, dtype=torch.float32)).numpy().astype(np.float64)
    T_cam_world = np.linalg.inv(T_world_cam)
    pose_cam, transl_cam = transform_hand_params(hand_pose_world, transl_world, root_joint, T_cam_world)
    _, joints_gt_cam = hand_forward(hand_model, pose_cam, betas, transl_cam)

    # Articulation noise: smooth joint-angle noise, calibrated to the root-aligned MPJPE target.
    unit = smooth_noise(rng, (T, 48), 1.0, profile.noise_smoothing_frames)
    unit[:, :3] *= profile.global_orient_to_finger_ratio
    est_betas = np.asarray(betas, float) + rng.normal(0.0, profile.betas_sigma, 10)
    frames = visible if visible.any() else np.ones(T, bool)
    target = profile.root_aligned_mpjpe_mm * 1e-3
    sigma = 0.05
    for _ in range(3):
        _, j = hand_forward(hand_model, _compose(pose_cam, sigma * unit), est_betas, transl_cam)
        err = root_aligned_mpjpe_m(j[frames], joints_gt_cam[frames])
        if err <= 1e-9:
            break
        sigma *= target / err
    noisy_pose = _compose(pose_cam, sigma * unit)
    _, j_noisy = hand_forward(hand_model, noisy_pose, est_betas, transl_cam)
    # Depth ambiguity: move the hand rigidly so its root goes from r to s r (same pixel).
    scale = sample_depth_scale_path(rng, T, fps, profile, int(np.argmax(visible)) if visible.any() else 0)
    root = j_noisy[:, 0]
    est_transl = transl_cam + (scale[:, None] - 1.0) * root
    _, joints_est = hand_forward(hand_model, noisy_pose, est_betas, est_transl)

    missed = dropout_runs(rng, T, profile.miss_probability, profile.miss_run_frames)
    valid = visible & (occluded_fraction <= profile.occluded_miss_fraction) & ~missed
    # Undefined rows (missed frames) repeat the last valid estimate (zeros before the first).
    pose_out, transl_out, joints_out = noisy_pose.copy(), est_transl.copy(), joints_est.copy()
    last = None
    for t in range(T):
        if valid[t]:
            last = t
        elif last is not None:
            pose_out[t], transl_out[t], joints_out[t] = pose_out[last], transl_out[last], joints_out[last]
        else:
            pose_out[t], transl_out[t], joints_out[t] = 0.0, 0.0, 0.0
    z = np.clip(joints_out[..., 2], 1e-6, None)
    kp = np.stack([intrinsics.fx * joints_out[..., 0] / z + intrinsics.cx,
                   intrinsics.fy * joints_out[..., 1] / z + intrinsics.cy], -1)
    confidence = np.where(valid, np.clip(1.0 - occluded_fraction, 0.05, 1.0), 0.0)
    obs = HandObservations(side=hand_model.side, hand_pose=pose_out, betas=est_betas, transl_cam=transl_out,
                           valid=valid, confidence=confidence, joints_cam=joints_out, keypoints_2d=kp,
                           source="synth:haptic-like")
    return obs, {"depth_scale": scale, "pose_sigma": np.array(sigma), "missed_random": missed}


def _compose(pose: np.ndarray, noise: np.ndarray) -> np.ndarray:
    """Add axis-angle noise to the finger joints; left-compose it onto the global orientation."""
    out = pose + noise
    R = so3.axis_angle_to_matrix(np.asarray(noise[:, :3], dtype=np.float64)) @ so3.axis_angle_to_matrix(
        np.asarray(pose[:, :3], dtype=np.float64))
    out[:, :3] = so3.matrix_to_axis_angle(R)
    return out
