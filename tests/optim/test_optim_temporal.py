"""Temporal coherence of the interaction stage: DCT basis, global contact offset, object-frame smoothing and the
grasp-onset refinement, on small trajectories with known answers."""

import numpy as np
import torch

from reisom_core.geometry import se3, so3
from reisom_core.optim.config import StageSplitConfig
from reisom_core.optim.contacts import ContactPairs
from reisom_core.optim.interaction import dct_basis, global_contact_offset
from reisom_core.optim.object_frame_init import smooth_hand_in_object_frame
from reisom_core.optim.stage_split import split_stages


def test_dct_basis_is_orthonormal_and_starts_constant():
    phi = dct_basis(20, 6)
    assert phi.shape == (20, 6)
    assert torch.allclose(phi.T @ phi, torch.eye(6, dtype=phi.dtype), atol=1e-12)
    assert torch.allclose(phi[:, 0], torch.full((20,), 20 ** -0.5, dtype=phi.dtype))
    # low-frequency: over 40 frames the third difference of each of 6 columns is < 10% of its amplitude
    # (the highest, k = 5, has (2 sin(pi 5 / 80))^3 = 0.06)
    phi = dct_basis(40, 6)
    d3 = phi[3:] - 3 * phi[2:-1] + 3 * phi[1:-2] - phi[:-3]
    assert float(d3.abs().max()) < 0.1 * float(phi.abs().max())


class _PointHand:
    """A 'hand' of 4 vertices, transl-only: vertices = rest + transl (FastHand's interface, local ids = ids)."""

    def __init__(self):
        self.rest = torch.tensor([[0, 0, 0], [0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]], dtype=torch.float64)
        self.local_index = torch.arange(4)

    def __call__(self, pose, transl):
        class O:
            pass

        o = O()
        o.vertices = self.rest[None] + transl[:, None]
        return o


def test_global_contact_offset_recovers_a_common_shift_despite_outliers():
    rng = np.random.default_rng(0)
    B = 6
    hand = _PointHand()
    transl = torch.as_tensor(rng.normal(scale=0.05, size=(B, 3)))
    rv = rng.normal(scale=0.5, size=(B, 3))
    T_scene_obj = np.tile(np.eye(4), (B, 1, 1))
    T_scene_obj[:, :3, :3] = so3.axis_angle_to_matrix(rv)
    T_scene_obj[:, :3, 3] = rng.normal(size=(B, 3)) * 0.1
    T_obj_scene = se3.invert_T(T_scene_obj)
    shift = np.array([0.02, -0.01, 0.15])  # the estimate is 15 cm off in depth
    frame, vert, pts = [], [], []
    for b in range(B):
        for k in range(4):
            v_scene = hand.rest[k].numpy() + transl[b].numpy() + shift + rng.normal(scale=0.001, size=3)
            frame.append(b), vert.append(k), pts.append(se3.transform_points(T_obj_scene[b], v_scene[None])[0])
    frame[0:2] = [0, 1]
    pts[0] = pts[0] + 0.3  # two gross mismatches
    pts[5] = pts[5] - 0.2
    pairs = ContactPairs(np.array(frame), np.array(vert), np.array(pts), np.ones(len(frame), bool))
    off = global_contact_offset(hand, torch.zeros(B, 48, dtype=torch.float64), transl, T_obj_scene, pairs)
    assert np.linalg.norm(off - shift) < 0.003


def test_object_frame_smoothing_removes_common_jitter_and_keeps_a_rigid_grasp(hand_model):
    rng = np.random.default_rng(1)
    B = 16
    root = hand_model.root_joint(torch.zeros(10)).detach().double().numpy()
    # object lifted and turned smoothly; the hand held rigidly at a fixed pose in the object frame
    T_scene_obj = np.tile(np.eye(4), (B, 1, 1))
    T_scene_obj[:, :3, :3] = so3.axis_angle_to_matrix(np.c_[np.zeros(B), np.zeros(B), np.linspace(0, 0.6, B)])
    T_scene_obj[:, :3, 3] = np.c_[np.linspace(0, 0.1, B), np.zeros(B), 0.02 * np.linspace(0, 1, B) ** 2]
    pose_o = np.tile(rng.normal(scale=0.3, size=48), (B, 1))
    tr_o = np.tile([0.05, 0.02, 0.03], (B, 1))
    from reisom_core.hand.frames import transform_hand_params

    pose_true, tr_true = transform_hand_params(pose_o, tr_o, root, T_scene_obj)
    # a camera-pose error moves hand and object observation alike (same image)
    J = np.tile(np.eye(4), (B, 1, 1))
    J[:, :3, :3] = so3.axis_angle_to_matrix(rng.normal(scale=0.02, size=(B, 3)))
    J[:, :3, 3] = rng.normal(scale=0.01, size=(B, 3))
    p_obs, t_obs = transform_hand_params(pose_true, tr_true, root, J)
    T_scene_obj_raw = J @ T_scene_obj
    p, t = smooth_hand_in_object_frame(p_obs, t_obs, np.ones(B, bool), root, se3.invert_T(T_scene_obj_raw),
                                       T_scene_obj, 3.0)
    assert np.abs(t - tr_true).max() < 1e-6
    R = so3.axis_angle_to_matrix(p[:, :3])
    R_true = so3.axis_angle_to_matrix(np.asarray(pose_true)[:, :3])
    assert np.asarray(so3.geodesic_angle(R, R_true)).max() < 1e-6
    assert np.allclose(p[:, 3:], pose_o[:, 3:])
    # without the object-relative expression the jitter stays: the observation is 1 cm-scale off
    assert np.abs(t_obs - tr_true).max() > 0.005


def test_onset_refinement_finds_a_slow_start_the_per_frame_rule_detects_late():
    rng = np.random.default_rng(3)
    n, start = 40, 15  # frames 0..15 rest, then a lift with constant acceleration
    k = np.clip(np.arange(n) - start, 0, None)
    tr = np.zeros((n, 3)) + [0.1, 0.0, 0.6]
    tr[:, 2] += 0.0008 * k**2  # 0.8, 3.2, 7.2, ... mm
    tr += rng.normal(scale=0.0005, size=tr.shape)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = tr
    late = split_stages(T, None, StageSplitConfig(onset_backtrack_frames=0)).grasp_frame
    refined = split_stages(T, None, StageSplitConfig()).grasp_frame
    assert late is not None and refined is not None
    assert abs(refined - start) < abs(late - start)
    assert abs(refined - start) <= 2


def test_motion_across_lost_poses_bounds_the_grasp_frame():
    n = 40
    tr = np.zeros((n, 3)) + [0.1, 0.0, 0.6]
    tr[22:, 2] += 0.003 * np.arange(1, n - 21)  # a slow 3 mm/frame lift from frame 21 on
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, 3] = tr
    valid = np.ones(n, bool)
    valid[18:36] = False  # pose lost from 18 to 35: the lift happens in the gap
    split = split_stages(T, valid, StageSplitConfig())
    assert split.grasp_frame == 17
    assert any("while its pose was lost" in w for w in split.warnings)
    # the paper's per-frame rule alone sees the interpolated 2.6 mm/frame ramp as rest
    assert split_stages(T, valid, StageSplitConfig(gap_rule=False)).grasp_frame is None
    # a gap at rest changes nothing
    valid_rest = np.ones(n, bool)
    valid_rest[5:12] = False
    assert split_stages(T, valid_rest, StageSplitConfig()).grasp_frame == split_stages(
        T, None, StageSplitConfig()).grasp_frame


def test_finger_articulation_smoothed_only_when_asked():
    """InteractionConfig.finger_sigma_frames: the 15 finger joints' rotations Gaussian-smoothed like the global
    pose (0: unchanged); the held grip's mean articulation is kept."""
    B = 30
    rng = np.random.default_rng(3)
    grip = rng.normal(scale=0.3, size=45)
    pose = np.zeros((B, 48))
    pose[:, 3:] = grip + rng.normal(scale=0.03, size=(B, 45))  # about 2 degrees of frame-to-frame finger noise
    transl = np.zeros((B, 3))
    eye = np.tile(np.eye(4), (B, 1, 1))
    obs = np.ones(B, bool)
    p0, _ = smooth_hand_in_object_frame(pose, transl, obs, np.zeros(3), eye, eye, 3.0, 0.0)
    np.testing.assert_allclose(p0[:, 3:], pose[:, 3:], atol=1e-9)
    p3, _ = smooth_hand_in_object_frame(pose, transl, obs, np.zeros(3), eye, eye, 3.0, 3.0)
    d3 = lambda x: np.abs(np.diff(x, 3, axis=0)).mean()  # noqa: E731
    assert d3(p3[:, 3:]) < 0.1 * d3(pose[:, 3:])
    assert np.abs(p3[5:-5, 3:] - grip).mean() < 0.5 * np.abs(pose[5:-5, 3:] - grip).mean()
