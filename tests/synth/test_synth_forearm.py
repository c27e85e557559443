"""The rendered hand's forearm: attached at the wrist, moved rigidly with the hand's root, rendered, never part of the
hand's mask."""

from __future__ import annotations

import numpy as np
import torch

from reisom_core.synth import SynthConfig, generate_sequence
from reisom_core.synth.forearm import ForearmConfig, build_forearm, pose_forearm
from reisom_core.synth.hand_estimates import hand_forward


def test_forearm_leaves_the_hand_at_the_wrist_and_moves_with_its_root(hand_model):
    betas = np.random.default_rng(0).normal(0.0, 0.7, 10)
    cfg = ForearmConfig()
    arm = build_forearm(hand_model, betas, cfg)
    j = hand_model.rest_joints(torch.as_tensor(betas, dtype=torch.float32)).double().numpy()
    axis = (j[0] - j[4]) / np.linalg.norm(j[0] - j[4])  # wrist minus middle knuckle: toward the elbow
    s = (arm.vertices - j[0]) @ axis
    assert s.min() >= -cfg.overlap_m - 1e-6 and abs(s.max() - cfg.length_m) < 1e-6
    ring0 = arm.vertices[:cfg.segments]
    palm = np.linalg.norm(j[1] - j[7])
    assert np.linalg.norm(ring0.mean(0) - j[0] + axis * cfg.overlap_m) < 0.5 * palm  # centred on the wrist
    width = np.ptp((ring0 - ring0.mean(0)) @ np.linalg.svd(ring0 - ring0.mean(0))[2][0])
    np.testing.assert_allclose(width, cfg.wrist_width_to_palm * palm, rtol=1e-6)
    # posed like the hand model's root: a flat hand and its forearm move together
    pose = np.zeros((2, 48))
    pose[:, :3] = [[0.3, -1.0, 0.5], [-0.7, 0.2, 1.1]]
    transl = np.array([[0.1, 0.2, 0.5], [-0.05, 0.0, 0.4]])
    _, joints = hand_forward(hand_model, pose, betas, transl)
    v = pose_forearm(arm, pose, transl)
    for t in range(2):
        R = _kabsch(j, joints[t])
        np.testing.assert_allclose(v[t], (arm.vertices - j[0]) @ R.T + joints[t, 0], atol=1e-5)


def _kabsch(a, b):
    a0, b0 = a - a.mean(0), b - b.mean(0)
    U, _, Vt = np.linalg.svd(b0.T @ a0)
    return U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt


def test_sequence_renders_the_forearm_outside_the_hand_mask(hand_model, small_seq):
    bare = generate_sequence(SynthConfig(**{**small_seq.config.__dict__, "forearm": False}), hand_model=hand_model)
    np.testing.assert_array_equal(bare.gt.joints_world, small_seq.gt.joints_world)  # same motion
    changed = np.abs(small_seq.rgb.astype(int) - bare.rgb.astype(int)).max(-1) > 30
    arm_px = changed & ~small_seq.hand_mask & ~bare.hand_mask & ~small_seq.object_mask & ~bare.object_mask
    assert arm_px.sum() > 20  # the forearm shows up in the images...
    assert not (small_seq.hand_mask & arm_px).any()  # ...never as hand
